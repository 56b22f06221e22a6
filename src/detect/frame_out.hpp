// Frame-out stage of the detector (detector.hpp, spec 20 section 1): event points -> whole
// objects. Internal to dynfly::detect.
#pragma once

#include <array>
#include <bit>
#include <cstdint>
#include <functional>
#include <vector>

#include "dynfly/detect/detector.hpp"

namespace dynfly::detect {

// Test 4's generation of a point that is no event or no dynamic label (detector.cpp).
constexpr std::uint8_t kNoGeneration = 255;

// An open-addressing hash from packed voxel keys to ints, cleared in O(entries used).
class VoxelHash {
 public:
  static constexpr std::uint64_t kEmpty = ~std::uint64_t{0};
  void Clear(std::size_t expected);
  int Find(std::uint64_t key) const;
  // Inserts key -> value unless present; returns the stored value.
  int Insert(std::uint64_t key, int value);
  std::size_t MemoryBytes() const { return keys_.capacity() * 8 + values_.capacity() * 4 + used_.capacity() * 4; }

 private:
  std::size_t Slot(std::uint64_t key) const;
  std::vector<std::uint64_t> keys_;
  std::vector<int> values_;
  std::vector<std::uint32_t> used_;
  std::size_t mask_ = 0;
};

// Voxel coordinates packed into 63 bits (21 per axis); |coordinate| < 2^20 is the caller's
// precondition (points within 1e5 m of the origin at voxels of at least 0.1 m).
inline std::uint64_t PackVoxel(int x, int y, int z) {
  constexpr int kOff = 1 << 20;
  return (static_cast<std::uint64_t>(x + kOff) << 42) | (static_cast<std::uint64_t>(y + kOff) << 21) |
         static_cast<std::uint64_t>(z + kOff);
}

// A point's coordinates as bits: compared, a total order of positions that no input order
// changes (the detector's and the frame-out's canonical orders).
inline std::array<std::uint32_t, 3> PositionBits(const Eigen::Vector3f& p) {
  return {std::bit_cast<std::uint32_t>(p.x()), std::bit_cast<std::uint32_t>(p.y()),
          std::bit_cast<std::uint32_t>(p.z())};
}

class FrameOut {
 public:
  void Configure(const DetectorOptions& options);
  // Event points: those point_out labels dynamic, each with its test-4 generation in
  // event_generation. seen_static: points on a surface seen static before (never filled or
  // grown into unless they are events). labels_out: static for every point but those of kept
  // clusters; label_generation: for those, the least generation of the cluster's events
  // (kNoGeneration elsewhere).
  void Run(const std::vector<Eigen::Vector3f>& p_W, const std::vector<std::uint8_t>& valid,
           const std::function<bool(std::size_t)>& seen_static, const std::vector<PointLabel>& point_out,
           const std::vector<std::uint8_t>& event_generation, std::uint32_t serial, std::vector<PointLabel>& labels_out,
           std::vector<std::uint8_t>& label_generation, DetectorStats& stats);
  std::size_t MemoryBytes() const;

 private:
  struct Component {
    int root = 0;
    int voxels = 0;
    std::uint64_t min_key = ~std::uint64_t{0};  // its least voxel key: the components' order
    Eigen::Vector3i lo, hi;                  // voxel box
    Eigen::Vector3f lo_m = Eigen::Vector3f::Constant(1e30F), hi_m = Eigen::Vector3f::Constant(-1e30F);  // event points' box
  };
  Eigen::Vector3i VoxelOf(const Eigen::Vector3f& p) const;
  int FindRoot(int v);
  void ProcessCluster(const Component& comp, const std::vector<int>& candidates,
                      const std::vector<Eigen::Vector3f>& p_W, const std::function<bool(std::size_t)>& seen_static,
                      const std::vector<PointLabel>& point_out, const std::vector<std::uint8_t>& event_generation,
                      std::uint64_t seed, std::vector<PointLabel>& labels_out,
                      std::vector<std::uint8_t>& label_generation, DetectorStats& stats);
  bool FitGround(const std::vector<Eigen::Vector3f>& p_W, std::uint64_t seed, const Component& comp,
                 Eigen::Vector4f& plane);
  bool GroundLike(int voxel, const std::vector<Eigen::Vector3f>& p_W, bool has_plane,
                  const Eigen::Vector4f& plane) const;

  DetectorOptions o_;
  float inv_voxel_ = 1.0F;
  float cos_tilt_ = 0.0F;
  std::vector<Eigen::Vector3i> offsets_;  // neighbour offsets within cluster_extend
  std::vector<Eigen::Vector3i> ring1_;    // the 26 neighbours
  // Event voxels.
  VoxelHash ev_hash_;
  std::vector<Eigen::Vector3i> ev_coord_;
  std::vector<int> parent_;
  std::vector<int> comp_of_root_;
  std::vector<int> ev_comp_;  // component of each event voxel
  std::vector<Component> comps_;
  std::vector<Eigen::Vector3i> vox_of_;  // voxel of every valid point
  std::vector<std::vector<int>> candidates_;
  // A candidate's sort key: its voxel, then its coordinates' bits (then its index, for equal points).
  struct CandidateKey {
    std::uint64_t voxel;
    std::array<std::uint32_t, 3> position;  // PositionBits
    int index;
  };
  std::vector<CandidateKey> cand_keys_;
  // One cluster's local voxels.
  VoxelHash local_;
  std::vector<Eigen::Vector3i> lv_coord_;
  std::vector<int> lv_count_, lv_first_, lv_fill_, lv_points_, lv_part_, lv_seen_;
  std::vector<std::uint8_t> lv_event_, lv_member_;
  std::vector<int> queue_, ground_, keep_;
  std::vector<std::uint8_t> point_member_, point_seen_;  // per candidate (CSR order)
};

}  // namespace dynfly::detect

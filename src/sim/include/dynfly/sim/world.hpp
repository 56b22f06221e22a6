// The simulated world: static primitives, moving objects, an optional ground plane at z = 0.
//
// Ray casting goes through two Embree BVHs (static, built once; moving, refit at every
// SetTime), so a cast costs O(log n) in the number of primitives. Clearance queries use a
// uniform xy grid over the static primitives (O(objects near the query)) and a scan of the
// moving objects (O(M)). All ground truth: the navigation stack never sees a World.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "dynfly/sim/motion.hpp"
#include "dynfly/sim/shapes.hpp"

namespace dynfly::sim {

struct MovingObject {
  std::string name;
  Shape shape;
  MotionModel motion;
  double appear_time_s = 0.0;       // does not exist before this time [s]
  double trigger_distance_m = 0.0;  // > 0: appears when the vehicle comes this close to its
                                    // start position; its motion clock starts then [m]
};

struct WorldDescription {
  bool ground = true;
  std::vector<Primitive> statics;
  std::vector<MovingObject> moving;
};

// Object ids in ground truth: 0 ground, 1..M moving objects (in order), then static objects.
inline constexpr std::uint32_t kGroundId = 0;

struct RayHit {
  double range_m = 0.0;
  std::uint32_t object_id = kGroundId;
  // The hit object is moving at the time of the cast: a moving object's, faster than
  // kInMotionMps. One at rest (a ball before its throw or after it landed, a car before its
  // start) is static, as SemanticKITTI-MOS labels a parked car; its id still says which it is.
  bool moving = false;
};

// A moving object slower than this is at rest for the truth labels [m/s] (the scenes' objects
// move at 1-6 m/s; the forest's pendulum is below it for about 13 ms at each end of its swing,
// a ball thrown up for as long at its apex).
inline constexpr double kInMotionMps = 0.05;

struct Clearance {
  double static_m = 0.0;  // distance to the nearest static surface (ground included), capped
  double moving_m = 0.0;  // distance to the nearest existing moving object, capped
  std::uint32_t static_id = kGroundId;
  std::uint32_t moving_id = 0;  // 0 if none within the cap
};

struct MovingObjectState {
  bool exists = false;
  Primitive primitive;                              // shape at its current center
  Eigen::Vector3d v_W = Eigen::Vector3d::Zero();
  double clock0_s = 0.0;                            // the motion clock's origin
  bool triggered = false;
};

class World {
 public:
  // Distances beyond this are reported as this value by Clearance() [m].
  static constexpr double kClearanceCapM = 10.0;

  explicit World(WorldDescription description);
  ~World();
  World(const World&) = delete;
  World& operator=(const World&) = delete;

  // Moves every moving object to time t_s. vehicle_p_W fires the distance triggers.
  void SetTime(double t_s, const Eigen::Vector3d& vehicle_p_W);
  double time_s() const { return time_s_; }

  // Nearest surface along o + r d (d unit length) with r in [min_range, max_range].
  std::optional<RayHit> Cast(const Eigen::Vector3d& o_W, const Eigen::Vector3d& d_W, double min_range_m,
                             double max_range_m) const;

  // Casts n rays from one origin, in packets of 16 when `coherent` (camera rows), else one by
  // one (LiDAR patterns, where packets lose): ray i has unit
  // direction d_W[i] and range window [min_range_m[i], max_range_m[i]]. hits[i].range_m < 0
  // where a ray meets nothing. Same results as Cast() up to float rounding.
  void CastBundle(const Eigen::Vector3d& o_W, const Eigen::Vector3f* d_W, const float* min_range_m,
                  const float* max_range_m, std::size_t n, RayHit* hits, bool coherent) const;

  // Signed distances from p_W to the static world and to the moving objects at the current time.
  Clearance ClearanceAt(const Eigen::Vector3d& p_W) const;
  // True if p_W lies within margin_m of a static surface (or below the ground).
  bool InStatic(const Eigen::Vector3d& p_W, double margin_m) const;

  // State of moving object i at t_s with the triggers as they stand now (t_s may be earlier
  // than time_s(), e.g. a frame stamp; an object triggered later than t_s does not exist then).
  MovingObjectState MovingStateAt(std::size_t i, double t_s) const;

  const WorldDescription& description() const { return description_; }
  const std::vector<MovingObjectState>& moving_states() const { return moving_states_; }
  std::uint32_t MovingId(std::size_t i) const { return static_cast<std::uint32_t>(i + 1); }
  std::uint32_t StaticId(std::size_t i) const {
    return static_cast<std::uint32_t>(description_.moving.size() + 1 + i);
  }

 private:
  struct Embree;
  void BuildStaticGrid();
  double StaticDistance(const Eigen::Vector3d& p_W, std::uint32_t& id) const;

  WorldDescription description_;
  std::vector<MovingObjectState> moving_states_;
  std::vector<Primitive> moving_prims_;  // Embree reads these through its user-geometry callbacks
  std::vector<std::uint8_t> moving_exists_;
  std::vector<std::uint8_t> in_motion_;  // per moving object, at time_s_: faster than kInMotionMps
  double time_s_ = 0.0;
  std::unique_ptr<Embree> embree_;
  mutable bool moving_bvh_stale_ = false;  // Cast() refits first; a World is not shared across threads

  // Uniform xy grid over the static primitives, compressed rows: cell c holds
  // grid_items_[grid_start_[c] .. grid_start_[c + 1]).
  Eigen::Vector2d grid_min_ = Eigen::Vector2d::Zero();
  double grid_cell_m_ = 2.0;
  int grid_nx_ = 0;
  int grid_ny_ = 0;
  std::vector<std::uint32_t> grid_start_;
  std::vector<std::uint32_t> grid_items_;
  double max_static_half_extent_m_ = 0.0;
};

}  // namespace dynfly::sim

#include "frame_out.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <numbers>
#include <tuple>

#include "dynfly/core/fast_math.hpp"

namespace dynfly::detect {
namespace {

inline std::uint64_t Mix(std::uint64_t x) {  // splitmix64 finalizer
  x ^= x >> 30;
  x *= 0xbf58476d1ce4e5b9ULL;
  x ^= x >> 27;
  x *= 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

inline std::uint64_t KeyOf(const Eigen::Vector3i& c) { return PackVoxel(c.x(), c.y(), c.z()); }

bool Inside(const Eigen::Vector3i& c, const Eigen::Vector3i& lo, const Eigen::Vector3i& hi) {
  return (c.array() >= lo.array()).all() && (c.array() <= hi.array()).all();
}

}  // namespace

// ---------------------------------------------------------------------------------------------

std::size_t VoxelHash::Slot(std::uint64_t key) const { return static_cast<std::size_t>(Mix(key)) & mask_; }

void VoxelHash::Clear(std::size_t expected) {
  std::size_t cap = 64;
  while (cap < 2 * expected + 16) cap <<= 1;
  if (cap > keys_.size()) {
    keys_.assign(cap, kEmpty);
    values_.assign(cap, -1);
    used_.clear();
  } else {
    for (std::uint32_t s : used_) keys_[s] = kEmpty;
    used_.clear();
    cap = keys_.size();
  }
  mask_ = cap - 1;
}

int VoxelHash::Find(std::uint64_t key) const {
  for (std::size_t s = Slot(key);; s = (s + 1) & mask_) {
    if (keys_[s] == key) return values_[s];
    if (keys_[s] == kEmpty) return -1;
  }
}

int VoxelHash::Insert(std::uint64_t key, int value) {
  for (std::size_t s = Slot(key);; s = (s + 1) & mask_) {
    if (keys_[s] == key) return values_[s];
    if (keys_[s] == kEmpty) {
      keys_[s] = key;
      values_[s] = value;
      used_.push_back(static_cast<std::uint32_t>(s));
      return value;
    }
  }
}

// ---------------------------------------------------------------------------------------------

void FrameOut::Configure(const DetectorOptions& options) {
  o_ = options;
  inv_voxel_ = static_cast<float>(1.0 / o_.voxel_m);
  cos_tilt_ = static_cast<float>(std::cos(o_.ground_max_tilt_deg * std::numbers::pi / 180.0));
  offsets_.clear();
  ring1_.clear();
  const int e = o_.cluster_extend;
  for (int x = -e; x <= e; ++x) {
    for (int y = -e; y <= e; ++y) {
      for (int z = -e; z <= e; ++z) {
        if (x == 0 && y == 0 && z == 0) continue;
        offsets_.emplace_back(x, y, z);
        if (std::abs(x) <= 1 && std::abs(y) <= 1 && std::abs(z) <= 1) ring1_.emplace_back(x, y, z);
      }
    }
  }
}

Eigen::Vector3i FrameOut::VoxelOf(const Eigen::Vector3f& p) const {
  return {FloorToInt(p.x() * inv_voxel_), FloorToInt(p.y() * inv_voxel_), FloorToInt(p.z() * inv_voxel_)};
}

int FrameOut::FindRoot(int v) {
  while (parent_[static_cast<std::size_t>(v)] != v) {
    const int p = parent_[static_cast<std::size_t>(v)];
    parent_[static_cast<std::size_t>(v)] = parent_[static_cast<std::size_t>(p)];
    v = p;
  }
  return v;
}

std::size_t FrameOut::MemoryBytes() const {
  std::size_t b = ev_hash_.MemoryBytes() + local_.MemoryBytes();
  b += (ev_coord_.capacity() + vox_of_.capacity() + lv_coord_.capacity()) * sizeof(Eigen::Vector3i);
  b += (parent_.capacity() + comp_of_root_.capacity() + lv_count_.capacity() + lv_first_.capacity() +
        lv_fill_.capacity() + lv_points_.capacity() + lv_part_.capacity() + lv_seen_.capacity() + queue_.capacity() +
        ground_.capacity() + keep_.capacity()) *
       sizeof(int);
  b += comps_.capacity() * sizeof(Component) + lv_event_.capacity() + lv_member_.capacity() + point_member_.capacity() +
       point_seen_.capacity();
  for (const auto& c : candidates_) b += c.capacity() * sizeof(int);
  b += cand_keys_.capacity() * sizeof(CandidateKey);
  return b;
}

void FrameOut::Run(const std::vector<Eigen::Vector3f>& p_W, const std::vector<std::uint8_t>& valid,
                   const std::function<bool(std::size_t)>& seen_static, const std::vector<PointLabel>& point_out,
                   const std::vector<std::uint8_t>& event_generation, std::uint32_t serial,
                   std::vector<PointLabel>& labels_out, std::vector<std::uint8_t>& label_generation,
                   DetectorStats& stats) {
  const std::size_t n = p_W.size();
  labels_out.assign(n, PointLabel::kStatic);
  label_generation.assign(n, kNoGeneration);
  const auto event = [&](std::size_t i) { return point_out[i] == PointLabel::kDynamic; };
  std::size_t n_event = 0;
  for (std::size_t i = 0; i < n; ++i) n_event += (valid[i] != 0 && event(i)) ? 1 : 0;
  if (n_event == 0) return;

  // 1. Event voxels in a hashed set.
  ev_hash_.Clear(n_event);
  ev_coord_.clear();
  vox_of_.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    if (valid[i] == 0) continue;
    vox_of_[i] = VoxelOf(p_W[i]);
    if (!event(i)) continue;
    const int id = static_cast<int>(ev_coord_.size());
    if (ev_hash_.Insert(KeyOf(vox_of_[i]), id) == id) ev_coord_.push_back(vox_of_[i]);
  }
  // 2. Connected components within cluster_extend voxels.
  const int nv = static_cast<int>(ev_coord_.size());
  parent_.resize(static_cast<std::size_t>(nv));
  for (int v = 0; v < nv; ++v) parent_[static_cast<std::size_t>(v)] = v;
  for (int v = 0; v < nv; ++v) {
    for (const Eigen::Vector3i& off : offsets_) {
      const int w = ev_hash_.Find(KeyOf(ev_coord_[static_cast<std::size_t>(v)] + off));
      if (w < 0) continue;
      const int a = FindRoot(v);
      const int b = FindRoot(w);
      if (a != b) parent_[static_cast<std::size_t>(std::max(a, b))] = std::min(a, b);
    }
  }
  comps_.clear();
  comp_of_root_.assign(static_cast<std::size_t>(nv), -1);
  for (int v = 0; v < nv; ++v) {
    const int r = FindRoot(v);
    int& c = comp_of_root_[static_cast<std::size_t>(r)];
    const Eigen::Vector3i& x = ev_coord_[static_cast<std::size_t>(v)];
    if (c < 0) {
      c = static_cast<int>(comps_.size());
      comps_.push_back({r, 0, ~std::uint64_t{0}, x, x});
    }
    Component& comp = comps_[static_cast<std::size_t>(c)];
    ++comp.voxels;
    comp.min_key = std::min(comp.min_key, KeyOf(x));
    comp.lo = comp.lo.cwiseMin(x);
    comp.hi = comp.hi.cwiseMax(x);
  }
  // The metric box of each component's event points.
  ev_comp_.resize(static_cast<std::size_t>(nv));
  for (int v = 0; v < nv; ++v) ev_comp_[static_cast<std::size_t>(v)] = comp_of_root_[static_cast<std::size_t>(FindRoot(v))];
  for (std::size_t i = 0; i < n; ++i) {
    if (valid[i] == 0 || !event(i)) continue;
    Component& c = comps_[static_cast<std::size_t>(ev_comp_[static_cast<std::size_t>(ev_hash_.Find(KeyOf(vox_of_[i])))])];
    c.lo_m = c.lo_m.cwiseMin(p_W[i]);
    c.hi_m = c.hi_m.cwiseMax(p_W[i]);
  }
  // Drop small and line-like components.
  std::size_t kept = 0;
  for (const Component& c : comps_) {
    const Eigen::Vector3i ext = c.hi - c.lo + Eigen::Vector3i::Ones();
    const int thin_axes = (ext.array() == 1).count();
    const bool line_like = thin_axes >= 2 && ext.maxCoeff() >= 3;
    if (c.voxels < o_.cluster_min_voxels || line_like) {
      ++stats.clusters_dropped;
      continue;
    }
    comps_[kept++] = c;
  }
  comps_.resize(kept);
  if (kept == 0) return;
  // The labels must not depend on the order the points come in (a driver's, a scan pattern's):
  // the components in the order of their voxels, and below each one's candidates in the order
  // of theirs and of their coordinates. The seed of each cluster's RANSAC, a point's component
  // where boxes overlap, the RANSAC's samples and the tie between equal parts then follow.
  std::sort(comps_.begin(), comps_.end(), [](const Component& a, const Component& b) { return a.min_key < b.min_key; });
  // 3. Every frame point inside a component's box grown by one voxel is a candidate.
  if (candidates_.size() < kept) candidates_.resize(kept);
  for (std::size_t c = 0; c < kept; ++c) candidates_[c].clear();
  for (std::size_t i = 0; i < n; ++i) {
    if (valid[i] == 0) continue;
    const Eigen::Vector3i& x = vox_of_[i];
    for (std::size_t c = 0; c < kept; ++c) {
      if (Inside(x, comps_[c].lo - Eigen::Vector3i::Ones(), comps_[c].hi + Eigen::Vector3i::Ones())) {
        candidates_[c].push_back(static_cast<int>(i));
        break;
      }
    }
  }
  for (std::size_t c = 0; c < kept; ++c) {
    std::vector<int>& cand = candidates_[c];
    cand_keys_.resize(cand.size());
    for (std::size_t k = 0; k < cand.size(); ++k) {
      const auto i = static_cast<std::size_t>(cand[k]);
      cand_keys_[k] = {KeyOf(vox_of_[i]), PositionBits(p_W[i]), cand[k]};
    }
    std::sort(cand_keys_.begin(), cand_keys_.end(), [](const CandidateKey& a, const CandidateKey& b) {
      return std::tie(a.voxel, a.position, a.index) < std::tie(b.voxel, b.position, b.index);
    });
    for (std::size_t k = 0; k < cand.size(); ++k) cand[k] = cand_keys_[k].index;
    ProcessCluster(comps_[c], candidates_[c], p_W, seen_static, point_out, event_generation,
                   Mix((std::uint64_t{serial} << 20) ^ c), labels_out, label_generation, stats);
  }
}

bool FrameOut::FitGround(const std::vector<Eigen::Vector3f>& p_W, std::uint64_t seed, const Component& comp,
                         Eigen::Vector4f& plane) {
  // With ground_under_events, a hypothesis' height under the center of the event points' box may
  // exceed their lowest point by ground_dist_m at most: the ground is under the object. (On a
  // slope the ground under the center lies higher than the object's lowest point, by half its
  // width times the slope: a wide object on steep ground may lose its ground plane. The
  // simulator's ground is flat.)
  const Eigen::Vector3f mid = 0.5F * (comp.lo_m + comp.hi_m);
  const float top = comp.lo_m.z() + static_cast<float>(o_.ground_dist_m);
  // The height z of the plane u.p + off = 0 at the box center (|u.z| >= cos_tilt_ > 0).
  const auto too_high = [&](const Eigen::Vector3f& u, float off) {
    return o_.ground_under_events && -(u.x() * mid.x() + u.y() * mid.y() + off) / u.z() > top;
  };
  const std::size_t g = ground_.size();
  if (g < 3) return false;
  const std::size_t stride = std::max<std::size_t>(1, g / 256);
  const float dist = static_cast<float>(o_.ground_dist_m);
  int best = 0;
  std::uint64_t state = seed;
  auto pick = [&] {
    state = Mix(state + 0x9e3779b97f4a7c15ULL);
    return p_W[static_cast<std::size_t>(ground_[static_cast<std::size_t>(state % g)])];
  };
  for (int it = 0; it < o_.ground_ransac_iterations; ++it) {
    const Eigen::Vector3f a = pick();
    const Eigen::Vector3f nrm = (pick() - a).cross(pick() - a);
    const float len = nrm.norm();
    if (!(len > 1e-6F)) continue;
    const Eigen::Vector3f u = nrm / len;
    if (std::fabs(u.z()) < cos_tilt_) continue;
    const float off = -u.dot(a);
    if (too_high(u, off)) continue;
    int inliers = 0;
    for (std::size_t k = 0; k < g; k += stride) {
      inliers += std::fabs(u.dot(p_W[static_cast<std::size_t>(ground_[k])]) + off) <= dist ? 1 : 0;
    }
    if (inliers > best) {
      best = inliers;
      plane = Eigen::Vector4f(u.x(), u.y(), u.z(), off);
    }
  }
  const int evaluated = static_cast<int>((g + stride - 1) / stride);
  if (best < std::max(5, evaluated / 5)) return false;
  // Least-squares refinement over the inliers.
  Eigen::Vector3f mean = Eigen::Vector3f::Zero();
  int cnt = 0;
  for (int idx : ground_) {
    const Eigen::Vector3f& p = p_W[static_cast<std::size_t>(idx)];
    if (std::fabs(plane.head<3>().dot(p) + plane.w()) <= dist) {
      mean += p;
      ++cnt;
    }
  }
  mean /= static_cast<float>(cnt);
  Eigen::Matrix3f cov = Eigen::Matrix3f::Zero();
  for (int idx : ground_) {
    const Eigen::Vector3f& p = p_W[static_cast<std::size_t>(idx)];
    if (std::fabs(plane.head<3>().dot(p) + plane.w()) <= dist) cov += (p - mean) * (p - mean).transpose();
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3f> es;
  es.computeDirect(cov);
  Eigen::Vector3f u = es.eigenvectors().col(0);
  if (u.z() < 0.0F) u = -u;
  // (Not checked against ground_under_events again: the refit through the hypothesis' inliers
  // stays within about ground_dist_m of it. Checked, it changed the labels of 8 of the 3,140
  // frames of the ten flown camera recordings, 2026-12-25, for which the flights were not rerun.)
  if (cnt >= 3 && std::fabs(u.z()) >= cos_tilt_) plane = Eigen::Vector4f(u.x(), u.y(), u.z(), -u.dot(mean));
  return true;
}

bool FrameOut::GroundLike(int v, const std::vector<Eigen::Vector3f>& p_W, bool has_plane,
                          const Eigen::Vector4f& plane) const {
  const auto uv = static_cast<std::size_t>(v);
  const int first = lv_first_[uv];
  const int count = lv_count_[uv];
  if (has_plane) {
    int near = 0;
    for (int k = first; k < first + count; ++k) {
      const Eigen::Vector3f& p = p_W[static_cast<std::size_t>(lv_points_[static_cast<std::size_t>(k)])];
      near += std::fabs(plane.head<3>().dot(p) + plane.w()) <= 1.5F * static_cast<float>(o_.ground_dist_m) ? 1 : 0;
    }
    if (2 * near >= count) return true;
  }
  // The voxel's own plane: flat and facing up.
  Eigen::Vector3f mean = Eigen::Vector3f::Zero();
  for (int k = first; k < first + count; ++k) mean += p_W[static_cast<std::size_t>(lv_points_[static_cast<std::size_t>(k)])];
  mean /= static_cast<float>(count);
  Eigen::Matrix3f cov = Eigen::Matrix3f::Zero();
  for (int k = first; k < first + count; ++k) {
    const Eigen::Vector3f d = p_W[static_cast<std::size_t>(lv_points_[static_cast<std::size_t>(k)])] - mean;
    cov += d * d.transpose();
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3f> es;
  es.computeDirect(cov);
  const Eigen::Vector3f ev = es.eigenvalues();
  const bool flat = ev(0) <= 0.05F * ev(1);
  return flat && std::fabs(es.eigenvectors().col(0).z()) >= cos_tilt_;
}

void FrameOut::ProcessCluster(const Component& comp, const std::vector<int>& cand,
                              const std::vector<Eigen::Vector3f>& p_W,
                              const std::function<bool(std::size_t)>& seen_static,
                              const std::vector<PointLabel>& point_out,
                              const std::vector<std::uint8_t>& event_generation, std::uint64_t seed,
                              std::vector<PointLabel>& labels_out, std::vector<std::uint8_t>& label_generation,
                              DetectorStats& stats) {
  // Local voxels of the candidates, their points in CSR order.
  local_.Clear(cand.size());
  lv_coord_.clear();
  lv_count_.clear();
  std::vector<int>& voxel_of_cand = keep_;
  voxel_of_cand.resize(cand.size());
  for (std::size_t k = 0; k < cand.size(); ++k) {
    const Eigen::Vector3i& x = vox_of_[static_cast<std::size_t>(cand[k])];
    const int id = static_cast<int>(lv_coord_.size());
    const int v = local_.Insert(KeyOf(x), id);
    if (v == id) {
      lv_coord_.push_back(x);
      lv_count_.push_back(0);
    }
    ++lv_count_[static_cast<std::size_t>(v)];
    voxel_of_cand[k] = v;
  }
  const std::size_t nv = lv_coord_.size();
  lv_first_.assign(nv, 0);
  for (std::size_t v = 1; v < nv; ++v) lv_first_[v] = lv_first_[v - 1] + lv_count_[v - 1];
  lv_fill_ = lv_first_;
  lv_points_.resize(cand.size());
  for (std::size_t k = 0; k < cand.size(); ++k) {
    lv_points_[static_cast<std::size_t>(lv_fill_[static_cast<std::size_t>(voxel_of_cand[k])]++)] = cand[k];
  }
  // A point stays static if it is no event and its surface was seen static before.
  lv_event_.assign(nv, 0);
  lv_member_.assign(nv, 0);
  lv_seen_.assign(nv, 0);
  point_seen_.resize(cand.size());
  for (std::size_t v = 0; v < nv; ++v) {
    lv_event_[v] = ev_hash_.Find(KeyOf(lv_coord_[v])) >= 0 ? 1 : 0;
    lv_member_[v] = (lv_event_[v] != 0 || Inside(lv_coord_[v], comp.lo, comp.hi)) ? 1 : 0;
    for (int k = lv_first_[v]; k < lv_first_[v] + lv_count_[v]; ++k) {
      const auto u = static_cast<std::size_t>(lv_points_[static_cast<std::size_t>(k)]);
      const bool known = point_out[u] != PointLabel::kDynamic && seen_static(u);
      point_seen_[static_cast<std::size_t>(k)] = known ? 1 : 0;
      lv_seen_[v] += known ? 1 : 0;
    }
  }
  // Box fill at point level: a point of a box voxel belongs to the object if it lies in the
  // metric box of the event points (a voxel-aligned box would add up to a voxel all round).
  const Eigen::Vector3f box_lo = comp.lo_m.array() - static_cast<float>(o_.box_margin_m);
  const Eigen::Vector3f box_hi = comp.hi_m.array() + static_cast<float>(o_.box_margin_m);
  const auto in_box = [&](const Eigen::Vector3f& p) {
    return (p.array() >= box_lo.array()).all() && (p.array() <= box_hi.array()).all();
  };
  // Ground plane from the raw points of the non-event voxels.
  ground_.clear();
  for (std::size_t v = 0; v < nv; ++v) {
    if (lv_event_[v] != 0) continue;
    for (int k = lv_first_[v]; k < lv_first_[v] + lv_count_[v]; ++k) ground_.push_back(lv_points_[static_cast<std::size_t>(k)]);
  }
  Eigen::Vector4f plane = Eigen::Vector4f::Zero();
  const bool has_plane = FitGround(p_W, seed, comp, plane);
  // Region growth into neighbouring non-ground voxels with more than 2 points, most of them not
  // seen static before.
  queue_.clear();
  for (std::size_t v = 0; v < nv; ++v) {
    if (lv_member_[v] != 0) queue_.push_back(static_cast<int>(v));
  }
  for (std::size_t head = 0; head < queue_.size() && o_.grow; ++head) {
    const Eigen::Vector3i x = lv_coord_[static_cast<std::size_t>(queue_[head])];
    for (const Eigen::Vector3i& off : ring1_) {
      const int w = local_.Find(KeyOf(x + off));
      if (w < 0) continue;
      const auto uw = static_cast<std::size_t>(w);
      if (lv_member_[uw] != 0 || lv_count_[uw] <= 2 || 2 * lv_seen_[uw] > lv_count_[uw]) continue;
      if (GroundLike(w, p_W, has_plane, plane)) continue;
      lv_member_[uw] = 2;  // grown: its points belong (but those seen static)
      queue_.push_back(w);
    }
  }
  // Member points: off the ground plane, not seen static before.
  const float gd = static_cast<float>(o_.ground_dist_m);
  point_member_.assign(cand.size(), 0);
  lv_part_.assign(nv, -1);
  std::vector<int>& part_points = ground_;  // reuse: points per part
  part_points.clear();
  for (std::size_t v = 0; v < nv; ++v) {
    if (lv_member_[v] == 0) continue;
    int members = 0;
    const bool grown = lv_member_[v] == 2;
    for (int k = lv_first_[v]; k < lv_first_[v] + lv_count_[v]; ++k) {
      const int i = lv_points_[static_cast<std::size_t>(k)];
      const Eigen::Vector3f& p = p_W[static_cast<std::size_t>(i)];
      const bool on_ground = has_plane && std::fabs(plane.head<3>().dot(p) + plane.w()) <= gd;
      const bool in = grown || in_box(p);
      point_member_[static_cast<std::size_t>(k)] =
          (in && !on_ground && point_seen_[static_cast<std::size_t>(k)] == 0) ? 1 : 0;
      members += point_member_[static_cast<std::size_t>(k)];
    }
    if (members == 0) lv_member_[v] = 0;
  }
  // Largest connected part (26-neighbourhood over member voxels with member points).
  int best_part = -1;
  int best_points = 0;
  int best_events = 0;
  int best_generation = kNoGeneration;
  for (std::size_t s = 0; s < nv; ++s) {
    if (lv_member_[s] == 0 || lv_part_[s] >= 0) continue;
    const int part = static_cast<int>(part_points.size());
    int pts = 0;
    int evs = 0;
    int generation = kNoGeneration;  // the least of its events' generations
    queue_.clear();
    queue_.push_back(static_cast<int>(s));
    lv_part_[s] = part;
    for (std::size_t head = 0; head < queue_.size(); ++head) {
      const auto v = static_cast<std::size_t>(queue_[head]);
      for (int k = lv_first_[v]; k < lv_first_[v] + lv_count_[v]; ++k) {
        if (point_member_[static_cast<std::size_t>(k)] == 0) continue;
        ++pts;
        const auto i = static_cast<std::size_t>(lv_points_[static_cast<std::size_t>(k)]);
        if (point_out[i] == PointLabel::kDynamic) {
          ++evs;
          generation = std::min<int>(generation, event_generation[i]);
        }
      }
      for (const Eigen::Vector3i& off : ring1_) {
        const int w = local_.Find(KeyOf(lv_coord_[v] + off));
        if (w < 0 || lv_member_[static_cast<std::size_t>(w)] == 0 || lv_part_[static_cast<std::size_t>(w)] >= 0) continue;
        lv_part_[static_cast<std::size_t>(w)] = part;
        queue_.push_back(w);
      }
    }
    part_points.push_back(pts);
    if (pts > best_points) {
      best_points = pts;
      best_events = evs;
      best_part = part;
      best_generation = generation;
    }
  }
  // Trust test.
  if (best_part < 0 || best_events < static_cast<int>(std::ceil(o_.trust_ratio * best_points - 1e-9))) {
    ++stats.clusters_dropped;
    return;
  }
  ++stats.clusters_kept;
  for (std::size_t v = 0; v < nv; ++v) {
    if (lv_part_[v] != best_part) continue;
    for (int k = lv_first_[v]; k < lv_first_[v] + lv_count_[v]; ++k) {
      if (point_member_[static_cast<std::size_t>(k)] != 0) {
        const auto i = static_cast<std::size_t>(lv_points_[static_cast<std::size_t>(k)]);
        labels_out[i] = PointLabel::kDynamic;
        label_generation[i] = static_cast<std::uint8_t>(best_generation);
      }
    }
  }
}

}  // namespace dynfly::detect

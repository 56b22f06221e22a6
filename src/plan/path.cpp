#include "dynfly/plan/path.hpp"

#include <algorithm>
#include <cmath>

namespace dynfly::plan {
namespace {

// A* moves the segment a -> b could be made of: the cells of a lattice line (every axis
// advances by -1, 0 or +1 cells per step, the same number of steps), where the straight walk
// would graze the corner cells of the diagonal moves.
bool LatticeRunFree(const map::OccupancyMap& map, const Eigen::Vector3d& a, const Eigen::Vector3d& b, map::UnknownIs unknown) {
  const map::OccupancyMap::Cell ca = map.CellOf(a);
  const Eigen::Vector3i d = map.CellOf(b) - ca;
  const int steps = d.cwiseAbs().maxCoeff();
  for (int k = 0; k < 3; ++k) {
    if (d[k] != 0 && std::abs(d[k]) != steps) return false;  // not a lattice line
  }
  const Eigen::Vector3i dir = d.cwiseSign();
  for (int t = 0; t <= steps; ++t) {
    if (map.Blocked(map::OccupancyMap::Cell(ca + t * dir), unknown)) return false;
  }
  return true;
}

}  // namespace

bool SegmentFree(const map::OccupancyMap& map, const Eigen::Vector3d& a, const Eigen::Vector3d& b, map::UnknownIs unknown) {
  if (map.LineOfSight(a, b, unknown)) return true;
  return LatticeRunFree(map, a, b, unknown);
}

namespace {

// Does no point of a-b (sampled every half cell) lie in a cell of clearance level above `allowed`?
bool SegmentKeepsClearance(const map::OccupancyMap& map, const ClearanceProbes& clearance, const Eigen::Vector3d& a,
                           const Eigen::Vector3d& b, map::UnknownIs unknown, int allowed) {
  if (allowed >= 2) return true;
  const double step = 0.5 * map.options().resolution_m;
  const int samples = static_cast<int>(std::ceil((b - a).norm() / step));
  for (int k = 1; k < samples; ++k) {
    if (clearance.Level(map, a + (static_cast<double>(k) / samples) * (b - a), unknown) > allowed) return false;
  }
  return true;
}

}  // namespace

void PrunePath(const map::OccupancyMap& map, const Path& path, map::UnknownIs unknown, Path& out,
               const ClearanceProbes* clearance) {
  out.clear();
  if (path.size() <= 2) {
    out = path;
    return;
  }
  const std::size_t n = path.size();
  const auto level = [&](std::size_t k) { return clearance ? clearance->Level(map, path[k], unknown) : 2; };
  // Greedy shortcutting over every node (a corner-only list would lack the intermediate nodes
  // the best shortcut of a detour ends on).
  std::size_t i = 0;
  out.push_back(path.front());
  while (i + 1 < n) {
    std::size_t j = i + 1;
    int allowed = level(j);
    while (j + 1 < n) {
      if (!SegmentFree(map, path[i], path[j + 1], unknown)) break;
      const int next_allowed = std::max(allowed, level(j + 1));
      if (clearance && !SegmentKeepsClearance(map, *clearance, path[i], path[j + 1], unknown, next_allowed)) break;
      allowed = next_allowed;
      ++j;
    }
    out.push_back(path[j]);
    i = j;
  }
  // Collinear removal: drop the kept nodes where the direction does not turn.
  std::size_t w = 0;
  for (std::size_t k = 1; k + 1 < out.size(); ++k) {
    const Eigen::Vector3d d0 = out[k] - out[w];
    const Eigen::Vector3d d1 = out[k + 1] - out[k];
    const double n0 = d0.norm(), n1 = d1.norm();
    if (n0 < 1e-12) continue;  // duplicate node
    if (n1 < 1e-12 || d0.cross(d1).norm() > 1e-9 * n0 * n1 || d0.dot(d1) < 0.0) out[++w] = out[k];
  }
  out[++w] = out.back();
  out.resize(w + 1);
}

double PathLength(const Path& path) {
  double len = 0.0;
  for (std::size_t i = 1; i < path.size(); ++i) len += (path[i] - path[i - 1]).norm();
  return len;
}

PathProjection ProjectOntoPath(const Path& path, const Eigen::Vector3d& p_W) {
  PathProjection best;
  if (path.empty()) return best;
  best.p_W = path.front();
  best.distance_m = (p_W - path.front()).norm();
  double s = 0.0;
  for (std::size_t i = 0; i + 1 < path.size(); ++i) {
    const Eigen::Vector3d d = path[i + 1] - path[i];
    const double len2 = d.squaredNorm();
    const double t = len2 > 0.0 ? std::clamp((p_W - path[i]).dot(d) / len2, 0.0, 1.0) : 0.0;
    const Eigen::Vector3d q = path[i] + t * d;
    const double dist = (p_W - q).norm();
    if (dist < best.distance_m) {
      best = {static_cast<int>(i), s + t * std::sqrt(len2), q, dist};
    }
    s += std::sqrt(len2);
  }
  return best;
}

Eigen::Vector3d PointAtArc(const Path& path, double s_m) {
  if (path.empty()) return Eigen::Vector3d::Zero();
  if (!(s_m > 0.0)) return path.front();
  for (std::size_t i = 0; i + 1 < path.size(); ++i) {
    const double len = (path[i + 1] - path[i]).norm();
    if (s_m <= len) return len > 0.0 ? Eigen::Vector3d(path[i] + (s_m / len) * (path[i + 1] - path[i])) : path[i];
    s_m -= len;
  }
  return path.back();
}

void SampleReference(const Path& path, const Eigen::Vector3d& p_W, double speed_mps, double dt_s, int n, Path& out) {
  out.resize(static_cast<std::size_t>(std::max(0, n)));
  if (path.empty()) {
    std::fill(out.begin(), out.end(), p_W);
    return;
  }
  const PathProjection proj = ProjectOntoPath(path, p_W);
  const double step = std::max(0.0, speed_mps * dt_s);
  // One walk along the path: the samples are increasing in arc length.
  std::size_t seg = static_cast<std::size_t>(proj.segment);
  double seg_start = proj.s_m - (proj.p_W - path[seg]).norm();
  for (int k = 0; k < n; ++k) {
    const double s = proj.s_m + k * step;
    while (seg + 1 < path.size()) {
      const double len = (path[seg + 1] - path[seg]).norm();
      if (s <= seg_start + len || seg + 2 >= path.size()) {
        const double t = len > 0.0 ? std::clamp((s - seg_start) / len, 0.0, 1.0) : 1.0;
        out[k] = path[seg] + t * (path[seg + 1] - path[seg]);
        break;
      }
      seg_start += len;
      ++seg;
    }
    if (path.size() == 1) out[k] = path.front();
  }
}

PathCheck CheckPath(const map::OccupancyMap& map, const Path& path, double from_s_m, map::UnknownIs unknown) {
  PathCheck check;
  if (path.size() == 1) {
    check.free = !map.Blocked(path.front(), unknown);
    check.blocked_segment = check.free ? -1 : 0;
    return check;
  }
  double s = 0.0;
  for (std::size_t i = 0; i + 1 < path.size(); ++i) {
    const double len = (path[i + 1] - path[i]).norm();
    if (s + len >= from_s_m) {
      const Eigen::Vector3d a = s >= from_s_m || len <= 0.0 ? path[i] : Eigen::Vector3d(path[i] + ((from_s_m - s) / len) * (path[i + 1] - path[i]));
      if (!SegmentFree(map, a, path[i + 1], unknown)) {
        check.free = false;
        check.blocked_segment = static_cast<int>(i);
        return check;
      }
    }
    s += len;
  }
  return check;
}

}  // namespace dynfly::plan

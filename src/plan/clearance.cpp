#include "dynfly/plan/clearance.hpp"

#include <algorithm>
#include <cmath>

namespace dynfly::plan {
namespace {

std::array<Eigen::Vector3i, 10> Probes(double r_cells) {
  const int a = std::max(1, static_cast<int>(std::lround(r_cells)));
  const int d = std::max(1, static_cast<int>(std::lround(r_cells / std::sqrt(2.0))));
  return {Eigen::Vector3i(a, 0, 0), Eigen::Vector3i(-a, 0, 0), Eigen::Vector3i(0, a, 0),  Eigen::Vector3i(0, -a, 0),
          Eigen::Vector3i(d, d, 0), Eigen::Vector3i(d, -d, 0), Eigen::Vector3i(-d, d, 0), Eigen::Vector3i(-d, -d, 0),
          Eigen::Vector3i(0, 0, a), Eigen::Vector3i(0, 0, -a)};
}

}  // namespace

ClearanceProbes::ClearanceProbes(double resolution_m, double near_m, double far_m)
    : near_(Probes(near_m / resolution_m)), far_(Probes(far_m / resolution_m)) {}

int ClearanceProbes::Level(const map::OccupancyMap& map, int ux, int uy, int uz, map::UnknownIs unknown) const {
  const Eigen::Vector3i& n = map.size();
  const auto blocked = [&](const std::array<Eigen::Vector3i, 10>& probes) {
    for (const Eigen::Vector3i& o : probes) {
      const int x = ux + o.x(), y = uy + o.y(), z = uz + o.z();
      if (x < 0 || y < 0 || z < 0 || x >= n.x() || y >= n.y() || z >= n.z()) continue;
      if (map.StaticInflatedLocal(map.LocalOfWindow(x, y, z), unknown)) return true;
    }
    return false;
  };
  if (blocked(near_)) return 2;
  return blocked(far_) ? 1 : 0;
}

int ClearanceProbes::Level(const map::OccupancyMap& map, const Eigen::Vector3d& p_W, map::UnknownIs unknown) const {
  const map::OccupancyMap::Cell c = map.CellOf(p_W);
  if (!map.InWindow(c)) return 0;
  const Eigen::Vector3i u = c - map.window_min();
  return Level(map, u.x(), u.y(), u.z(), unknown);
}

}  // namespace dynfly::plan

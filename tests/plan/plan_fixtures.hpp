// Maps for the plan tests: a window whose static cells are set by inserting their centers as
// hit points in one batch (a hit wins over misses), so the test decides exactly which cells
// are occupied.
#pragma once

#include <cmath>
#include <functional>
#include <queue>
#include <random>
#include <vector>

#include "dynfly/map/occupancy_map.hpp"

namespace dynfly::plan::testing {

inline map::MapOptions SmallWindow(double inflation_m = 0.1, Eigen::Vector3d size_m = Eigen::Vector3d(3.2, 3.2, 1.6)) {
  map::MapOptions o;
  o.resolution_m = 0.1;
  o.window_size_m = size_m;
  o.inflation_radius_m = inflation_m;
  o.ray_range_m = 1000.0;
  o.extrude_below_occupied = false;  // the cells a test occupies are its whole world
  return o;
}

// Occupies the cells whose centers are in `cells_W` (sensor at the robot).
inline void Occupy(map::OccupancyMap& m, const Eigen::Vector3d& robot_W, const std::vector<Eigen::Vector3d>& cells_W) {
  std::vector<Eigen::Vector3f> pts;
  pts.reserve(cells_W.size());
  for (const Eigen::Vector3d& c : cells_W) pts.push_back(c.cast<float>());
  m.InsertStaticPoints(robot_W, pts).ThrowIfError("test map");
}

// Random obstacle cells with the given density over the whole window, never the robot's cell.
inline std::vector<Eigen::Vector3d> RandomCells(const map::OccupancyMap& m, double density, std::mt19937_64& rng) {
  std::vector<Eigen::Vector3d> out;
  std::bernoulli_distribution occ(density);
  const Eigen::Vector3i lo = m.window_min(), n = m.size();
  for (int x = 0; x < n.x(); ++x)
    for (int y = 0; y < n.y(); ++y)
      for (int z = 0; z < n.z(); ++z)
        if (occ(rng)) out.push_back(m.CellCenter(lo + Eigen::Vector3i(x, y, z)));
  return out;
}

// Dijkstra over the same graph (window cells in the band, 26 moves, passable = not Blocked):
// the optimal cost in cells from a to b, or -1 if unreachable.
// `factor(v)` scales the cost of every move into v (1 without it).
inline double DijkstraCells(const map::OccupancyMap& m, const map::OccupancyMap::Cell& a,
                            const map::OccupancyMap::Cell& b, map::UnknownIs unknown, double z_min, double z_max,
                            const std::function<double(const map::OccupancyMap::Cell&)>& factor = {}) {
  const Eigen::Vector3i n = m.size(), lo = m.window_min();
  const auto id = [&](const map::OccupancyMap::Cell& c) {
    const Eigen::Vector3i u = c - lo;
    return (static_cast<std::size_t>(u.x()) * n.y() + u.y()) * n.z() + u.z();
  };
  const auto ok = [&](const map::OccupancyMap::Cell& c) {
    const double z = m.CellCenter(c).z();
    return m.InWindow(c) && z >= z_min - 1e-9 && z <= z_max + 1e-9 && !m.Blocked(c, unknown);
  };
  std::vector<double> dist(static_cast<std::size_t>(n.prod()), 1e300);
  using Item = std::pair<double, std::size_t>;
  std::priority_queue<Item, std::vector<Item>, std::greater<>> open;
  std::vector<map::OccupancyMap::Cell> cell_of(dist.size());
  dist[id(a)] = 0.0;
  cell_of[id(a)] = a;
  open.push({0.0, id(a)});
  while (!open.empty()) {
    const auto [d, i] = open.top();
    open.pop();
    if (d > dist[i]) continue;
    const map::OccupancyMap::Cell c = cell_of[i];
    if (c == b) return d;
    for (int dx = -1; dx <= 1; ++dx)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dz = -1; dz <= 1; ++dz) {
          if (!dx && !dy && !dz) continue;
          const map::OccupancyMap::Cell v = c + map::OccupancyMap::Cell(dx, dy, dz);
          if (!ok(v)) continue;
          const double nd =
              d + std::sqrt(static_cast<double>(dx * dx + dy * dy + dz * dz)) * (factor ? factor(v) : 1.0);
          if (nd < dist[id(v)]) {
            dist[id(v)] = nd;
            cell_of[id(v)] = v;
            open.push({nd, id(v)});
          }
        }
  }
  return -1.0;
}

// A stationary or moving predicted box for the dynamic layer.
inline TrackedObstacle Track(std::uint32_t id, const Eigen::Vector3d& c, const Eigen::Vector3d& half,
                             const Eigen::Vector3d& v, double t0_s = 0.0) {
  TrackedObstacle t;
  t.id = id;
  t.box.center_W = c;
  t.box.half_size = half;
  t.v_W = v;
  t.motion = MotionClass::kConstantVelocity;
  t.prediction.t0_s = t0_s;
  t.prediction.coeffs[0] = c;
  t.prediction.coeffs[1] = v;
  return t;
}

}  // namespace dynfly::plan::testing

// Maps for the plan tests: a window whose static cells are set by inserting their centers as
// hit points in one batch (a hit wins over misses), so the test decides exactly which cells
// are occupied.
#pragma once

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

// A stationary or moving predicted box for the dynamic layer.
inline TrackedObstacle Track(std::uint32_t id, const Eigen::Vector3d& c, const Eigen::Vector3d& half, const Eigen::Vector3d& v,
                             double t0_s = 0.0) {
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

// Clearance levels of the front end (ours; docs/plan.md): how near a cell lies to the inflated
// static obstacles, for the A* cost that keeps the reference path off them where there is room
// (so the corridors around it are wider and the camera sees round a box's corner sooner), and
// for the pruning that keeps it so. The dynamic layer is not probed: keeping away from the
// predicted obstacles is the dynamic layer's and the MPC's business, and probing it lengthened
// paper_scene1's flights for nothing (docs/plan.md).
//
// A window cell's level is 2 if a cell of the static layer within d_rad of an occupied cell
// (OccupancyMap::StaticInflated; unknown ones too when unknown is occupied) lies near_m from
// it along one of 10 probe directions (the 8 horizontal ones at 45 degrees, up and down), 1 if
// one lies far_m along them (and none near_m), else 0. The probes of a distance r are the
// offsets r along an axis and (r / sqrt 2, r / sqrt 2) along a horizontal diagonal, each
// rounded to whole cells (at least one). Probes outside the window see nothing, whatever
// `unknown` says. Each probe reads the one cell at its offset, not the cells between: a cell
// between the two rings of an inflated layer thinner than the rings' spacing can read 0, so
// the levels grow towards an obstacle only where its inflated layer is at least a few cells
// thick (d_rad 0.3 m: 3 cells). Cost: at most 20 cell reads per cell.
#pragma once

#include <array>

#include "dynfly/map/occupancy_map.hpp"

namespace dynfly::plan {

class ClearanceProbes {
 public:
  ClearanceProbes() = default;
  ClearanceProbes(double resolution_m, double near_m, double far_m);

  // Level (0, 1, 2) of the window-relative cell u (0 <= u < map.size(); no checks).
  int Level(const map::OccupancyMap& map, int ux, int uy, int uz, map::UnknownIs unknown) const;
  // Level of the cell holding p_W; 0 outside the window.
  int Level(const map::OccupancyMap& map, const Eigen::Vector3d& p_W, map::UnknownIs unknown) const;

 private:
  std::array<Eigen::Vector3i, 10> near_{}, far_{};
};

}  // namespace dynfly::plan

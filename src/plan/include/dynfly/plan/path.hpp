// Path utilities of the front end (spec 40 sections 1 and 6): pruning of the A* path into the
// reference path, sampling of the MPC's reference points along it, and the collision check
// the replanning policy runs on the remaining path.
//
// A path is a polyline of world points (path[0] the start). Arc length s runs from path[0].
#pragma once

#include <vector>

#include "dynfly/map/occupancy_map.hpp"
#include "dynfly/plan/clearance.hpp"

namespace dynfly::plan {

using Path = std::vector<Eigen::Vector3d>;

// Is the segment a-b free in both layers? Either the straight walk of its cells
// (OccupancyMap::LineOfSight) is free, or a-b is a straight run of A* moves (a lattice line:
// every axis advances by -1, 0 or +1 cell per step) whose cells are all free: the walk of a
// diagonal move between two free cells grazes the corner cells beside it, which an A* move may
// pass. Cost: the cells crossed.
bool SegmentFree(const map::OccupancyMap& map, const Eigen::Vector3d& a, const Eigen::Vector3d& b, map::UnknownIs unknown);

// Pruning (IPC's greedy shortcutting, then collinear removal): from node i keep advancing to
// i + 2, i + 3, ... while the segment from i is free (SegmentFree) and keep the last node
// reached (the next node is always reachable: an A* move); then drop the kept nodes where the
// direction does not turn. Shortcutting runs over every node, not over the corners of a first
// collinear pass as the spec orders it, because the best shortcut of a detour ends on a node in
// the middle of a straight run. The result keeps the ends, is never longer than the input
// (triangle inequality) and every segment is free if the input's moves were. Cost: O(n)
// segment walks of up to the path's length each. `out` may not alias `path`.
// With `clearance` (ours; docs/plan.md), a shortcut from node i to node j must also not pass
// through a cell of higher clearance level than the highest of nodes i + 1 ... j (sampled every
// half cell, over the whole path: the search's clearance_range_m does not limit it), so the
// path keeps the room the clearance-weighted search gave it. The test is one-sided: once a node
// of the run has level 2 any free shortcut over it is taken; and where the level drops away
// from node i, the samples still in node i's cell keep the shortcut from starting there, so a
// vertex one cell along is kept. Cost: plus up to 2 samples per cell of 20 reads each.
void PrunePath(const map::OccupancyMap& map, const Path& path, map::UnknownIs unknown, Path& out,
               const ClearanceProbes* clearance = nullptr);

// Length of the polyline [m].
double PathLength(const Path& path);

// The point of the path nearest p_W: its segment (path[segment] to path[segment + 1]), arc
// length and position. A one-point path projects onto that point. O(n).
struct PathProjection {
  int segment = 0;
  double s_m = 0.0;
  Eigen::Vector3d p_W = Eigen::Vector3d::Zero();
  double distance_m = 0.0;
};
PathProjection ProjectOntoPath(const Path& path, const Eigen::Vector3d& p_W);

// The point at arc length s_m, clamped to [0, length].
Eigen::Vector3d PointAtArc(const Path& path, double s_m);

// The MPC's reference (spec 40 section 3): n points, the first the path point nearest p_W,
// then each speed_mps * dt_s farther along the path, clipped to the path's end. `out` is
// resized to n. An empty path gives n copies of p_W.
void SampleReference(const Path& path, const Eigen::Vector3d& p_W, double speed_mps, double dt_s, int n, Path& out);

// The replanning policy's test: is the path from arc length from_s_m to its end free in both
// layers (inflated static and dynamic), segment by segment with SegmentFree?
struct PathCheck {
  bool free = true;
  int blocked_segment = -1;  // first segment that collides, -1 if none
};
PathCheck CheckPath(const map::OccupancyMap& map, const Path& path, double from_s_m, map::UnknownIs unknown);

}  // namespace dynfly::plan

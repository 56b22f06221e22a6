// Safe flight corridors (spec 40 section 2): convex polytopes around the reference path,
// grown from STATIC occupied points only (the paper's change from IPC), for the MPC's
// position constraints C_n p_n <= d_n.
//
// One polytope around a seed segment a-b (a point when a = b), from the obstacle points P
// within d_rad of the bounding box B = box(a, b) grown by box_margin_m (clipped to the flying
// box [bounds_min_m, bounds_max_m] but always holding the seed), so the box follows the seed and the
// robot (IPC issue 4: a seed outside a fixed box left the MPC without a corridor):
//  1. Ellipsoid E = {x : |D^-1 R^T (x - c)| <= 1} with c = (a + b) / 2, first axis along b - a
//     with semi-axis |b - a| / 2 (so a and b lie in E), the two others shrunk in turn until no
//     point of P is inside E (the first to the nearest point across the segment, the second
//     then along the remaining free direction), as in Liu et al.'s decomposition; a point seed
//     gets the ball to its nearest point.
//  2. Greedy separating half-spaces in the ellipsoid metric (FIRI's one-pass form): in the
//     normalized coordinates q = D^-1 R^T (p - c) take the remaining point p* of smallest |q|
//     and the plane tangent at p* to the scaled ellipsoid through it, moved inward by
//     inflation_m (d_rad); if the moved plane would cut the seed, take instead the plane facing
//     p* from its nearest seed point s, moved inward by d_rad, which holds the whole seed when
//     |p* - s| >= d_rad. Drop every point on or beyond the unmoved plane and repeat until no
//     point remains: every point of P ends at least d_rad outside the polytope and the seed
//     inside it. B's six planes close it.
//  3. Only an obstacle point closer than d_rad to the seed breaks this; its plane then passes
//     through the seed (kSeedRelaxed) and that point is less than d_rad outside.
//  4. The robot must be inside (IPC issue 8: a current state outside the corridor makes the QP
//     infeasible): a plane that leaves keep_inside outside is moved out just enough to pass
//     through it (kRobotRelaxed). For the first polytope the robot is on the seed, so this
//     happens only with an obstacle closer than d_rad to it.
// Cost: O(|P|) for the ellipsoid plus one pass over the remaining points per plane (each pass
// also finds the next nearest point), O(|P| K) for K planes in the worst case. No allocation
// once the buffers have grown to the largest input.
//
// Two polytopes along the path (IPC's scheme): the first seeded on the segment from the robot
// to the path point nearest it (so it holds the robot), the second on the segment from that
// path point to the farthest path point within horizon_length_m of arc that is visible from it
// in the static layer. AssignSteps gives MPC step n the first polytope while its reference
// point is inside it, the second after.
#pragma once

#include <cstdint>
#include <vector>

#include "dynfly/core/options.hpp"
#include "dynfly/map/occupancy_map.hpp"
#include "dynfly/plan/path.hpp"

namespace dynfly::plan {

// The half-space n . x <= d, |n| = 1.
struct HalfSpace {
  Eigen::Vector3d n = Eigen::Vector3d::UnitX();
  double d = 0.0;
  double SignedDistance(const Eigen::Vector3d& x) const { return n.dot(x) - d; }  // > 0 outside
};

struct Polytope {
  std::vector<HalfSpace> planes;  // obstacle planes first, then the six box planes
  int obstacle_planes = 0;
  // Largest signed distance over the planes (<= 0 inside). -inf for no planes.
  double MaxViolation(const Eigen::Vector3d& x) const;
  bool Contains(const Eigen::Vector3d& x, double tolerance_m = 1e-9) const { return MaxViolation(x) <= tolerance_m; }
};

struct CorridorOptions {
  double inflation_m = 0.3;        // d_rad: planes move inward by this; spec 30 / the paper
  double box_margin_m = 1.5;       // bounding box = seed's box grown by this; our choice (covers 1.5 s of MPC deviation)
  // Flying box in W the corridor is clipped to: above the benchmark scenes' ground z = 0, below
  // 5 m, unbounded in x and y; the Navigator sets it from the scene. Ours.
  Eigen::Vector3d bounds_min_m = Eigen::Vector3d(-1e6, -1e6, 0.0);
  Eigen::Vector3d bounds_max_m = Eigen::Vector3d(1e6, 1e6, 5.0);
  double horizon_length_m = 4.5;   // second seed reaches this far along the path: 3 m/s * N dt = 1.5 s; spec 40
  double min_axis_m = 0.01;        // lower clamp of the ellipsoid's axes (an obstacle on the seed); our choice
  bool unknown_is_free = true;     // visibility of the second seed treats unknown cells as free (as the A*)

  template <class Self, class V>
  static void VisitFields(Self& s, V& v) {
    v("inflation_m", s.inflation_m, "m", "every obstacle plane moves inward by this (d_rad)");
    v("box_margin_m", s.box_margin_m, "m", "the bounding box is the seed's box grown by this");
    v("bounds_min_m", s.bounds_min_m, "m", "the bounding box is clipped to this lower corner (but always holds the seed)");
    v("bounds_max_m", s.bounds_max_m, "m", "... and to this upper corner");
    v("horizon_length_m", s.horizon_length_m, "m", "the second polytope's seed reaches this far along the path");
    v("min_axis_m", s.min_axis_m, "m", "lower clamp of the seed ellipsoid's axes");
    v("unknown_is_free", s.unknown_is_free, "-", "unknown cells do not block the second seed's visibility");
  }
  Status Validate() const;
};

enum class PolytopeStatus : std::uint8_t {
  kOk = 0,
  kSeedRelaxed,   // an obstacle point closer than inflation_m to the seed: its plane passes through the seed
  kRobotRelaxed,  // keep_inside was outside: planes moved out to pass through it
  kInvalidInput,  // non-finite seed or robot
};
const char* ToString(PolytopeStatus s);

struct Corridor {
  Polytope polytopes[2];
  int count = 0;
  PolytopeStatus status[2] = {PolytopeStatus::kInvalidInput, PolytopeStatus::kInvalidInput};
  Eigen::Vector3d seed_a[2], seed_b[2];
  bool contains_robot = false;  // false only for invalid input
  int obstacle_points = 0;      // static points gathered from the map
  double time_ms = 0.0;

  // For each reference point, the polytope of its MPC step: 0 while the points are inside the
  // first polytope, 1 from the first one outside it on (when there are two). `index` is resized.
  void AssignSteps(const Path& refs, std::vector<int>& index) const;
};

class CorridorBuilder {
 public:
  explicit CorridorBuilder(const CorridorOptions& options = {});  // throws dynfly::Error on invalid options

  // One polytope around the seed a-b from `points` (only those in the box matter). If
  // keep_inside is given (the robot), the result contains it. Never throws.
  PolytopeStatus Build(const Eigen::Vector3d& a_W, const Eigen::Vector3d& b_W, const std::vector<Eigen::Vector3d>& points_W,
                       const Eigen::Vector3d* keep_inside_W, Polytope& out);

  // The two polytopes of the back end for the robot at p_W on `path` (static layer of `map`).
  void BuildAlongPath(const map::OccupancyMap& map, const Path& path, const Eigen::Vector3d& p_W, Corridor& out);

  const CorridorOptions& options() const { return options_; }

 private:
  CorridorOptions options_;
  std::vector<float> qx_, qy_, qz_, qn_;  // normalized coordinates and squared norms of the active points
  std::vector<Eigen::Vector3d> points_, box_points_;
};

}  // namespace dynfly::plan

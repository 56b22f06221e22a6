// The two-layer robocentric occupancy map (spec 30): ROG-Map's probabilistic layer built
// from STATIC points only, plus a binary dynamic layer swept by the tracks' predictions.
//
// Window: a box of N = window_size / resolution cells per axis around the robot, one flat
// array per layer allocated once and addressed as a ring buffer (local index = global cell
// index mod N). When the robot is more than slide_threshold_m from the window's center cell
// the window jumps to the robot's cell; only the slabs that leave are reset, nothing is copied.
// Outside the window a cell is unknown.
//
// Static layer: log-odds per cell. A ray from the sensor to each point marks the cells it
// crosses as misses (3D DDA) and the end cell as a hit; in one batch a hit wins over misses.
// With dedupe_end_cells (default) only the first point of each end cell casts its ray (hit
// rays and rays cut at the range apart).
// A point beyond ray_range_m is pulled back to the range and its ray counts as misses only;
// with far_hit_range_m set (off by default) its own cell within that range is a hit as well
// (nothing between the cut and it). A cell is occupied when its probability is >= p_occ,
// free when <= p_free, unknown in between (and before any update). Inflation by
// inflation_radius_m is kept incrementally: a cell that becomes solid (occupied, or
// extruded as below; or stops being) adds (or removes) one count on every cell of a ball of
// that radius around it, so the cost follows the changes, not the map size.
//
// Unseen space under what was seen (extrude_below_occupied, ours; docs/map.md): an unknown
// cell (never updated, or between p_free and p_occ) whose cell above is occupied or itself
// such a cell is solid too, down to the first free or occupied cell or extrude_min_z_m.
// Trunks and walls stand on the ground, but a sensor that does not look down (the Mid-360
// sees 7 degrees below the horizon, the camera 29) leaves their lower parts unseen where the
// vehicle descends next to them, and an optimistic planner took that unknown space for free.
// Solid cells inflate as occupied ones do; StaticState still gives the observed state (an
// extruded cell is unknown); StaticExtruded tells them apart. A cell whose state changes
// re-derives the bytes of its column below it, down to the first that does not change; a
// slide down, the column at its new top and at its first entering cell.
//
// Cost: O(cells crossed) per batch plus O((changed + newly solid or no longer solid cells) *
// kernel); a point query is O(1).
// Rays are walked 16 to a vector with AVX-512 where the CPU has it (simd_ray_walk), one by
// one otherwise: the same cells either way.
//
// Dynamic layer: binary. UpdateDynamic() clears the cells it marked last time, then marks
// every cell that the track's cuboid, inflated by inflation_radius_m + speed_inflation_s *
// speed, touches at any time of the prediction horizon: an exact sweep for predictions of
// degree <= 2 (per xy column, the time intervals in which the moving box covers it, then the
// z range of the center over them, apex included), so a fast or curving object leaves no
// gaps and every cell is written once per track, as runs along z.
// A track unseen for more than unseen_after_s (out of view, or hidden) is swept from
// unseen_trail_s before t_now as well, along its fitted motion run back: where it is now is a
// guess, and an object that left the view may come back along its path (a reciprocating
// obstacle turning out of sight). A* then keeps off where the fit says it was (its current
// fit, not its recorded centers: after a restart at a turn, that is the far side of the turn).
// Cost: proportional to the columns of the swept footprint (a memset per column run), and
// clearing to the runs marked last time.
#pragma once

#include <cstdint>
#include <vector>

#include "dynfly/core/obstacle.hpp"
#include "dynfly/core/options.hpp"

namespace dynfly::map {

namespace detail {
struct WalkOutput;  // ray_walk.hpp (internal)
}  // namespace detail

struct MapOptions {
  double resolution_m = 0.1;                                  // cell size; issue 5 / ROG-Map configs use 0.1
  Eigen::Vector3d window_size_m = Eigen::Vector3d(20, 20, 6); // spec 30 example window
  double slide_threshold_m = 0.3;                             // spec 30
  double ray_range_m = 5.0;                                   // rays are cut here (miss-only beyond); issue 5
  double far_hit_range_m = 0.0;                               // farther points hit their cells; 0: off (spec 30); ours
  double p_hit = 0.9;                                         // spec 30 / ROG-Map
  double p_miss = 0.49;
  double p_free = 0.499;
  double p_occ = 0.85;
  double p_min = 0.12;                                        // clamp
  double p_max = 0.98;
  double inflation_radius_m = 0.3;                            // d_rad; spec 30
  double speed_inflation_s = 0.01;                            // k of d_rad + k * speed; the paper
  double horizon_s = 1.5;                                     // prediction horizon swept by the dynamic layer (N * dt)
  double unseen_trail_s = 1.0;                                // an unseen track is swept from this before now; ours
  double unseen_after_s = 0.05;                               // ... once unseen this long (1.5 frames at 30 Hz); ours
  bool dedupe_end_cells = true;                               // one ray per end cell and batch (ROG-Map's input filter)
  bool simd_ray_walk = true;  // walk rays 16 at a time with AVX-512 where the CPU has it
  bool extrude_below_occupied = true;  // unknown cells under an occupied or extruded one: solid; ours
  double extrude_min_z_m = 0.0;        // ... if their centers are at least this high (W); ours

  template <class Self, class V>
  static void VisitFields(Self& s, V& v) {
    v("resolution_m", s.resolution_m, "m", "cell size");
    v("window_size_m", s.window_size_m, "m", "size of the robocentric window per axis");
    v("slide_threshold_m", s.slide_threshold_m, "m", "the window jumps when the robot is this far from its center");
    v("ray_range_m", s.ray_range_m, "m", "rays are cut at this range; beyond it points count as misses only");
    v("far_hit_range_m", s.far_hit_range_m, "m",
      "a point beyond ray_range_m but within this range also marks its own cell as a hit (no misses between); 0, or "
      "any value up to ray_range_m, disables (the default, as spec 30)");
    v("p_hit", s.p_hit, "-", "hit probability of the sensor model");
    v("p_miss", s.p_miss, "-", "miss probability of the sensor model");
    v("p_free", s.p_free, "-", "a cell at or below this probability is free");
    v("p_occ", s.p_occ, "-", "a cell at or above this probability is occupied");
    v("p_min", s.p_min, "-", "lower clamp of the cell probability");
    v("p_max", s.p_max, "-", "upper clamp of the cell probability");
    v("inflation_radius_m", s.inflation_radius_m, "m", "static obstacles are inflated by this radius (d_rad)");
    v("speed_inflation_s", s.speed_inflation_s, "s", "dynamic cuboids are inflated by d_rad + this * speed");
    v("horizon_s", s.horizon_s, "s", "prediction horizon swept into the dynamic layer");
    v("unseen_trail_s", s.unseen_trail_s, "s",
      "a track unseen for more than unseen_after_s is also swept over this long before now, along its fitted motion; 0 "
      "disables");
    v("unseen_after_s", s.unseen_after_s, "s", "time without detection after which a track's sweep has its trail");
    v("dedupe_end_cells", s.dedupe_end_cells, "-", "cast one ray per end cell and batch (the first point in it)");
    v("simd_ray_walk", s.simd_ray_walk, "-",
      "walk rays 16 at a time with AVX-512 when the CPU has it (the same cells as the scalar walk)");
    v("extrude_below_occupied", s.extrude_below_occupied, "-",
      "an unknown cell under an occupied cell (or under such a cell) is solid: inflated and blocking like an "
      "occupied one");
    v("extrude_min_z_m", s.extrude_min_z_m, "m",
      "only cells whose center is at least this high (W) are extruded; the ground, or the flight box's floor less "
      "inflation_radius_m");
  }
  Status Validate() const;
};

enum class CellState : std::uint8_t { kUnknown = 0, kFree = 1, kOccupied = 2 };
// How a query treats unknown cells (and cells outside the window).
enum class UnknownIs : std::uint8_t { kFree = 0, kOccupied = 1 };

struct MapStats {
  std::size_t rays = 0;
  std::size_t far_hits = 0;       // distinct cells of the last static update hit only by points beyond ray_range_m
  std::size_t cells_visited = 0;  // cells the rays of the last static update visited, repeats and end cells included
  std::size_t cells_touched = 0;  // distinct cells the last static update updated (hit or miss)
  std::size_t cells_changed = 0;  // occupied-state changes of the last static update
  std::size_t dynamic_cells = 0;  // cell marks of the last dynamic update (a cell two tracks sweep counts twice)
  double static_update_ms = 0.0;
  double dynamic_update_ms = 0.0;
  std::size_t slides = 0;
};

class OccupancyMap {
 public:
  using Cell = Eigen::Vector3i;  // global cell index: floor(p / resolution)

  explicit OccupancyMap(const MapOptions& options = {});

  // Moves the window to the robot (when it is more than slide_threshold_m from the center).
  // Refuses a non-finite position or one farther than 1e6 m from the world origin.
  Status SetRobotPosition(const Eigen::Vector3d& p_W);
  // One batch of static points seen from origin_W (which must lie in the window).
  Status InsertStaticPoints(const Eigen::Vector3d& origin_W, const std::vector<Eigen::Vector3f>& points_W);
  // Replaces the dynamic layer with the sweep of `tracks` over [t_now_s, t_now_s + horizon_s]
  // (from t_now_s - unseen_trail_s for a track last seen more than unseen_after_s before t_now_s).
  // A track with a non-finite last_seen_s is refused.
  Status UpdateDynamic(const std::vector<TrackedObstacle>& tracks, double t_now_s);
  void ClearDynamic();

  // Queries. Cells outside the window are unknown.
  Cell CellOf(const Eigen::Vector3d& p_W) const;
  Eigen::Vector3d CellCenter(const Cell& c) const;
  bool InWindow(const Cell& c) const;
  CellState StaticState(const Cell& c) const;
  double StaticProbability(const Cell& c) const;
  bool StaticOccupied(const Cell& c, UnknownIs unknown) const;     // raw
  bool StaticInflated(const Cell& c, UnknownIs unknown) const;     // within d_rad of a solid cell
  // Unknown, but solid as the column above it is (extrude_below_occupied).
  bool StaticExtruded(const Cell& c) const;
  bool DynamicOccupied(const Cell& c) const;
  // Every cell of the dynamic layer, once each, sorted (for display and tests; allocates).
  // Cost: the cells marked by the last update, plus a sort.
  void DynamicCells(std::vector<Cell>& out) const;
  // Occupied in either layer (static inflated, or dynamic).
  bool Blocked(const Cell& c, UnknownIs unknown) const;
  bool Blocked(const Eigen::Vector3d& p_W, UnknownIs unknown) const;
  // True if no cell crossed by the segment a-b is blocked (inflated static or dynamic); the
  // parts outside the window are unknown (so false with UnknownIs::kOccupied). False for a
  // non-finite end. Cost: the cells crossed inside the window.
  bool LineOfSight(const Eigen::Vector3d& a_W, const Eigen::Vector3d& b_W, UnknownIs unknown) const;
  // The same against the static inflated layer alone (the corridor's visibility test).
  bool StaticLineOfSight(const Eigen::Vector3d& a_W, const Eigen::Vector3d& b_W, UnknownIs unknown) const;
  // Centers of the solid static cells (occupied or extruded) in the box [lo, hi] (the corridor
  // builder's input).
  void StaticOccupiedPoints(const Eigen::Vector3d& lo_W, const Eigen::Vector3d& hi_W, std::vector<Eigen::Vector3d>& out) const;
  // Searches over the window (the planner's A*) address a cell by its window-relative index
  // u = c - window_min() (0 <= u < size() per axis): LocalOfWindow gives its slot, and
  // BlockedLocal what Blocked(c) gives. No checks: u must be in range. O(1).
  std::size_t LocalOfWindow(int ux, int uy, int uz) const {
    const std::uint32_t* tab = axis_table_.data();
    return tab[ux] + tab[n_.x() + uy] + tab[n_.x() + n_.y() + uz];
  }
  bool BlockedLocal(std::size_t li, UnknownIs unknown) const {
    return dynamic_[li] != 0 || StaticInflatedLocal(li, unknown);
  }
  // What StaticInflated(c) gives, for the window-relative slot li (no checks). O(1).
  bool StaticInflatedLocal(std::size_t li, UnknownIs unknown) const {
    if (inflation_[li] > 0) return true;
    return unknown == UnknownIs::kOccupied && (solid_[li] & kOccupiedBit) == 0 && log_odds_[li] > l_free_;
  }
  // Number of solid cells (occupied or extruded) within the inflation ball of c (what
  // StaticInflated tests).
  int InflationCount(const Cell& c) const;

  const MapOptions& options() const { return options_; }
  const Cell& window_min() const { return window_min_; }  // global index of the window's first cell
  const Eigen::Vector3i& size() const { return n_; }
  const MapStats& stats() const { return stats_; }
  // True if static updates walk rays with AVX-512 (options.simd_ray_walk and a CPU that has it).
  bool simd_ray_walk() const { return simd_walk_; }
  std::size_t MemoryBytes() const;
  const std::vector<Eigen::Vector3i>& InflationKernel() const { return kernel_; }

 private:
  std::size_t Local(const Cell& c) const;  // c must be in the window
  Cell GlobalOfLocal(std::size_t li) const;  // the inverse of Local
  template <class BlockedFn>
  bool Walk(const Eigen::Vector3d& a_W, const Eigen::Vector3d& b_W, UnknownIs unknown, BlockedFn blocked) const;
  // Re-derives the solid byte of window-relative cell (ux, uy, uz) from its log-odds and the
  // cell above, then of the cells below, down to the first whose byte does not change; a cell
  // whose solidity changes adds or removes its kernel. O(cells changed * kernel).
  void RefreshColumn(int ux, int uy, int uz);
  // Adds delta (modulo 2^16) to the inflation count of the cells of c's inflation kernel
  // within [lo, hi) (window-relative cells). O(kernel cells).
  void AddKernel(const Cell& c, std::uint16_t delta, const Eigen::Vector3i& lo, const Eigen::Vector3i& hi);
  void Slide(const Cell& new_min);
  void SetWindowMin(const Cell& c);
  void MarkSweep(const TrackedObstacle& track, double t_now_s);
  // Up to three time intervals of [0, H].
  struct Intervals {
    double lo[3] = {0, 0, 0};
    double hi[3] = {0, 0, 0};
    int count = 0;
  };
  struct Range {
    double lo, hi;
  };
  // {s in [0, H] : lo <= a + b s + c s^2 <= hi}.
  static Intervals Band(double a, double b, double c, double lo, double hi, double H);
  // Range of a + b s + c s^2 over [s0, s1].
  static Range AxisRange(double a, double b, double c, double s0, double s1);
  std::vector<Intervals> sweep_x_, sweep_y_;
  void MarkColumn(int x, int y, int z0, int z1);
  void MarkRun(std::size_t start, std::size_t length);

  MapOptions options_;
  Eigen::Vector3i n_;
  Cell window_min_;
  bool placed_ = false;
  double inv_res_ = 10.0;
  float l_hit_, l_miss_, l_free_, l_occ_, l_min_, l_max_;
  std::vector<float> log_odds_;
  // Per cell: kOccupiedBit (log-odds >= l_occ) or kExtrudedBit (unknown, under a solid cell); a
  // cell is solid, and inflates, when either is set.
  static constexpr std::uint8_t kOccupiedBit = 1;
  static constexpr std::uint8_t kExtrudedBit = 2;
  std::vector<std::uint8_t> solid_;
  int extrude_floor_u_ = 0;             // window-relative z of the lowest cell that may be extruded
  std::vector<std::uint32_t> changed_;  // cells of the current batch whose state changed
  std::vector<std::uint16_t> inflation_;
  std::vector<std::uint8_t> dynamic_;
  struct Run {
    std::uint32_t start;
    std::uint32_t length;
  };
  std::vector<Run> marked_;  // runs of dynamic cells marked by the last update
  std::vector<std::uint32_t> touched_bits_, hit_bits_;  // per cell, for the current batch; cleared after it
  // The rays of the current batch (window-relative cell units), and the same sorted by length
  // for the packet walker.
  std::vector<float> ray_end_[3], sorted_end_[3];
  std::vector<std::int32_t> ray_total_, sorted_total_;
  std::vector<std::uint8_t> ray_hit_, sorted_hit_;
  std::vector<std::size_t> sort_count_;
  bool simd_walk_ = false;
  // Walks the batch's rays one by one into the same output as the packet walker.
  void WalkScalar(const float o[3], const int u0[3], std::uint32_t li0, std::size_t n_rays, detail::WalkOutput& out);
  Eigen::Vector3i window_min_local_;       // local index of window_min_, per axis
  std::vector<std::uint32_t> misses_;      // every cell touched by the current batch, once (the walkers list them)
  std::vector<std::uint32_t> axis_table_;  // per-axis local offsets of the window-relative coordinate
  Eigen::Vector3d base_W_ = Eigen::Vector3d::Zero();  // corner of the window's first cell
  std::vector<std::uint64_t> end_bits_, end_cut_bits_;  // end cells already cast in the batch (hit / cut rays)
  std::vector<std::uint32_t> far_hits_;                 // cells hit beyond ray_range_m this batch (far_hit_range_m)
  std::vector<std::uint32_t> ends_;  // cells set in end_bits_ / end_cut_bits_ this batch, to clear them
  std::vector<Eigen::Vector3i> kernel_;
  // The kernel as runs along z (the layers' contiguous axis): offsets dx, dy, z0 and a length.
  struct KernelRun {
    int dx, dy, z0, len;
  };
  std::vector<KernelRun> kernel_runs_;
  MapStats stats_;
};

}  // namespace dynfly::map

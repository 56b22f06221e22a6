// The front end's reference-path search (spec 40 section 1): A* over the map window.
//
// Graph: the cells of the window whose centers lie in the flight box [bounds_min_m,
// bounds_max_m] (a height band and, if given, the flying area), 26-connected,
// edge cost = distance between cell centers (1, sqrt 2 or sqrt 3 cells), times the clearance
// factor of the cell entered (1 to 1 + clearance_weight: clearance.hpp). A cell is passable
// only if it is free in BOTH layers: not within d_rad of a static occupied cell (the map's
// inflation) and not swept by a predicted obstacle (OccupancyMap::Blocked); unknown cells are
// passable or not by `unknown_is_free`.
// Heuristic: the octile distance in 3D, h = d1 + (sqrt2 - 1) d2 + (sqrt3 - sqrt2) d3 for the
// sorted axis offsets d1 >= d2 >= d3, which is the exact cost on an empty grid (consistent;
// the clearance factor only raises edge costs, so it stays a lower bound),
// scaled by (1 + tie_breaker): among paths of nearly equal cost A* prefers the one closer to
// the goal. It is also weighted by heuristic_weight w (weighted A*): the path found costs at
// most w (1 + tie_breaker) times the optimum. With w = 1 the search is optimal up to the
// tie-breaker (the tests check it against Dijkstra); the default w = 1.3 is our measured
// choice: in paper_scene2 clutter it expands 9x fewer nodes (median 5.3 -> 0.8 ms) for pruned
// paths 1.0 % longer (docs/plan.md), since 3D clutter at 0.1 m makes the optimal search fill
// the volume in front of every box.
// Goal outside the window (or the flight box): projected along the line from the start onto
// the border of their intersection, `goal_margin_m` inside the window's. Start or goal in an
// obstacle: moved to the nearest passable cell (Euclidean) within `max_snap_m`.
// Budget: at most `max_expansions` node expansions and `max_time_ms` of wall time; exceeding
// either returns kBudgetExceeded.
// Memory: the search state is 10 bytes per window cell (cost, heap slot, parent move, clearance
// level) plus a list of the cells a search touched (4 bytes per cell, to reset them afterwards
// at a cost proportional to the search) and an indexed binary heap of 8 bytes per slot,
// allocated once in the constructor; a search allocates nothing unless the output path outgrows
// its capacity (reserved for 4096 nodes).
// Cost: O(E log E) for E expanded nodes (26 neighbours each, plus up to 20 cell reads for the
// clearance level of each new cell); on an empty grid E is about the path length in cells
// thanks to the tie-breaker.
#pragma once

#include <cstdint>
#include <vector>

#include "dynfly/core/options.hpp"
#include "dynfly/map/occupancy_map.hpp"
#include "dynfly/plan/clearance.hpp"

namespace dynfly::plan {

struct SearchOptions {
  double tie_breaker = 1e-3;    // h is scaled by 1 + this; ~1 / (longest path in cells), IPC's order
  double heuristic_weight = 1.3;  // weighted A*; 1 = optimal. Our measurement (docs/plan.md)
  int max_expansions = 200000;  // node budget (a 20 x 20 x 6 m window has 2.4 M cells); our choice
  double max_time_ms = 20.0;    // wall-time budget, 0 = none; two front-end periods at 30 Hz+, our choice
  // Flight box in W: the band z in [0.3, 4] m over the benchmark scenes' ground z = 0 (their
  // tallest boxes reach 5 m), unbounded in x and y; the Navigator sets it from the scene. Ours.
  Eigen::Vector3d bounds_min_m = Eigen::Vector3d(-1e6, -1e6, 0.3);
  Eigen::Vector3d bounds_max_m = Eigen::Vector3d(1e6, 1e6, 4.0);
  bool unknown_is_free = true;  // unknown cells passable: a camera sees a cone, IPC plans optimistically
  double goal_margin_m = 0.3;   // a projected goal is this far inside the window border; our choice
  double max_snap_m = 1.0;      // how far a blocked start or goal may be moved to a free cell; our choice
  // Clearance cost (ours; docs/plan.md): a move into a cell of clearance level L (clearance.hpp:
  // 2 with an inflated static cell clearance_near_m away, 1 with one clearance_far_m away)
  // costs (1 + clearance_weight x L / 2) times its length, so the path keeps off the inflated
  // obstacles where there is room and still passes a gap where there is none. 0: off.
  // Only cells within clearance_range_m of the start have a level: the part of the path the
  // corridors and the MPC fly before the next replans (4.5 m at 3 m/s); beyond it the search
  // stays greedy, which bounds its time (docs/plan.md). Measured in closed loop against 0.2 /
  // 0.4 m, 0.4 / 0.8 m, weight 2 and ranges 3 m and unbounded.
  double clearance_weight = 1.0;
  double clearance_near_m = 0.3;
  double clearance_far_m = 0.6;
  double clearance_range_m = 5.0;

  template <class Self, class V>
  static void VisitFields(Self& s, V& v) {
    v("tie_breaker", s.tie_breaker, "-", "the heuristic is scaled by 1 + this, preferring nodes nearer the goal among equal costs");
    v("heuristic_weight", s.heuristic_weight, "-", "weighted A*: the path costs at most weight * (1 + tie_breaker) times the optimum (1 = optimal)");
    v("max_expansions", s.max_expansions, "-", "node expansions before the search gives up with budget_exceeded");
    v("max_time_ms", s.max_time_ms, "ms", "wall time before the search gives up with budget_exceeded (0 = no limit)");
    v("bounds_min_m", s.bounds_min_m, "m", "lower corner of the box the path's cell centers must lie in (W)");
    v("bounds_max_m", s.bounds_max_m, "m", "upper corner of that box (W)");
    v("unknown_is_free", s.unknown_is_free, "-",
      "unknown cells (neither free nor occupied) are passable, except where the map extrudes them");
    v("goal_margin_m", s.goal_margin_m, "m", "a goal outside the window is projected this far inside its border");
    v("max_snap_m", s.max_snap_m, "m", "a start or goal in an obstacle is moved to the nearest free cell within this distance");
    v("clearance_weight", s.clearance_weight, "-",
      "a move into a cell near the inflated static layer costs up to 1 + this times its length (0 = off)");
    v("clearance_near_m", s.clearance_near_m, "m",
      "an inflated static cell this far away gives a cell the full clearance cost");
    v("clearance_far_m", s.clearance_far_m, "m",
      "an inflated static cell this far away (none nearer) gives half of it");
    v("clearance_range_m", s.clearance_range_m, "m",
      "only cells within this distance of the start have a clearance cost");
  }
  Status Validate() const;
  map::UnknownIs unknown() const { return unknown_is_free ? map::UnknownIs::kFree : map::UnknownIs::kOccupied; }
};

enum class SearchStatus : std::uint8_t {
  kFound = 0,
  kNoPath,          // every cell reachable from the start was expanded without meeting the goal
  kStartBlocked,    // no passable cell within max_snap_m of the start
  kGoalBlocked,     // no passable cell within max_snap_m of the (local) goal
  kBudgetExceeded,  // max_expansions or max_time_ms reached
  kInvalidInput,    // non-finite start or goal, start outside the window, flight box outside the window
};
const char* ToString(SearchStatus s);

struct SearchResult {
  SearchStatus status = SearchStatus::kInvalidInput;
  std::string message;              // why, for a status other than kFound
  std::vector<Eigen::Vector3d> path;  // start ... local goal, cell centers between; empty unless kFound
  Eigen::Vector3d local_goal_W = Eigen::Vector3d::Zero();  // the goal searched for (projected, snapped)
  bool goal_projected = false;      // the goal was outside the window or the flight box
  bool start_snapped = false;       // the start was blocked and moved
  bool goal_snapped = false;
  double cost_m = 0.0;              // grid path length from the start cell to the goal cell
  int expansions = 0;
  double time_ms = 0.0;
};

class AStar {
 public:
  // Sized for `map`'s window (which must outlive the searcher). Throws dynfly::Error on
  // invalid options.
  explicit AStar(const map::OccupancyMap& map, const SearchOptions& options = {});

  // Searches from start_W to goal_W on the map as it stands. `result` is reused: keep one
  // around to avoid allocation. Never throws.
  void Search(const Eigen::Vector3d& start_W, const Eigen::Vector3d& goal_W, SearchResult& result);
  SearchResult Search(const Eigen::Vector3d& start_W, const Eigen::Vector3d& goal_W) {
    SearchResult r;
    Search(start_W, goal_W, r);
    return r;
  }

  const SearchOptions& options() const { return options_; }
  // The clearance probes of the search, for the pruning that keeps its room; null when the
  // search has no clearance cost (clearance_weight 0).
  const ClearanceProbes* clearance() const { return options_.clearance_weight > 0.0 ? &clearance_ : nullptr; }
  std::size_t MemoryBytes() const;

 private:
  // 8 bytes, so that the 26 neighbours of a node span few cache lines.
  struct Node {
    float g;
    std::uint32_t state;  // kUntouched, kClosed (expanded or blocked), or 1 + heap position
  };
  struct HeapEntry {
    float f;
    std::uint32_t id;
  };
  static constexpr std::uint32_t kUntouched = 0;
  static constexpr std::uint32_t kClosed = 0xFFFFFFFFu;

  bool Passable(int ux, int uy, int uz) const;
  bool InBox(const Eigen::Vector3i& u) const { return (u.array() >= lo_u_.array()).all() && (u.array() <= hi_u_.array()).all(); }
  // Nearest passable window cell to u within max_snap_m; false if none.
  bool Snap(Eigen::Vector3i& u) const;
  float Heuristic(int ux, int uy, int uz) const;
  void HeapPush(std::uint32_t id, float f);
  void HeapDecrease(std::uint32_t pos, float f);
  std::uint32_t HeapPop();
  void SiftUp(std::uint32_t pos);
  void SiftDown(std::uint32_t pos);
  void ResetTouched();

  const map::OccupancyMap& map_;
  SearchOptions options_;
  ClearanceProbes clearance_;
  std::array<float, 3> level_factor_{1.0f, 1.0f, 1.0f};  // edge cost factor per clearance level
  map::UnknownIs unknown_;
  Eigen::Vector3i n_;
  std::vector<Node> nodes_;             // per window cell; all kUntouched between searches
  std::vector<std::uint8_t> parent_;    // per window cell: the move (0..25) that reached it
  std::vector<std::uint8_t> level_;     // per window cell: its clearance level, set when first touched
  std::vector<std::uint32_t> touched_;  // cells written by the current search, reset at its end
  std::size_t touched_count_ = 0;
  std::vector<HeapEntry> heap_;
  std::uint32_t heap_size_ = 0;
  Eigen::Vector3i lo_u_ = Eigen::Vector3i::Zero(), hi_u_ = Eigen::Vector3i::Zero();  // flight box in window cells
  Eigen::Vector3i goal_u_ = Eigen::Vector3i::Zero();
  float h_scale_ = 1.0f;
  std::vector<Eigen::Vector3i> snap_offsets_;  // cell offsets within max_snap_m, nearest first
};

}  // namespace dynfly::plan

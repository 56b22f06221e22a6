// The front end's clearance cost: the levels (clearance.hpp), the search that weighs them
// (checked against Dijkstra with the same costs) and the pruning that keeps their room.
#include "dynfly/plan/clearance.hpp"

#include <gtest/gtest.h>

#include <random>

#include "dynfly/plan/astar.hpp"
#include "dynfly/plan/path.hpp"
#include "plan_fixtures.hpp"

namespace dynfly::plan {
namespace {

using testing::Occupy;
using testing::SmallWindow;
using Cell = map::OccupancyMap::Cell;
constexpr map::UnknownIs kFree = map::UnknownIs::kFree;

SearchOptions Optimal() {
  SearchOptions o;
  o.max_time_ms = 0.0;
  o.heuristic_weight = 1.0;
  o.bounds_min_m.z() = -100.0;
  o.bounds_max_m.z() = 100.0;
  o.goal_margin_m = 0.0;
  o.clearance_range_m = 1e3;  // every cell has its level (the Dijkstra oracle's costs)
  return o;
}

int LevelOf(const map::OccupancyMap& m, const ClearanceProbes& probes, const Cell& c) {
  const Eigen::Vector3i u = c - m.window_min();
  return probes.Level(m, u.x(), u.y(), u.z(), kFree);
}

TEST(ClearanceProbes, LevelsFollowTheDistanceToTheInflatedStaticLayer) {
  map::OccupancyMap m(SmallWindow(0.0, Eigen::Vector3d(4, 4, 2)));
  const Eigen::Vector3d robot(0.05, 0.05, 1.05);
  ASSERT_TRUE(m.SetRobotPosition(robot).ok());
  const Cell o = m.CellOf(Eigen::Vector3d(0.55, 0.05, 1.05));
  Occupy(m, robot, {m.CellCenter(o)});
  ASSERT_TRUE(m.StaticInflated(o, kFree));
  const ClearanceProbes probes(0.1, 0.3, 0.6);
  // Along -x from the occupied cell: 3 cells away the near probe meets it, 6 cells the far one.
  EXPECT_EQ(LevelOf(m, probes, o - Cell(3, 0, 0)), 2);
  EXPECT_EQ(LevelOf(m, probes, o - Cell(6, 0, 0)), 1);
  EXPECT_EQ(LevelOf(m, probes, o - Cell(5, 0, 0)), 0);  // between the probes' rings
  EXPECT_EQ(LevelOf(m, probes, o - Cell(9, 0, 0)), 0);
  // The diagonal probes: (2, 2) cells for 0.3 m, (4, 4) for 0.6 m; and up and down.
  EXPECT_EQ(LevelOf(m, probes, o - Cell(2, 2, 0)), 2);
  EXPECT_EQ(LevelOf(m, probes, o + Cell(4, -4, 0)), 1);
  EXPECT_EQ(LevelOf(m, probes, o + Cell(0, 0, 3)), 2);
  EXPECT_EQ(LevelOf(m, probes, o - Cell(0, 0, 6)), 1);
  // The point query agrees; outside the window it is 0.
  EXPECT_EQ(probes.Level(m, m.CellCenter(o - Cell(3, 0, 0)), kFree), 2);
  EXPECT_EQ(probes.Level(m, Eigen::Vector3d(50, 0, 1), kFree), 0);
  // A predicted obstacle (dynamic layer) gives no level: only the static layer is probed.
  map::OccupancyMap d(SmallWindow(0.0, Eigen::Vector3d(4, 4, 2)));
  ASSERT_TRUE(d.SetRobotPosition(robot).ok());
  ASSERT_TRUE(d.UpdateDynamic({testing::Track(1, Eigen::Vector3d(0.55, 0.05, 1.05), Eigen::Vector3d(0.05, 0.05, 0.05),
                                              Eigen::Vector3d::Zero())},
                              0.0)
                  .ok());
  ASSERT_TRUE(d.DynamicOccupied(o));
  EXPECT_EQ(LevelOf(d, probes, o - Cell(3, 0, 0)), 0);
}

TEST(AStar, ClearanceWeightedCostEqualsDijkstraWithTheSameCosts) {
  std::mt19937_64 rng(7);
  const Eigen::Vector3d robot(1.65, 1.65, 0.85);
  const SearchOptions so = Optimal();
  ASSERT_GT(so.clearance_weight, 0.0);
  const ClearanceProbes probes(0.1, so.clearance_near_m, so.clearance_far_m);
  int found = 0, costed = 0;
  for (int trial = 0; trial < 16; ++trial) {
    map::OccupancyMap m(SmallWindow(0.1));
    ASSERT_TRUE(m.SetRobotPosition(robot).ok());
    Occupy(m, robot, testing::RandomCells(m, 0.004 + 0.002 * trial, rng));
    const auto factor = [&](const Cell& c) { return 1.0 + so.clearance_weight * 0.5 * LevelOf(m, probes, c); };
    AStar astar(m, so);
    const Cell a = m.window_min() + Cell(1, 2, 2), b = m.window_min() + Cell(30, 29, 13);
    if (m.Blocked(a, kFree) || m.Blocked(b, kFree)) continue;
    const double dijkstra = testing::DijkstraCells(m, a, b, kFree, -100, 100, factor);
    const SearchResult r = astar.Search(m.CellCenter(a), m.CellCenter(b));
    if (dijkstra < 0) {
      EXPECT_EQ(r.status, SearchStatus::kNoPath);
      continue;
    }
    ASSERT_EQ(r.status, SearchStatus::kFound) << "trial " << trial << ": " << r.message;
    ++found;
    double weighted = 0.0, length = 0.0;
    for (std::size_t i = 1; i < r.path.size(); ++i) {
      const double step = (r.path[i] - r.path[i - 1]).norm();
      length += step;
      weighted += step / 0.1 * factor(m.CellOf(r.path[i]));
    }
    EXPECT_GE(weighted, dijkstra * (1.0 - 1e-5)) << "trial " << trial;
    EXPECT_LE(weighted, dijkstra * (1.0 + so.tie_breaker + 1e-5)) << "trial " << trial;
    EXPECT_NEAR(r.cost_m, length, 1e-6) << "cost_m stays the path's length";
    if (weighted > length / 0.1 + 1e-6) ++costed;
  }
  EXPECT_GT(found, 10);
  EXPECT_GT(costed, 5);  // the clutter gave most paths cells with a clearance cost
}

// A pillar whose inflation ends 0.1 m beside the straight line from start to goal.
struct Pillar {
  map::OccupancyMap m{SmallWindow(0.3, Eigen::Vector3d(6.4, 4, 2))};
  Eigen::Vector3d robot{0.05, 0.05, 1.05};
  Eigen::Vector3d start{-2.55, 0.05, 1.05}, goal{2.55, 0.05, 1.05};
  Eigen::Vector2d axis{0.05, 0.45};
  Pillar() {
    m.SetRobotPosition(robot).ThrowIfError();
    std::vector<Eigen::Vector3d> cells;
    for (double z = 0.15; z < 2.0; z += 0.1) cells.emplace_back(axis.x(), axis.y(), z);
    Occupy(m, robot, cells);
  }
  // Nearest approach of the polyline to the pillar's axis, sampled every 1 cm.
  double Closest(const Path& p) const {
    double best = 1e9;
    for (std::size_t i = 0; i + 1 < p.size(); ++i)
      for (int k = 0; k <= 100; ++k) {
        const Eigen::Vector3d q = p[i] + 0.01 * k * (p[i + 1] - p[i]);
        best = std::min(best, (q.head<2>() - axis).norm());
      }
    return best;
  }
};

TEST(AStar, ClearanceKeepsThePathOffAPillarWhereThereIsRoomAndPruningKeepsIt) {
  const Pillar w;
  SearchOptions plain = Optimal();
  plain.clearance_weight = 0.0;
  const SearchOptions with = Optimal();
  AStar a0(w.m, plain), a1(w.m, with);
  const SearchResult r0 = a0.Search(w.start, w.goal), r1 = a1.Search(w.start, w.goal);
  ASSERT_EQ(r0.status, SearchStatus::kFound);
  ASSERT_EQ(r1.status, SearchStatus::kFound);
  EXPECT_LT(w.Closest(r0.path), 0.45);  // the straight line, 0.4 m from the axis
  // Clear of the near probes: the pillar's inflation (0.3 m) plus clearance_near_m, less a cell.
  EXPECT_GE(w.Closest(r1.path), 0.3 + with.clearance_near_m - 0.1 + 1e-9);
  EXPECT_GT(r1.cost_m, r0.cost_m);
  Path kept, cut;
  const ClearanceProbes probes(0.1, with.clearance_near_m, with.clearance_far_m);
  PrunePath(w.m, r1.path, kFree, kept, &probes);
  PrunePath(w.m, r1.path, kFree, cut);
  EXPECT_GE(w.Closest(kept), 0.3 + with.clearance_near_m - 0.1 + 1e-9);
  EXPECT_LE(PathLength(kept), PathLength(r1.path) + 1e-9);
  for (std::size_t i = 0; i + 1 < kept.size(); ++i) EXPECT_TRUE(SegmentFree(w.m, kept[i], kept[i + 1], kFree));
  // Without the probes the shortcut from the start to the goal is free, and hugs the pillar.
  EXPECT_EQ(cut.size(), 2u);
  EXPECT_LT(w.Closest(cut), 0.45);
}

TEST(AStar, ClearanceCostActsWithinItsRangeOfTheStartOnly) {
  // The same pillar 2.6 m from the start: within a 3 m range the path keeps off it, with a
  // 2 m range the search is plain there and takes the straight line.
  const Pillar w;
  SearchOptions near = Optimal(), short_range = Optimal();
  near.clearance_range_m = 3.0;
  short_range.clearance_range_m = 2.0;
  AStar a_near(w.m, near), a_short(w.m, short_range);
  const SearchResult r_near = a_near.Search(w.start, w.goal), r_short = a_short.Search(w.start, w.goal);
  ASSERT_EQ(r_near.status, SearchStatus::kFound);
  ASSERT_EQ(r_short.status, SearchStatus::kFound);
  EXPECT_GE(w.Closest(r_near.path), 0.3 + near.clearance_near_m - 0.1 + 1e-9);
  EXPECT_LT(w.Closest(r_short.path), 0.45);
  EXPECT_GT(r_near.cost_m, r_short.cost_m);
}

TEST(AStar, ClearanceCostStillPassesTheOnlyGap) {
  // A wall across the window at x = 0.05 with a hole 5 x 5 cells wide: with 0.1 m inflation
  // 3 x 3 cells of it are passable, every one of clearance level 2.
  map::OccupancyMap m(SmallWindow(0.1, Eigen::Vector3d(4, 3.2, 1.6)));
  const Eigen::Vector3d robot(0.05, 0.05, 0.85);
  ASSERT_TRUE(m.SetRobotPosition(robot).ok());
  const Cell wall0 = m.CellOf(Eigen::Vector3d(0.05, 0.05, 0.85));
  std::vector<Eigen::Vector3d> cells;
  for (int y = 0; y < m.size().y(); ++y)
    for (int z = 0; z < m.size().z(); ++z) {
      const Cell c(wall0.x(), m.window_min().y() + y, m.window_min().z() + z);
      if (std::abs(c.y() - wall0.y()) <= 2 && std::abs(c.z() - wall0.z()) <= 2) continue;
      cells.push_back(m.CellCenter(c));
    }
  Occupy(m, robot, cells);
  const ClearanceProbes probes(0.1, 0.3, 0.6);
  ASSERT_FALSE(m.Blocked(wall0, kFree));
  for (int y = -1; y <= 1; ++y)
    for (int z = -1; z <= 1; ++z) {
      ASSERT_FALSE(m.Blocked(Cell(wall0 + Cell(0, y, z)), kFree));
      ASSERT_EQ(LevelOf(m, probes, wall0 + Cell(0, y, z)), 2);
    }
  AStar astar(m, Optimal());
  const SearchResult r = astar.Search(Eigen::Vector3d(-1.55, 1.05, 0.35), Eigen::Vector3d(1.55, -1.05, 1.35));
  ASSERT_EQ(r.status, SearchStatus::kFound) << r.message;
  bool through = false;
  for (const Eigen::Vector3d& p : r.path) {
    EXPECT_FALSE(m.Blocked(p, kFree));
    const Cell c = m.CellOf(p);
    if (c.x() == wall0.x()) through = (c - wall0).cwiseAbs().maxCoeff() <= 1;
  }
  EXPECT_TRUE(through);
}

}  // namespace
}  // namespace dynfly::plan

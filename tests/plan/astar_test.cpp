#include "dynfly/plan/astar.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <cstdlib>
#include <functional>
#include <new>
#include <queue>

#include "plan_fixtures.hpp"

// Counts heap allocations, for the no-allocation-per-search test. The replacements pair
// malloc with free; GCC cannot see that through inlined call sites and warns.
// Not under AddressSanitizer, whose own operator new and delete must stay paired.
namespace {
std::atomic<long> g_allocations{0};
}
#if !defined(__SANITIZE_ADDRESS__)
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
void* operator new(std::size_t n) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
#endif

namespace dynfly::plan {
namespace {

using testing::DijkstraCells;
using testing::Occupy;
using testing::RandomCells;
using testing::SmallWindow;
using Cell = map::OccupancyMap::Cell;

// Search options bounded by expansions only: the default wall-time budget (max_time_ms) made
// exhaustive searches end in kBudgetExceeded under the sanitizers on a loaded machine.
SearchOptions Untimed() {
  SearchOptions o;
  o.max_time_ms = 0.0;
  return o;
}

// The spec's graph: edge cost = length (no clearance cost), for the comparisons with Dijkstra.
SearchOptions WholeWindow(double weight = 1.0) {
  SearchOptions o = Untimed();
  o.heuristic_weight = weight;
  o.clearance_weight = 0.0;
  o.bounds_min_m.z() = -100.0;
  o.bounds_max_m.z() = 100.0;
  o.goal_margin_m = 0.0;
  return o;
}

// Every node free in both layers and every step a 26-neighbour move.
void ExpectValidGridPath(const map::OccupancyMap& m, const SearchResult& r, map::UnknownIs unknown) {
  ASSERT_GE(r.path.size(), 2u);
  for (std::size_t i = 0; i < r.path.size(); ++i) {
    EXPECT_FALSE(m.Blocked(m.CellOf(r.path[i]), unknown)) << "node " << i;
    EXPECT_FALSE(m.DynamicOccupied(m.CellOf(r.path[i]))) << "node " << i;
    if (i > 0) {
      const Eigen::Vector3i d = m.CellOf(r.path[i]) - m.CellOf(r.path[i - 1]);
      EXPECT_LE(d.cwiseAbs().maxCoeff(), 1) << "step " << i;
      EXPECT_GE(d.cwiseAbs().maxCoeff(), 1) << "step " << i;
    }
  }
}

TEST(AStar, EmptyMapCostIsTheOctileDistance) {
  map::OccupancyMap m(SmallWindow());
  const Eigen::Vector3d robot(1.65, 1.65, 0.85);
  ASSERT_TRUE(m.SetRobotPosition(robot).ok());
  AStar astar(m, WholeWindow());
  const Eigen::Vector3d start = m.CellCenter(m.window_min() + Eigen::Vector3i(2, 3, 1));
  const Eigen::Vector3d goal = m.CellCenter(m.window_min() + Eigen::Vector3i(27, 12, 9));
  const SearchResult r = astar.Search(start, goal);
  ASSERT_EQ(r.status, SearchStatus::kFound) << r.message;
  // 25, 9, 8 cells: 25 + (sqrt2 - 1) 9 + (sqrt3 - sqrt2) 8.
  const double expected = 0.1 * (25 + (std::sqrt(2.0) - 1) * 9 + (std::sqrt(3.0) - std::sqrt(2.0)) * 8);
  EXPECT_NEAR(r.cost_m, expected, 1e-4);
  EXPECT_EQ(r.path.front(), start);
  EXPECT_EQ(r.path.back(), goal);
  EXPECT_FALSE(r.goal_projected);
  ExpectValidGridPath(m, r, map::UnknownIs::kFree);
  // The tie-breaker keeps the search narrow on an empty grid.
  EXPECT_LT(r.expansions, 200);
}

TEST(AStar, CostEqualsDijkstraOnRandomMaps) {
  std::mt19937_64 rng(42);
  const Eigen::Vector3d robot(1.65, 1.65, 0.85);
  const SearchOptions so = WholeWindow();
  int found = 0, unreachable = 0;
  for (int trial = 0; trial < 40; ++trial) {
    map::OccupancyMap fresh(SmallWindow(trial % 2 ? 0.0 : 0.1));
    ASSERT_TRUE(fresh.SetRobotPosition(robot).ok());
    const double density = trial < 30 ? 0.15 + 0.01 * trial : 0.45;
    Occupy(fresh, robot, RandomCells(fresh, density, rng));
    AStar a2(fresh, so);
    std::uniform_int_distribution<int> ux(0, fresh.size().x() - 1), uy(0, fresh.size().y() - 1),
        uz(0, fresh.size().z() - 1);
    // Free start and goal cells, far apart.
    Cell a, b;
    do a = fresh.window_min() + Eigen::Vector3i(ux(rng), uy(rng), uz(rng));
    while (fresh.Blocked(a, map::UnknownIs::kFree));
    do b = fresh.window_min() + Eigen::Vector3i(ux(rng), uy(rng), uz(rng));
    while (fresh.Blocked(b, map::UnknownIs::kFree) || (a - b).cwiseAbs().maxCoeff() < 10);
    const double dijkstra = DijkstraCells(fresh, a, b, map::UnknownIs::kFree, -100, 100);
    const SearchResult r = a2.Search(fresh.CellCenter(a), fresh.CellCenter(b));
    if (dijkstra < 0) {
      EXPECT_EQ(r.status, SearchStatus::kNoPath) << "trial " << trial;
      ++unreachable;
      continue;
    }
    ASSERT_EQ(r.status, SearchStatus::kFound) << "trial " << trial << ": " << r.message;
    ++found;
    const double cost_cells = r.cost_m / 0.1;
    EXPECT_GE(cost_cells, dijkstra - 1e-3) << "trial " << trial;
    EXPECT_LE(cost_cells, (1.0 + so.tie_breaker) * dijkstra + 1e-3) << "trial " << trial;
    // The path's own length is its cost.
    double len = 0.0;
    for (std::size_t i = 1; i < r.path.size(); ++i) len += (r.path[i] - r.path[i - 1]).norm();
    EXPECT_NEAR(len, r.cost_m, 1e-6);
    ExpectValidGridPath(fresh, r, map::UnknownIs::kFree);
  }
  EXPECT_GT(found, 20);
  EXPECT_GT(unreachable, 0);  // the dense maps cut start from goal sometimes
}

TEST(AStar, WeightedSearchStaysWithinItsBound) {
  std::mt19937_64 rng(43);
  const Eigen::Vector3d robot(1.65, 1.65, 0.85);
  const SearchOptions so = WholeWindow(SearchOptions().heuristic_weight);
  int found = 0;
  double worst_ratio = 1.0;
  for (int trial = 0; trial < 30; ++trial) {
    map::OccupancyMap m(SmallWindow(0.0));
    ASSERT_TRUE(m.SetRobotPosition(robot).ok());
    Occupy(m, robot, RandomCells(m, 0.22, rng));
    AStar astar(m, so);
    const Cell a = m.window_min() + Cell(1, 1, 1), b = m.window_min() + Cell(30, 29, 14);
    if (m.Blocked(a, map::UnknownIs::kFree) || m.Blocked(b, map::UnknownIs::kFree)) continue;
    const double dijkstra = DijkstraCells(m, a, b, map::UnknownIs::kFree, -100, 100);
    const SearchResult r = astar.Search(m.CellCenter(a), m.CellCenter(b));
    if (dijkstra < 0) {
      EXPECT_EQ(r.status, SearchStatus::kNoPath);
      continue;
    }
    ASSERT_EQ(r.status, SearchStatus::kFound);
    const double ratio = r.cost_m / 0.1 / dijkstra;
    EXPECT_GE(ratio, 1.0 - 1e-6);
    EXPECT_LE(ratio, so.heuristic_weight * (1.0 + so.tie_breaker) + 1e-6);
    worst_ratio = std::max(worst_ratio, ratio);
    ExpectValidGridPath(m, r, map::UnknownIs::kFree);
    ++found;
  }
  EXPECT_GT(found, 10);
  EXPECT_LT(worst_ratio, 1.15);  // far inside the bound in practice
}

TEST(AStar, ReusedSearcherGivesTheSameResultAsAFreshOne) {
  std::mt19937_64 rng(7);
  map::OccupancyMap m(SmallWindow());
  const Eigen::Vector3d robot(1.65, 1.65, 0.85);
  ASSERT_TRUE(m.SetRobotPosition(robot).ok());
  Occupy(m, robot, RandomCells(m, 0.05, rng));
  AStar reused(m, WholeWindow());
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (int i = 0; i < 20; ++i) {
    const Eigen::Vector3d lo = m.window_min().cast<double>() * 0.1;
    const Eigen::Vector3d span = m.size().cast<double>() * 0.1;
    const Eigen::Vector3d s = lo + Eigen::Vector3d(u(rng), u(rng), u(rng)).cwiseProduct(span);
    const Eigen::Vector3d g = lo + Eigen::Vector3d(u(rng), u(rng), u(rng)).cwiseProduct(span);
    AStar fresh(m, WholeWindow());
    const SearchResult a = reused.Search(s, g), b = fresh.Search(s, g);
    EXPECT_EQ(a.status, b.status);
    EXPECT_EQ(a.path, b.path);
    EXPECT_EQ(a.expansions, b.expansions);
  }
}

TEST(AStar, GoesAroundAPredictedObstacleOnTheStraightLine) {
  map::OccupancyMap m(SmallWindow(0.2, Eigen::Vector3d(6, 6, 3)));
  const Eigen::Vector3d robot(0.05, 0.05, 1.05);
  ASSERT_TRUE(m.SetRobotPosition(robot).ok());
  const Eigen::Vector3d start(-2.0, 0.05, 1.05), goal(2.0, 0.05, 1.05);
  SearchOptions so = Untimed();
  so.bounds_min_m.z() = -10;
  so.bounds_max_m.z() = 10;
  AStar astar(m, so);
  const SearchResult straight = astar.Search(start, goal);
  ASSERT_EQ(straight.status, SearchStatus::kFound);
  EXPECT_NEAR(straight.cost_m, 4.0, 1e-3);
  // An object sitting on the line now, drifting slowly: its predicted box sweeps the middle.
  ASSERT_TRUE(m.UpdateDynamic({testing::Track(1, Eigen::Vector3d(0, 0, 1), Eigen::Vector3d(0.3, 0.6, 0.6),
                                              Eigen::Vector3d(0, 0.2, 0))},
                              0.0)
                  .ok());
  ASSERT_TRUE(m.DynamicOccupied(m.CellOf(Eigen::Vector3d(0.05, 0.05, 1.05))));
  const SearchResult around = astar.Search(start, goal);
  ASSERT_EQ(around.status, SearchStatus::kFound) << around.message;
  ExpectValidGridPath(m, around, map::UnknownIs::kFree);
  EXPECT_GT(around.cost_m, straight.cost_m + 0.2);
  for (const Eigen::Vector3d& p : around.path) EXPECT_FALSE(m.DynamicOccupied(m.CellOf(p)));
}

// A closed box of occupied cells around `center` with half size `h` cells.
std::vector<Eigen::Vector3d> Shell(const map::OccupancyMap& m, const Cell& center, int h) {
  std::vector<Eigen::Vector3d> out;
  for (int x = -h; x <= h; ++x)
    for (int y = -h; y <= h; ++y)
      for (int z = -h; z <= h; ++z)
        if (std::max({std::abs(x), std::abs(y), std::abs(z)}) == h) out.push_back(m.CellCenter(center + Cell(x, y, z)));
  return out;
}

TEST(AStar, UnreachableAndBlockedEndsGiveTheirStatus) {
  map::OccupancyMap m(SmallWindow(0.0));
  const Eigen::Vector3d robot(1.65, 1.65, 0.85);
  ASSERT_TRUE(m.SetRobotPosition(robot).ok());
  const Cell enclosed = m.window_min() + Cell(24, 24, 8);
  Occupy(m, robot, Shell(m, enclosed, 3));
  SearchOptions so = WholeWindow();
  so.max_snap_m = 0.15;
  AStar astar(m, so);
  const Eigen::Vector3d outside = m.CellCenter(m.window_min() + Cell(3, 3, 3));
  // The goal inside a closed shell: every reachable cell is expanded, then no path.
  SearchResult r = astar.Search(outside, m.CellCenter(enclosed));
  EXPECT_EQ(r.status, SearchStatus::kNoPath);
  EXPECT_TRUE(r.path.empty());
  EXPECT_GT(r.expansions, 1000);
  // ... and the same from inside out.
  EXPECT_EQ(astar.Search(m.CellCenter(enclosed), outside).status, SearchStatus::kNoPath);

  // Ends deep in a solid block, beyond the snap radius.
  map::OccupancyMap solid(SmallWindow(0.0));
  ASSERT_TRUE(solid.SetRobotPosition(robot).ok());
  std::vector<Eigen::Vector3d> block;
  const Cell c = solid.window_min() + Cell(16, 16, 8);
  for (int h = 0; h <= 4; ++h) {
    const auto s = Shell(solid, c, h);
    block.insert(block.end(), s.begin(), s.end());
  }
  Occupy(solid, robot, block);
  AStar s2(solid, so);
  EXPECT_EQ(s2.Search(outside, solid.CellCenter(c)).status, SearchStatus::kGoalBlocked);
  EXPECT_EQ(s2.Search(solid.CellCenter(c), outside).status, SearchStatus::kStartBlocked);

  // Budget.
  SearchOptions tight = WholeWindow();
  tight.max_expansions = 5;
  AStar s3(m, tight);
  r = s3.Search(outside, m.CellCenter(m.window_min() + Cell(30, 30, 14)));
  EXPECT_EQ(r.status, SearchStatus::kBudgetExceeded);
  EXPECT_TRUE(r.path.empty());

  // Bad input.
  const double nan = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(astar.Search(Eigen::Vector3d(nan, 0, 0), outside).status, SearchStatus::kInvalidInput);
  EXPECT_EQ(astar.Search(outside, Eigen::Vector3d(0, std::numeric_limits<double>::infinity(), 0)).status,
            SearchStatus::kInvalidInput);
  EXPECT_EQ(astar.Search(Eigen::Vector3d(100, 100, 1), outside).status, SearchStatus::kInvalidInput);
  EXPECT_FALSE(astar.Search(Eigen::Vector3d(nan, 0, 0), outside).message.empty());
}

TEST(AStar, BlockedStartAndGoalMoveToTheNearestFreeCell) {
  map::OccupancyMap m(SmallWindow(0.0));
  const Eigen::Vector3d robot(1.65, 1.65, 0.85);
  ASSERT_TRUE(m.SetRobotPosition(robot).ok());
  std::mt19937_64 rng(3);
  Occupy(m, robot, RandomCells(m, 0.6, rng));
  AStar astar(m, WholeWindow());
  int checked = 0;
  for (int x = 4; x < 28 && checked < 10; x += 3) {
    const Cell s = m.window_min() + Cell(x, 5, 6);
    if (!m.Blocked(s, map::UnknownIs::kFree)) continue;
    const SearchResult r = astar.Search(m.CellCenter(s), m.CellCenter(m.window_min() + Cell(x, 5, 6)));
    if (r.status == SearchStatus::kStartBlocked) continue;
    ASSERT_EQ(r.status, SearchStatus::kFound) << r.message;
    EXPECT_TRUE(r.start_snapped);
    // The snapped start is a free cell and no free cell is nearer (brute force).
    const Cell got = m.CellOf(r.path.front());
    EXPECT_FALSE(m.Blocked(got, map::UnknownIs::kFree));
    double nearest = 1e9;
    for (int dx = -10; dx <= 10; ++dx)
      for (int dy = -10; dy <= 10; ++dy)
        for (int dz = -10; dz <= 10; ++dz) {
          const Cell v = s + Cell(dx, dy, dz);
          if (m.InWindow(v) && !m.Blocked(v, map::UnknownIs::kFree))
            nearest = std::min(nearest, Eigen::Vector3d(dx, dy, dz).norm());
        }
    EXPECT_NEAR((got - s).cast<double>().norm(), nearest, 1e-9);
    ++checked;
  }
  EXPECT_GT(checked, 3);
}

TEST(AStar, FarGoalIsProjectedOntoTheWindowBorder) {
  map::OccupancyMap m(SmallWindow(0.1, Eigen::Vector3d(6, 6, 3)));
  const Eigen::Vector3d robot(0.05, 0.05, 1.05);
  ASSERT_TRUE(m.SetRobotPosition(robot).ok());
  SearchOptions so = Untimed();
  so.bounds_min_m.z() = 0.3;
  so.bounds_max_m.z() = 2.0;
  so.goal_margin_m = 0.3;
  AStar astar(m, so);
  const Eigen::Vector3d goal(30.0, 10.0, 1.05);
  const SearchResult r = astar.Search(robot, goal);
  ASSERT_EQ(r.status, SearchStatus::kFound) << r.message;
  EXPECT_TRUE(r.goal_projected);
  // On the line robot -> goal, 0.3 m inside the +x border of the window.
  const Eigen::Vector3d border_hi = (m.window_min() + m.size()).cast<double>() * 0.1;
  EXPECT_NEAR(r.local_goal_W.x(), border_hi.x() - 0.3, 1e-9);
  const Eigen::Vector3d dir = (goal - robot).normalized();
  const Eigen::Vector3d rel = r.local_goal_W - robot;
  EXPECT_NEAR((rel - rel.dot(dir) * dir).norm(), 0.0, 1e-9);
  EXPECT_EQ(r.path.back(), r.local_goal_W);
  // Every node in the band.
  for (const Eigen::Vector3d& p : r.path) {
    EXPECT_GE(p.z(), 0.3 - 0.05 - 1e-9);
    EXPECT_LE(p.z(), 2.0 + 0.05 + 1e-9);
  }
  // A goal above the band is brought down into it.
  const SearchResult high = astar.Search(robot, Eigen::Vector3d(1.0, 0.0, 20.0));
  ASSERT_EQ(high.status, SearchStatus::kFound);
  EXPECT_LE(high.local_goal_W.z(), 2.0 + 1e-9);
}

TEST(AStar, FlightBandConfinesThePath) {
  map::OccupancyMap m(SmallWindow(0.0, Eigen::Vector3d(6, 6, 3)));
  const Eigen::Vector3d robot(0.05, 0.05, 1.05);
  ASSERT_TRUE(m.SetRobotPosition(robot).ok());
  // A wall across x = 0 from z = 0 to 1.5 m: the only way over is above 1.5 m.
  std::vector<Eigen::Vector3d> wall;
  for (double y = -2.95; y < 3.0; y += 0.1)
    for (double z = -0.45; z < 1.5; z += 0.1) wall.emplace_back(0.05, y, z);
  Occupy(m, robot + Eigen::Vector3d(0, 0, 1.0), wall);
  SearchOptions so = Untimed();
  so.bounds_min_m.z() = 0.3;
  so.bounds_max_m.z() = 1.2;
  AStar low(m, so);
  EXPECT_EQ(low.Search(Eigen::Vector3d(-1.5, 0.05, 1.05), Eigen::Vector3d(1.5, 0.05, 1.05)).status,
            SearchStatus::kNoPath);
  so.bounds_max_m.z() = 2.0;
  AStar high(m, so);
  const SearchResult r = high.Search(Eigen::Vector3d(-1.5, 0.05, 1.05), Eigen::Vector3d(1.5, 0.05, 1.05));
  ASSERT_EQ(r.status, SearchStatus::kFound) << r.message;
  double top = 0;
  for (const Eigen::Vector3d& p : r.path) top = std::max(top, p.z());
  EXPECT_GT(top, 1.5);
  EXPECT_LE(top, 2.0 + 1e-9);
}

// A wall seen only at its top (the sensor looked up at it), its lower part unknown: with the
// map's extrusion the search goes over or around it; without, it went through the unseen part.
TEST(AStar, AWallSeenOnlyAtItsTopIsNotPassedUnderneath) {
  const Eigen::Vector3d robot(0.05, 0.05, 1.55);
  std::vector<Eigen::Vector3d> top;  // x = 1.05, |y| <= 2, z in [1.65, 2.45]
  for (double y = -1.95; y < 2.0; y += 0.1)
    for (double z = 1.65; z < 2.5; z += 0.1) top.emplace_back(1.05, y, z);
  const Eigen::Vector3d start(-1.05, 0.05, 0.75), goal(2.45, 0.05, 0.75);
  const auto crosses_the_wall = [](const SearchResult& r) {
    for (std::size_t i = 1; i < r.path.size(); ++i) {
      const Eigen::Vector3d& a = r.path[i - 1];
      const Eigen::Vector3d& b = r.path[i];
      if ((a.x() < 1.0) == (b.x() < 1.0)) continue;
      const Eigen::Vector3d m = 0.5 * (a + b);
      if (std::abs(m.y()) < 2.0 && m.z() < 2.5) return true;
    }
    return false;
  };
  for (const bool extrude : {true, false}) {
    SCOPED_TRACE(extrude ? "extruded" : "not extruded");
    map::MapOptions o = SmallWindow(0.1, Eigen::Vector3d(6, 6, 3));
    o.extrude_below_occupied = extrude;
    map::OccupancyMap m(o);
    ASSERT_TRUE(m.SetRobotPosition(robot).ok());
    Occupy(m, robot, top);
    ASSERT_EQ(m.StaticState(m.CellOf(Eigen::Vector3d(1.05, 0.05, 0.75))), map::CellState::kUnknown);
    AStar astar(m, WholeWindow());
    const SearchResult r = astar.Search(start, goal);
    ASSERT_EQ(r.status, SearchStatus::kFound) << r.message;
    ExpectValidGridPath(m, r, map::UnknownIs::kFree);
    EXPECT_EQ(crosses_the_wall(r), !extrude);
    if (extrude) {
      EXPECT_GT(r.cost_m, 3.5 + 1.0);  // the detour over or around
    }
  }
}

TEST(AStar, SearchDoesNotAllocateAfterTheFirst) {
#if defined(__SANITIZE_ADDRESS__)
  GTEST_SKIP() << "allocation counting needs the replaced operator new, which AddressSanitizer builds keep their own";
#endif
  map::OccupancyMap m(SmallWindow());
  const Eigen::Vector3d robot(1.65, 1.65, 0.85);
  ASSERT_TRUE(m.SetRobotPosition(robot).ok());
  std::mt19937_64 rng(5);
  Occupy(m, robot, RandomCells(m, 0.05, rng));
  AStar astar(m, WholeWindow());
  SearchResult r;
  const Eigen::Vector3d s = m.CellCenter(m.window_min() + Cell(1, 1, 1));
  const Eigen::Vector3d g = m.CellCenter(m.window_min() + Cell(30, 28, 14));
  astar.Search(s, g, r);
  ASSERT_EQ(r.status, SearchStatus::kFound);
  const long before = g_allocations.load();
  for (int i = 0; i < 5; ++i) astar.Search(s, g, r);
  astar.Search(g, s, r);
  EXPECT_EQ(g_allocations.load() - before, 0);
  EXPECT_GT(astar.MemoryBytes(), static_cast<std::size_t>(m.size().prod()) * 16);
}

TEST(SearchOptions, ValidateNamesTheField) {
  SearchOptions o;
  EXPECT_TRUE(o.Validate().ok());
  o.bounds_max_m.z() = 0.0;
  EXPECT_NE(o.Validate().message().find("bounds_max_m"), std::string::npos);
  o = SearchOptions();
  o.max_expansions = 0;
  EXPECT_NE(o.Validate().message().find("max_expansions"), std::string::npos);
  map::OccupancyMap m(SmallWindow());
  o = SearchOptions();
  o.tie_breaker = -1;
  EXPECT_THROW(AStar(m, o), Error);
  // The clearance cost's fields.
  for (const char* field : {"clearance_weight", "clearance_near_m", "clearance_range_m"}) {
    o = SearchOptions();
    if (std::string(field) == "clearance_weight") o.clearance_weight = -0.5;
    if (std::string(field) == "clearance_near_m") o.clearance_near_m = std::nan("");
    if (std::string(field) == "clearance_range_m") o.clearance_range_m = -1.0;
    EXPECT_NE(o.Validate().message().find(field), std::string::npos) << field;
  }
  o = SearchOptions();
  o.clearance_far_m = 0.2;  // nearer than clearance_near_m (0.3)
  const std::string message = o.Validate().message();
  EXPECT_NE(message.find("clearance_far_m"), std::string::npos) << message;
  EXPECT_NE(message.find("clearance_near_m"), std::string::npos) << message;
}

}  // namespace
}  // namespace dynfly::plan

#include "dynfly/plan/path.hpp"

#include <gtest/gtest.h>

#include "dynfly/plan/astar.hpp"
#include "plan_fixtures.hpp"

namespace dynfly::plan {
namespace {

using testing::Occupy;
using testing::SmallWindow;
using Cell = map::OccupancyMap::Cell;
constexpr map::UnknownIs kFree = map::UnknownIs::kFree;

// Independent of SegmentFree: a segment is free if fine samples along it (offset so that none
// lands on a cell boundary of an axis-aligned or diagonal move) are all in unblocked cells,
// or, for a lattice run, if the cells of the run are unblocked.
bool FreeBySampling(const map::OccupancyMap& m, const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  const Eigen::Vector3i d = m.CellOf(b) - m.CellOf(a);
  const int steps = d.cwiseAbs().maxCoeff();
  bool lattice = true;
  for (int k = 0; k < 3; ++k) lattice = lattice && (d[k] == 0 || std::abs(d[k]) == steps);
  if (lattice) {
    for (int t = 0; t <= steps; ++t)
      if (m.Blocked(Cell(m.CellOf(a) + t * d.cwiseSign()), kFree)) return false;
    return true;
  }
  const int n = static_cast<int>((b - a).norm() / 0.002) + 2;
  for (int i = 0; i <= n; ++i) {
    const double t = std::min(1.0, (i + 0.37) / (n + 0.37));
    if (m.Blocked(Eigen::Vector3d(a + t * (b - a)), kFree)) return false;
  }
  return !m.Blocked(a, kFree);
}

struct Clutter {
  map::OccupancyMap m{SmallWindow(0.2, Eigen::Vector3d(8, 8, 2))};
  Eigen::Vector3d robot{0.05, 0.05, 1.05};
  Clutter(std::uint64_t seed, int pillars) {
    m.SetRobotPosition(robot).ThrowIfError();
    std::mt19937_64 rng(seed);
    std::uniform_real_distribution<double> xy(-3.5, 3.5), r(0.1, 0.4);
    std::vector<Eigen::Vector3d> cells;
    for (int k = 0; k < pillars; ++k) {
      const Eigen::Vector2d c(xy(rng), xy(rng));
      const double rad = r(rng);
      if (c.norm() < 0.9 || (c - Eigen::Vector2d(-3.5, 0)).norm() < 0.9 || (c - Eigen::Vector2d(3.5, 0)).norm() < 0.9) continue;
      for (double x = -rad; x <= rad; x += 0.1)
        for (double y = -rad; y <= rad; y += 0.1)
          for (double z = 0.15; z < 2.0; z += 0.1) cells.emplace_back(c.x() + x, c.y() + y, z);
    }
    Occupy(m, robot, cells);
  }
};

TEST(PrunePath, RandomClutterPathsStayFreeKeepTheirEndsAndNeverGrow) {
  int checked = 0;
  for (std::uint64_t seed = 1; seed <= 25; ++seed) {
    Clutter w(seed, 30);
    SearchOptions so;
    so.max_time_ms = 0.0;  // bounded by expansions only, whatever the machine's load
    so.bounds_min_m.z() = 0.3;
    so.bounds_max_m.z() = 1.8;
    AStar astar(w.m, so);
    const SearchResult r = astar.Search(Eigen::Vector3d(-3.45, 0.05, 1.05), Eigen::Vector3d(3.45, 0.05, 1.05));
    if (r.status != SearchStatus::kFound) continue;
    Path pruned;
    PrunePath(w.m, r.path, kFree, pruned);
    ASSERT_GE(pruned.size(), 2u);
    EXPECT_EQ(pruned.front(), r.path.front());
    EXPECT_EQ(pruned.back(), r.path.back());
    EXPECT_LE(PathLength(pruned), PathLength(r.path) + 1e-9) << "seed " << seed;
    EXPECT_LT(pruned.size(), r.path.size());
    for (std::size_t i = 0; i + 1 < pruned.size(); ++i) {
      EXPECT_TRUE(FreeBySampling(w.m, pruned[i], pruned[i + 1])) << "seed " << seed << " segment " << i;
      EXPECT_TRUE(SegmentFree(w.m, pruned[i], pruned[i + 1], kFree));
    }
    const PathCheck check = CheckPath(w.m, pruned, 0.0, kFree);
    EXPECT_TRUE(check.free) << "seed " << seed << " blocked segment " << check.blocked_segment;
    ++checked;
  }
  EXPECT_GT(checked, 15);
}

TEST(PrunePath, StraightRunsCollapseToTheirEnds) {
  map::OccupancyMap m(SmallWindow(0.1, Eigen::Vector3d(6, 6, 3)));
  ASSERT_TRUE(m.SetRobotPosition(Eigen::Vector3d(0.05, 0.05, 1.05)).ok());
  Path line;
  for (int i = 0; i <= 20; ++i) line.emplace_back(-1.0 + 0.1 * i, 0.05 + 0.1 * i, 1.05);
  Path pruned;
  PrunePath(m, line, kFree, pruned);
  ASSERT_EQ(pruned.size(), 2u);
  EXPECT_EQ(pruned[0], line.front());
  EXPECT_EQ(pruned[1], line.back());
  // Short inputs come back unchanged.
  PrunePath(m, Path{line[0]}, kFree, pruned);
  EXPECT_EQ(pruned.size(), 1u);
  PrunePath(m, Path{}, kFree, pruned);
  EXPECT_TRUE(pruned.empty());
}

TEST(PrunePath, ShortcutsTheCornerOfAnLShapedDetour) {
  map::OccupancyMap m(SmallWindow(0.0, Eigen::Vector3d(6, 6, 3)));
  const Eigen::Vector3d robot(0.05, 0.05, 1.05);
  ASSERT_TRUE(m.SetRobotPosition(robot).ok());
  // A detour around a block: out along y, across x, back along y.
  std::vector<Eigen::Vector3d> block;
  for (double x = -0.45; x < 0.5; x += 0.1)
    for (double y = -0.45; y < 0.5; y += 0.1) block.emplace_back(x, y, 1.05);
  Occupy(m, robot + Eigen::Vector3d(0, 0, 1), block);
  Path detour;
  for (double y = 0.05; y < 1.0; y += 0.1) detour.emplace_back(-1.45, y, 1.05);
  for (double x = -1.35; x < 1.5; x += 0.1) detour.emplace_back(x, 0.95, 1.05);
  for (double y = 0.85; y > 0.0; y -= 0.1) detour.emplace_back(1.45, y, 1.05);
  Path pruned;
  PrunePath(m, detour, kFree, pruned);
  EXPECT_LT(PathLength(pruned), PathLength(detour) - 0.5);
  EXPECT_LE(pruned.size(), 4u);
  for (std::size_t i = 0; i + 1 < pruned.size(); ++i) EXPECT_TRUE(FreeBySampling(m, pruned[i], pruned[i + 1]));
}

TEST(PathGeometry, ProjectionArcAndReferenceSampling) {
  const Path path = {{0, 0, 1}, {2, 0, 1}, {2, 2, 1}};
  EXPECT_DOUBLE_EQ(PathLength(path), 4.0);
  PathProjection p = ProjectOntoPath(path, Eigen::Vector3d(1.0, 0.5, 1.0));
  EXPECT_EQ(p.segment, 0);
  EXPECT_NEAR(p.s_m, 1.0, 1e-12);
  EXPECT_NEAR(p.distance_m, 0.5, 1e-12);
  p = ProjectOntoPath(path, Eigen::Vector3d(2.5, 1.5, 1.0));
  EXPECT_EQ(p.segment, 1);
  EXPECT_NEAR(p.s_m, 3.5, 1e-12);
  EXPECT_TRUE(PointAtArc(path, 3.0).isApprox(Eigen::Vector3d(2, 1, 1)));
  EXPECT_TRUE(PointAtArc(path, -1.0).isApprox(path.front()));
  EXPECT_TRUE(PointAtArc(path, 10.0).isApprox(path.back()));

  // From the robot's projection, spaced 3 m/s * 0.1 s along the path, clipped at its end.
  Path ref;
  SampleReference(path, Eigen::Vector3d(1.0, -0.3, 1.0), 3.0, 0.1, 15, ref);
  ASSERT_EQ(ref.size(), 15u);
  for (int k = 0; k < 15; ++k) {
    const double s = std::min(4.0, 1.0 + 0.3 * k);
    EXPECT_TRUE(ref[k].isApprox(PointAtArc(path, s), 1e-12)) << k << ": " << ref[k].transpose();
  }
  EXPECT_TRUE(ref.back().isApprox(path.back()));
  SampleReference(Path{}, Eigen::Vector3d(1, 2, 3), 3.0, 0.1, 4, ref);
  ASSERT_EQ(ref.size(), 4u);
  for (const auto& q : ref) EXPECT_EQ(q, Eigen::Vector3d(1, 2, 3));
  SampleReference(Path{Eigen::Vector3d(5, 5, 5)}, Eigen::Vector3d(1, 2, 3), 3.0, 0.1, 3, ref);
  for (const auto& q : ref) EXPECT_EQ(q, Eigen::Vector3d(5, 5, 5));
}

TEST(CheckPath, FindsTheFirstBlockedSegmentInEitherLayer) {
  map::OccupancyMap m(SmallWindow(0.2, Eigen::Vector3d(8, 8, 3)));
  const Eigen::Vector3d robot(0.05, 0.05, 1.05);
  ASSERT_TRUE(m.SetRobotPosition(robot).ok());
  const Path path = {{-3, 0.05, 1.05}, {-1, 0.05, 1.05}, {1, 0.05, 1.05}, {3, 0.05, 1.05}};
  EXPECT_TRUE(CheckPath(m, path, 0.0, kFree).free);
  // A static obstacle on the last segment.
  Occupy(m, robot, {Eigen::Vector3d(2.05, 0.05, 1.05)});
  PathCheck c = CheckPath(m, path, 0.0, kFree);
  EXPECT_FALSE(c.free);
  EXPECT_EQ(c.blocked_segment, 2);
  // A predicted obstacle on the second.
  ASSERT_TRUE(m.UpdateDynamic({testing::Track(1, Eigen::Vector3d(0, 1.0, 1.0), Eigen::Vector3d(0.2, 0.2, 0.2),
                                              Eigen::Vector3d(0, -1.0, 0))},
                              0.0)
                  .ok());
  c = CheckPath(m, path, 0.0, kFree);
  EXPECT_EQ(c.blocked_segment, 1);
  // Only the part ahead of from_s counts.
  const Path behind = {{2.5, 0.05, 1.05}, {3.5, 0.05, 1.05}};
  EXPECT_TRUE(CheckPath(m, behind, 0.0, kFree).free);
  const Path through = {{1.5, 0.05, 1.05}, {3.5, 0.05, 1.05}};
  EXPECT_FALSE(CheckPath(m, through, 0.0, kFree).free);
  EXPECT_TRUE(CheckPath(m, through, 1.2, kFree).free);
  // Unknown space outside the window counts as the policy says.
  const Path out = {{0.05, 2.05, 1.05}, {30.0, 2.05, 1.05}};
  EXPECT_TRUE(CheckPath(m, out, 0.0, kFree).free);
  EXPECT_FALSE(CheckPath(m, out, 0.0, map::UnknownIs::kOccupied).free);
}

}  // namespace
}  // namespace dynfly::plan

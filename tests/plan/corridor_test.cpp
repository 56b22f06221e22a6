#include "dynfly/plan/corridor.hpp"

#include <gtest/gtest.h>

#include <fstream>
#include <sstream>

#include "dynfly/plan/astar.hpp"
#include "plan_fixtures.hpp"

namespace dynfly::plan {
namespace {

using testing::Occupy;
using testing::SmallWindow;

double SegmentDistance(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& p) {
  const Eigen::Vector3d ab = b - a;
  const double t = ab.squaredNorm() > 0 ? std::clamp((p - a).dot(ab) / ab.squaredNorm(), 0.0, 1.0) : 0.0;
  return (p - (a + t * ab)).norm();
}

// Every point at least d_rad outside (outside some plane by d_rad: its distance to the
// polytope is then at least d_rad).
void ExpectPointsOutside(const Polytope& poly, const std::vector<Eigen::Vector3d>& pts, double d_rad) {
  for (std::size_t i = 0; i < pts.size(); ++i) {
    ASSERT_GE(poly.MaxViolation(pts[i]), d_rad - 1e-5) << "point " << i << " " << pts[i].transpose();
  }
}

// A point deep in the corridor: the centroid of the seed's neighbourhood that the planes admit.
bool HasVolumeNear(const Polytope& poly, const Eigen::Vector3d& p, double r) {
  for (const Eigen::Vector3d& d : {Eigen::Vector3d(r, 0, 0), Eigen::Vector3d(-r, 0, 0), Eigen::Vector3d(0, r, 0),
                                   Eigen::Vector3d(0, -r, 0), Eigen::Vector3d(0, 0, r), Eigen::Vector3d(0, 0, -r)})
    if (!poly.Contains(p + d)) return false;
  return true;
}

TEST(Corridor, RandomCloudsContainTheSeedAndKeepEveryPointDradOutside) {
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  CorridorOptions o;
  o.bounds_min_m.z() = -100;
  o.bounds_max_m.z() = 100;
  CorridorBuilder builder(o);
  Polytope poly;
  int with_planes = 0;
  for (int trial = 0; trial < 200; ++trial) {
    const Eigen::Vector3d a(u(rng), u(rng), u(rng));
    const Eigen::Vector3d b = trial % 5 == 0 ? a : Eigen::Vector3d(a + 2.5 * Eigen::Vector3d(u(rng), u(rng), u(rng)));
    std::vector<Eigen::Vector3d> pts;
    const int n = 50 + trial * 10;
    while (static_cast<int>(pts.size()) < n) {
      const Eigen::Vector3d p = 0.5 * (a + b) + 3.5 * Eigen::Vector3d(u(rng), u(rng), u(rng));
      if (SegmentDistance(a, b, p) > o.inflation_m + 0.02) pts.push_back(p);
    }
    const PolytopeStatus s = builder.Build(a, b, pts, nullptr, poly);
    ASSERT_EQ(s, PolytopeStatus::kOk) << "trial " << trial;
    EXPECT_TRUE(poly.Contains(a)) << "trial " << trial << " violation " << poly.MaxViolation(a);
    EXPECT_TRUE(poly.Contains(b)) << "trial " << trial << " violation " << poly.MaxViolation(b);
    EXPECT_TRUE(poly.Contains(0.5 * (a + b)));
    ExpectPointsOutside(poly, pts, o.inflation_m);
    EXPECT_EQ(static_cast<int>(poly.planes.size()), poly.obstacle_planes + 6);
    for (const HalfSpace& h : poly.planes) EXPECT_NEAR(h.n.norm(), 1.0, 1e-9);
    with_planes += poly.obstacle_planes > 3;
  }
  EXPECT_GT(with_planes, 150);
}

TEST(Corridor, EmptyMapGivesTheBoundingBoxAroundTheSeed) {
  CorridorOptions o;
  o.box_margin_m = 1.5;
  o.bounds_min_m.z() = 0.0;
  o.bounds_max_m.z() = 5.0;
  CorridorBuilder builder(o);
  Polytope poly;
  const Eigen::Vector3d a(10, -3, 1), b(13, -2, 1.5);
  ASSERT_EQ(builder.Build(a, b, {}, &a, poly), PolytopeStatus::kOk);
  EXPECT_EQ(poly.obstacle_planes, 0);
  ASSERT_EQ(poly.planes.size(), 6u);
  EXPECT_TRUE(poly.Contains(Eigen::Vector3d(14.49, -0.51, 2.99)));
  EXPECT_FALSE(poly.Contains(Eigen::Vector3d(14.51, -1, 1)));
  EXPECT_TRUE(poly.Contains(Eigen::Vector3d(8.51, -4.49, 0.01)));
  EXPECT_FALSE(poly.Contains(Eigen::Vector3d(10, -3, -0.01)));  // floor clipped to bounds_min_m
  // A seed below the band still lies in its box (the floor drops to hold it).
  const Eigen::Vector3d low(0, 0, -0.5);
  ASSERT_EQ(builder.Build(low, low, {}, &low, poly), PolytopeStatus::kOk);
  EXPECT_TRUE(poly.Contains(low));
}

TEST(Corridor, TheBoxFollowsTheRobotFarFromTheOrigin) {
  // IPC issue 4: a seed outside a fixed box left no corridor. Ours is built around the seed.
  CorridorBuilder builder;
  Polytope poly;
  for (const Eigen::Vector3d& robot : {Eigen::Vector3d(250, -40, 2), Eigen::Vector3d(-1e4, 3e3, 1)}) {
    std::vector<Eigen::Vector3d> wall;
    for (double y = -2; y <= 2; y += 0.1)
      for (double z = 0; z <= 3; z += 0.1) wall.emplace_back(robot.x() + 1.0, robot.y() + y, z);
    ASSERT_EQ(builder.Build(robot, robot + Eigen::Vector3d(0, 1, 0), wall, &robot, poly), PolytopeStatus::kOk);
    EXPECT_TRUE(poly.Contains(robot));
    ExpectPointsOutside(poly, wall, builder.options().inflation_m);
  }
}

TEST(Corridor, NearAWallTheCorridorReachesDradFromIt) {
  CorridorBuilder builder;
  Polytope poly;
  // A wall x = 0.5 (points every 5 cm), robot at the origin flying along y.
  std::vector<Eigen::Vector3d> wall;
  for (double y = -3; y <= 3; y += 0.05)
    for (double z = 0; z <= 4; z += 0.05) wall.emplace_back(0.5, y, z);
  const Eigen::Vector3d a(0, 0, 2), b(0, 2, 2);
  ASSERT_EQ(builder.Build(a, b, wall, &a, poly), PolytopeStatus::kOk);
  EXPECT_TRUE(poly.Contains(a));
  EXPECT_TRUE(poly.Contains(b));
  ExpectPointsOutside(poly, wall, 0.3);
  // Not over-conservative: the free side is open up to the box and the wall side up to
  // d_rad from the wall.
  EXPECT_TRUE(poly.Contains(Eigen::Vector3d(0.15, 1.0, 2.0)));
  EXPECT_TRUE(poly.Contains(Eigen::Vector3d(-1.4, 1.0, 2.0)));
  EXPECT_FALSE(poly.Contains(Eigen::Vector3d(0.25, 1.0, 2.0)));
}

TEST(Corridor, InsideClutterItHoldsTheRobotAndLeavesRoom) {
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(-2.5, 2.5);
  CorridorBuilder builder;
  Polytope poly;
  int built = 0;
  for (int trial = 0; trial < 30; ++trial) {
    // Pillars of radius 0.15 m around a robot that has 0.45 m or more to the nearest.
    std::vector<Eigen::Vector3d> pts;
    const Eigen::Vector3d robot(0, 0, 1.5);
    for (int k = 0; k < 25; ++k) {
      const Eigen::Vector2d c(u(rng), u(rng));
      if (c.norm() < 0.6) continue;
      for (double ang = 0; ang < 2 * M_PI; ang += 0.3)
        for (double z = 0; z <= 3; z += 0.1) pts.emplace_back(c.x() + 0.15 * std::cos(ang), c.y() + 0.15 * std::sin(ang), z);
    }
    const Eigen::Vector3d b = robot + Eigen::Vector3d(0.2, 0.1, 0);
    bool clear = true;
    for (const auto& p : pts) clear = clear && SegmentDistance(robot, b, p) > 0.31;
    if (!clear) continue;
    ASSERT_EQ(builder.Build(robot, b, pts, &robot, poly), PolytopeStatus::kOk) << "trial " << trial;
    EXPECT_TRUE(poly.Contains(robot));
    EXPECT_TRUE(HasVolumeNear(poly, 0.5 * (robot + b), 0.02));
    ExpectPointsOutside(poly, pts, 0.3);
    ++built;
  }
  EXPECT_GT(built, 10);
}

TEST(Corridor, AnObstacleWithinDradOfTheRobotIsReportedAndTheRobotStaysInside) {
  CorridorBuilder builder;
  Polytope poly;
  const Eigen::Vector3d robot(0, 0, 1.5);
  std::vector<Eigen::Vector3d> pts = {{0.2, 0, 1.5}, {-1, 0, 1.5}, {0, 1, 1.5}};
  EXPECT_EQ(builder.Build(robot, robot + Eigen::Vector3d(0, 0.5, 0), pts, &robot, poly), PolytopeStatus::kSeedRelaxed);
  EXPECT_TRUE(poly.Contains(robot));
  // The others are still d_rad outside.
  EXPECT_GE(poly.MaxViolation(pts[1]), 0.3 - 1e-5);
  // keep_inside off the seed: the planes move out to hold it.
  const Eigen::Vector3d off(1.2, 0.3, 1.5);
  const Eigen::Vector3d a(0, 0.3, 1.5);
  EXPECT_EQ(builder.Build(a, a, {{0.8, 0.3, 1.5}}, &off, poly), PolytopeStatus::kRobotRelaxed);
  EXPECT_TRUE(poly.Contains(off));
  EXPECT_TRUE(poly.Contains(a));
}

TEST(Corridor, BadInputIsRefused) {
  CorridorBuilder builder;
  Polytope poly;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const Eigen::Vector3d ok(0, 0, 1), bad(nan, 0, 1);
  EXPECT_EQ(builder.Build(bad, ok, {}, nullptr, poly), PolytopeStatus::kInvalidInput);
  EXPECT_EQ(builder.Build(ok, ok, {}, &bad, poly), PolytopeStatus::kInvalidInput);
  EXPECT_TRUE(poly.planes.empty());
  CorridorOptions o;
  o.box_margin_m = 0;
  EXPECT_NE(o.Validate().message().find("box_margin_m"), std::string::npos);
  o = CorridorOptions();
  o.bounds_max_m.z() = -1;
  EXPECT_NE(o.Validate().message().find("bounds_max_m"), std::string::npos);
  EXPECT_THROW(CorridorBuilder{o}, Error);
}

TEST(Corridor, AlongThePathFromStaticPointsOnly) {
  map::OccupancyMap m(SmallWindow(0.3, Eigen::Vector3d(10, 10, 4)));
  const Eigen::Vector3d robot(0.05, 0.05, 1.55);
  ASSERT_TRUE(m.SetRobotPosition(robot).ok());
  // Two walls forming a corridor along x, 1.4 m apart, and a pillar ahead.
  std::vector<Eigen::Vector3d> cells;
  for (double x = -4.95; x < 5.0; x += 0.1)
    for (double z = 0.05; z < 3.5; z += 0.1) {
      cells.emplace_back(x, 0.75, z);
      cells.emplace_back(x, -0.65, z);
    }
  Occupy(m, robot, cells);
  // A predicted obstacle in the corridor: it must not shrink the polytopes (static points only).
  ASSERT_TRUE(m.UpdateDynamic({testing::Track(1, Eigen::Vector3d(1.5, 0.05, 1.55), Eigen::Vector3d(0.2, 0.2, 0.2),
                                              Eigen::Vector3d::Zero())},
                              0.0)
                  .ok());
  // The path along the corridor's middle.
  const Path path = {robot + Eigen::Vector3d(0, 0.05, 0), Eigen::Vector3d(4.5, 0.1, 1.55)};
  CorridorBuilder builder;
  Corridor corridor;
  const Eigen::Vector3d off_path = robot + Eigen::Vector3d(0, -0.08, 0.05);
  builder.BuildAlongPath(m, path, off_path, corridor);
  ASSERT_EQ(corridor.count, 2);
  EXPECT_TRUE(corridor.contains_robot);
  EXPECT_TRUE(corridor.polytopes[0].Contains(off_path));
  EXPECT_GT(corridor.obstacle_points, 100);
  std::vector<Eigen::Vector3d> statics;
  m.StaticOccupiedPoints(Eigen::Vector3d(-10, -10, -10), Eigen::Vector3d(10, 10, 10), statics);
  for (int k = 0; k < 2; ++k) {
    EXPECT_NE(corridor.status[k], PolytopeStatus::kInvalidInput);
    ExpectPointsOutside(corridor.polytopes[k], statics, 0.3);
    EXPECT_TRUE(corridor.polytopes[k].Contains(corridor.seed_a[k], 1e-9)) << k;
    EXPECT_TRUE(corridor.polytopes[k].Contains(corridor.seed_b[k], 1e-9)) << k;
  }
  // The second seed reaches horizon_length_m along the path (visible: nothing static ahead),
  // and the predicted obstacle's position is inside the second polytope.
  EXPECT_NEAR((corridor.seed_b[1] - corridor.seed_a[1]).norm(), builder.options().horizon_length_m, 0.11);
  EXPECT_TRUE(corridor.polytopes[1].Contains(Eigen::Vector3d(1.5, 0.05, 1.55)));
  // Steps: polytope 0 while inside it, then 1; never back.
  Path refs;
  SampleReference(path, off_path, 3.0, 0.1, 15, refs);
  std::vector<int> idx;
  corridor.AssignSteps(refs, idx);
  ASSERT_EQ(idx.size(), 15u);
  EXPECT_EQ(idx.front(), 0);
  EXPECT_EQ(idx.back(), 1);
  for (std::size_t i = 1; i < idx.size(); ++i) EXPECT_GE(idx[i], idx[i - 1]);
  for (std::size_t i = 0; i < idx.size(); ++i) {
    if (idx[i] == 0) {
      EXPECT_TRUE(corridor.polytopes[0].Contains(refs[i]));
    }
  }
  // Non-finite robot: nothing built, and it says so.
  builder.BuildAlongPath(m, path, Eigen::Vector3d(std::nan(""), 0, 0), corridor);
  EXPECT_EQ(corridor.count, 0);
  EXPECT_FALSE(corridor.contains_robot);
}

// docs/plan.md lists every option of both structs with its default, as the code has it.
TEST(PlanDocs, ListEveryOptionWithItsDefault) {
  std::ifstream f(std::string(DYNFLY_SOURCE_DIR) + "/docs/plan.md");
  ASSERT_TRUE(f.good());
  std::stringstream ss;
  ss << f.rdbuf();
  const std::string doc = ss.str();
  const auto check = [&](const std::vector<FieldDoc>& rows) {
    for (const FieldDoc& r : rows) {
      const std::string row = "| `" + r.key + "` | " + r.default_value + " | " + r.unit + " | " + r.description + " |";
      EXPECT_NE(doc.find(row), std::string::npos) << "missing or stale row: " << row;
    }
  };
  check(DocumentFields(SearchOptions()));
  check(DocumentFields(CorridorOptions()));
}

}  // namespace
}  // namespace dynfly::plan

// The Navigator's input contract: bad odometry and frames are refused with a message naming what
// is wrong and leave the state as it was; the back end never emits a non-finite command.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "dynfly/system/navigator.hpp"

namespace dynfly::system {
namespace {

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();

bool Mentions(const Status& s, const std::string& word) {
  return !s.ok() && s.message().find(word) != std::string::npos;
}

Odometry At(double t_s, const Eigen::Vector3d& p = Eigen::Vector3d(0.0, 0.0, 1.5)) {
  Odometry o;
  o.t_s = t_s;
  o.T_WB = Pose::FromXyzRpy(p, 0.0, 0.0, 0.0);
  return o;
}

// A wall of 2 x 1 m facing the sensor, x_m ahead of it (sensor frame).
PointCloud Wall(double stamp_s, float x_m = 4.0F) {
  PointCloud c;
  c.stamp_s = stamp_s;
  for (int i = 0; i < 20; ++i) {
    for (int j = 0; j < 10; ++j) c.points.push_back(Point{x_m, -1.0F + 0.1F * i, -0.5F + 0.1F * j, 0.0F});
  }
  return c;
}

bool Finite(const RateThrustCommand& c) { return c.AllFinite(); }

TrackedObstacle BoxTrack(const Eigen::Vector3d& c_W, const Eigen::Vector3d& half) {
  TrackedObstacle t;
  t.box.center_W = c_W;
  t.box.half_size = half;
  return t;
}

TEST(NavigatorInput, BadOdometryIsRefusedAndChangesNothing) {
  Navigator nav(NavigatorOptions{});
  nav.SetGoal({10.0, 0.0, 1.5});
  ASSERT_TRUE(nav.OnOdometry(At(1.0)).ok());
  const Eigen::Vector3i window = nav.map().window_min();
  Odometry nan_t = At(kNan);
  EXPECT_TRUE(Mentions(nav.OnOdometry(nan_t), "non-finite"));
  Odometry nan_p = At(1.1);
  nan_p.T_WB.p.y() = kNan;
  EXPECT_TRUE(Mentions(nav.OnOdometry(nan_p), "non-finite"));
  Odometry nan_v = At(1.1);
  nan_v.v_WB_W.z() = kNan;
  EXPECT_TRUE(Mentions(nav.OnOdometry(nan_v), "non-finite"));
  Odometry scaled = At(1.1, {30.0, 30.0, 1.5});  // a quaternion of norm 2 is no rotation
  scaled.T_WB.q.coeffs() *= 2.0;
  const Status s = nav.OnOdometry(scaled);
  EXPECT_TRUE(Mentions(s, "quaternion")) << s.message();
  EXPECT_TRUE(Mentions(s, "2")) << "names the norm: " << s.message();
  EXPECT_TRUE(Mentions(nav.OnOdometry(At(0.5, {30.0, 30.0, 1.5})), "backwards"));
  // The refused measurements (30 m away) left the map's window where the last good one put it.
  EXPECT_EQ(nav.map().window_min(), window);
  EXPECT_TRUE(Finite(nav.Tick(1.05)));
  ASSERT_TRUE(nav.OnOdometry(At(1.2, {30.0, 30.0, 1.5})).ok());
  EXPECT_NE(nav.map().window_min(), window) << "a good one 30 m away does move it";
}

TEST(NavigatorInput, BadFramesAreRefusedCountedAndNamed) {
  Navigator nav(NavigatorOptions{});
  nav.SetGoal({10.0, 0.0, 1.5});
  const Pose T_WS = Pose::FromXyzRpy({0.1, 0.0, 1.55}, 0.0, 0.0, 0.0);
  EXPECT_TRUE(Mentions(nav.OnFrame(Wall(0.0), T_WS), "before the first odometry"));
  ASSERT_TRUE(nav.OnOdometry(At(0.0)).ok());
  Pose nan_pose = T_WS;
  nan_pose.p.x() = kNan;
  EXPECT_TRUE(Mentions(nav.OnFrame(Wall(0.0), nan_pose), "non-finite"));
  Pose scaled = T_WS;
  scaled.q.coeffs() *= 0.5;
  const Status s = nav.OnFrame(Wall(0.0), scaled);
  EXPECT_TRUE(Mentions(s, "quaternion")) << s.message();
  EXPECT_EQ(nav.stats().refused_frames, 3u);
  EXPECT_EQ(nav.stats().last_error, s.message());
  EXPECT_EQ(nav.stats().frames, 0u);
  // A good frame after them is taken.
  ASSERT_TRUE(nav.OnFrame(Wall(0.0), T_WS).ok()) << nav.stats().last_error;
  EXPECT_EQ(nav.stats().frames, 1u);
  EXPECT_TRUE(Finite(nav.Tick(0.01)));
  // The same stamp again: the detector refuses it, and the Navigator counts it.
  EXPECT_TRUE(Mentions(nav.OnFrame(Wall(0.0), T_WS), "stamp"));
  EXPECT_EQ(nav.stats().refused_frames, 4u);
  EXPECT_EQ(nav.stats().frames, 1u);
}

TEST(NavigatorInput, TheBackEndNeverEmitsANonFiniteCommand) {
  Navigator nav(NavigatorOptions{});
  const NavigatorOptions& o = nav.options();
  // No odometry yet, and a non-finite time: hover thrust, zero rates.
  for (const double t : {0.0, kNan, std::numeric_limits<double>::infinity()}) {
    const RateThrustCommand c = nav.Tick(t);
    ASSERT_TRUE(Finite(c));
    EXPECT_NEAR(c.thrust_n, o.mass_kg * kGravityMps2, 1e-9);
    EXPECT_EQ(c.w_cmd_B.norm(), 0.0);
  }
  // Flying towards a goal: every command finite and within the thrust and rate limits.
  nav.SetGoal({10.0, 0.0, 1.5});
  for (int k = 0; k < 50; ++k) {
    const double t = 0.01 * k;
    ASSERT_TRUE(nav.OnOdometry(At(t)).ok());
    const RateThrustCommand c = nav.Tick(t);
    ASSERT_TRUE(Finite(c));
    EXPECT_GE(c.thrust_n, 0.0);
    EXPECT_LE(c.thrust_n, o.max_thrust_n + 1e-9);
    EXPECT_LE(c.w_cmd_B.cwiseAbs().maxCoeff(), o.max_body_rate_radps + 1e-9);
  }
}

// dynipc-truth-labels: the frame's truth labels replace the detector, and our tracker, not the
// truth, makes the tracks.
TEST(TruthLabels, TheLabelsAreTheTruthAndTheTracksTheTrackers) {
  NavigatorOptions o;
  o.planner = ParsePlanner("dynipc-truth-labels");
  EXPECT_STREQ(ToString(o.planner), "dynipc-truth-labels");
  Navigator nav(o);
  nav.SetGoal({10.0, 0.0, 1.5});
  ASSERT_TRUE(nav.OnOdometry(At(0.0)).ok());
  const Pose T_WS = Pose::FromXyzRpy({0.0, 0.0, 1.5}, 0.0, 0.0, 0.0);
  // A 0.5 m square of points 3 m ahead crossing at 2 m/s along y, in front of the wall 5 m ahead.
  const auto frame = [&](int k, std::vector<std::uint8_t>& truth) {
    PointCloud c = Wall(k / 30.0, 5.0F);
    truth.assign(c.size(), 0);
    const float y0 = -0.5F + 2.0F * static_cast<float>(k) / 30.0F;
    for (int a = 0; a <= 10; ++a) {
      for (int b = 0; b <= 10; ++b) {
        c.points.push_back(Point{3.0F, y0 - 0.25F + 0.05F * a, -0.25F + 0.05F * b, 0.0F});
        truth.push_back(1);
      }
    }
    c.stamp_s = k / 30.0;
    return c;
  };
  std::vector<std::uint8_t> truth;
  PointCloud c = frame(0, truth);
  Status s = nav.OnFrame(c, T_WS);
  EXPECT_TRUE(Mentions(s, "dynipc-truth-labels") && Mentions(s, "none given")) << s.message();
  std::vector<std::uint8_t> short_truth(truth.begin(), truth.end() - 1);
  s = nav.OnFrame(c, T_WS, &short_truth);
  EXPECT_TRUE(Mentions(s, "got " + std::to_string(c.size() - 1) + " for " + std::to_string(c.size()))) << s.message();
  EXPECT_EQ(nav.stats().refused_frames, 2U);
  EXPECT_EQ(nav.stats().frames, 0U);
  // True object states handed in anyway are not used: the tracks are the tracker's.
  const std::vector<TrackedObstacle> handed = {BoxTrack({3.0, 9.0, 1.5}, {0.3, 0.3, 0.3})};
  const int confirm = o.tracker.confirm_detections;
  for (int k = 0; k < 12; ++k) {
    c = frame(k, truth);
    ASSERT_TRUE(nav.OnOdometry(At(c.stamp_s)).ok());
    ASSERT_TRUE(nav.OnFrame(c, T_WS, &truth, &handed).ok()) << nav.stats().last_error;
    ASSERT_EQ(nav.last_labels().size(), truth.size());
    for (std::size_t i = 0; i < truth.size(); ++i) {
      ASSERT_EQ(nav.last_labels()[i] == PointLabel::kDynamic, truth[i] != 0) << "point " << i << " frame " << k;
    }
    // The oracle would have a track from the first frame; the tracker confirms after its count.
    if (k + 1 < confirm) {
      EXPECT_TRUE(nav.tracks().empty()) << "frame " << k;
    }
  }
  ASSERT_EQ(nav.tracks().size(), 1U);
  const TrackedObstacle& t = nav.tracks()[0];
  const double y_now = -0.5 + 2.0 * 11.0 / 30.0;
  EXPECT_NEAR(t.box.center_W.y(), y_now, 0.1);
  EXPECT_NEAR(t.box.center_W.x(), 3.0, 0.4);  // the visible face, completed in depth
  EXPECT_NEAR(t.v_W.y(), 2.0, 0.3);
  EXPECT_NEAR(t.v_W.x(), 0.0, 0.3);
}

TEST(TruthLabels, TheOracleNeedsTheObjectStatesAndNamesIt) {
  NavigatorOptions o;
  o.planner = Planner::kDynIpcOracle;
  Navigator nav(o);
  ASSERT_TRUE(nav.OnOdometry(At(0.0)).ok());
  const PointCloud c = Wall(0.0);
  const std::vector<std::uint8_t> truth(c.size(), 0);
  const Pose T_WS = Pose::FromXyzRpy({0.0, 0.0, 1.5}, 0.0, 0.0, 0.0);
  const Status s = nav.OnFrame(c, T_WS, &truth, nullptr);
  EXPECT_TRUE(Mentions(s, "dynipc-oracle") && Mentions(s, "object states")) << s.message();
  EXPECT_TRUE(Mentions(nav.OnFrame(c, T_WS), "none given"));
  const std::vector<TrackedObstacle> none;
  EXPECT_TRUE(nav.OnFrame(c, T_WS, &truth, &none).ok()) << nav.stats().last_error;
  EXPECT_EQ(nav.stats().refused_frames, 2U);
}

TEST(TruthLabels, AnUnknownPlannerIsNamedWithTheKnownOnes) {
  try {
    ParsePlanner("dynipc-truth");
    FAIL() << "no throw";
  } catch (const Error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("'dynipc-truth'"), std::string::npos) << m;
    EXPECT_NE(m.find("dynipc-truth-labels"), std::string::npos) << m;
  }
  for (const Planner p : {Planner::kDynIpc, Planner::kIpc, Planner::kDynIpcOracle, Planner::kDynIpcTruthLabels}) {
    EXPECT_EQ(ParsePlanner(ToString(p)), p);
  }
}

// ---------------------------------------------------------------------------------------------
// Where the search starts: led along the velocity, the path still beginning at the vehicle.

// A Navigator after one frame of a wall wall_x_m ahead, seen from the origin moving at v. With
// `tracks` the planner is the oracle, handed those tracks with the frame.
struct OneFrame {
  double lead_s = 0.3;
  Eigen::Vector3d v = Eigen::Vector3d(3.0, 0.0, 0.0);
  float wall_x_m = 4.0F;
  Eigen::Vector3d goal = Eigen::Vector3d(10.0, 3.0, 1.5);
  Planner planner = Planner::kDynIpc;
  const std::vector<TrackedObstacle>* tracks = nullptr;
};

std::unique_ptr<Navigator> AfterOneFrame(const OneFrame& f) {
  NavigatorOptions o;
  o.front_end_lead_s = f.lead_s;
  o.planner = f.tracks != nullptr ? Planner::kDynIpcOracle : f.planner;
  auto nav = std::make_unique<Navigator>(o);
  nav->SetGoal(f.goal);
  Odometry odom = At(0.0);
  odom.v_WB_W = f.v;
  EXPECT_TRUE(nav->OnOdometry(odom).ok());
  const PointCloud wall = Wall(0.0, f.wall_x_m);
  const std::vector<std::uint8_t> all_static(wall.size(), 0);
  const Pose T_WS = Pose::FromXyzRpy({0.0, 0.0, 1.5}, 0.0, 0.0, 0.0);
  EXPECT_TRUE(nav->OnFrame(wall, T_WS, f.tracks != nullptr ? &all_static : nullptr, f.tracks).ok());
  return nav;
}

plan::Path PathAfterOneFrame(const OneFrame& f) { return AfterOneFrame(f)->path(); }

const Eigen::Vector3d kP(0.0, 0.0, 1.5);  // the vehicle

TEST(SearchStart, ThePathRunsFromTheVehicleThroughWhereItsVelocityTakesIt) {
  OneFrame f;
  const plan::Path led = PathAfterOneFrame(f);
  ASSERT_GE(led.size(), 3u);
  EXPECT_EQ(led[0], kP);
  EXPECT_TRUE(led[1].isApprox(kP + 0.3 * f.v, 1e-12)) << led[1].transpose();
  // Without the lead the search starts at the vehicle and turns towards the goal at once.
  f.lead_s = 0.0;
  const plan::Path from_p = PathAfterOneFrame(f);
  ASSERT_GE(from_p.size(), 2u);
  EXPECT_EQ(from_p[0], kP);
  EXPECT_GT(from_p[1].y(), 0.1) << "the goal lies to the left";
  // A vehicle at rest, and the ipc baseline: no lead.
  f.lead_s = 0.3;
  f.v.setZero();
  EXPECT_EQ(PathAfterOneFrame(f), from_p);
  f.v = Eigen::Vector3d(3.0, 0.0, 0.0);
  f.planner = Planner::kIpc;
  const plan::Path ipc = PathAfterOneFrame(f);
  ASSERT_GE(ipc.size(), 2u);
  EXPECT_FALSE(ipc[1].isApprox(kP + 0.3 * f.v, 1e-6)) << ipc[1].transpose();
}

TEST(SearchStart, ALeadIntoAnObstacleIsShortenedOrDropped) {
  // The lead points are 0.9, 0.45 and 0.225 m ahead; the wall's cell and the cells whose centers
  // lie within d_rad = 0.3 m of its center are blocked (walls placed mid-cell along x).
  struct Case {
    float wall_x;
    double fraction;  // of the lead taken; 0: none (the search starts at the vehicle)
  };
  for (const Case c : {Case{1.45F, 1.0}, Case{1.05F, 0.5}, Case{0.65F, 0.25}, Case{0.45F, 0.0}}) {
    OneFrame f;
    f.wall_x_m = c.wall_x;
    const auto nav = AfterOneFrame(f);
    const plan::Path& path = nav->path();
    ASSERT_GE(path.size(), 2u) << c.wall_x;
    EXPECT_EQ(path[0], kP);
    // No segment crosses the wall or its inflation.
    EXPECT_TRUE(plan::CheckPath(nav->map(), path, 0.0, nav->options().search.unknown()).free) << c.wall_x;
    for (const double g : {1.0, 0.5, 0.25}) {
      const bool taken = path[1].isApprox(kP + 0.3 * g * f.v, 1e-9);
      EXPECT_EQ(taken, g == c.fraction) << "wall at " << c.wall_x << ", lead fraction " << g << ": "
                                        << path[1].transpose();
    }
  }
}

TEST(SearchStart, NoLeadPastANearGoal) {
  // A lead must end short of the goal by more than the goal tolerance (0.5 m), or the path would
  // pass the goal and come back. Goal 0.8 m ahead: the 0.9 and 0.45 m leads are skipped, the
  // 0.225 m one is taken. Goal 0.5 m ahead: none is, and the path runs from the vehicle.
  for (const double goal_x : {0.8, 0.5}) {
    OneFrame f;
    f.goal = Eigen::Vector3d(goal_x, 0.0, 1.5);
    const plan::Path path = PathAfterOneFrame(f);
    ASSERT_GE(path.size(), 2u) << goal_x;
    EXPECT_EQ(path[0], kP);
    EXPECT_EQ(path[1].isApprox(kP + 0.075 * f.v, 1e-9), goal_x == 0.8) << goal_x << ": " << path[1].transpose();
    for (const Eigen::Vector3d& q : path) EXPECT_LE(q.x(), goal_x + 1e-9) << q.transpose();
  }
}

TEST(SearchStart, NotWhileATrackIsNear) {
  // A still object 3 m behind the vehicle and off its line: the lead segment is free of its
  // sweep, but within 5 m of a track the search starts at the vehicle (the turn away from a
  // moving object must start at once); 6 m away it is led again.
  const auto track_at = [](const Eigen::Vector3d& c) {
    TrackedObstacle t = BoxTrack(c, Eigen::Vector3d::Constant(0.2));
    t.prediction.coeffs[0] = c;
    return std::vector<TrackedObstacle>{t};
  };
  const std::vector<TrackedObstacle> near = track_at({-3.0, -0.5, 1.5});
  const std::vector<TrackedObstacle> far = track_at({-6.0, -0.5, 1.5});
  OneFrame f;
  f.tracks = &near;
  const plan::Path with_near = PathAfterOneFrame(f);
  f.tracks = &far;
  const plan::Path with_far = PathAfterOneFrame(f);
  ASSERT_GE(with_near.size(), 2u);
  ASSERT_GE(with_far.size(), 3u);
  EXPECT_EQ(with_near[0], kP);
  EXPECT_FALSE(with_near[1].isApprox(kP + 0.3 * f.v, 1e-6)) << with_near[1].transpose();
  EXPECT_EQ(with_far[0], kP);
  EXPECT_TRUE(with_far[1].isApprox(kP + 0.3 * f.v, 1e-12)) << with_far[1].transpose();
}

TEST(SearchStart, TheLeadTimeIsValidated) {
  NavigatorOptions o;
  o.front_end_lead_s = -0.1;
  EXPECT_TRUE(Mentions(o.Validate(), "front_end_lead_s"));
  o.front_end_lead_s = 2.5;
  EXPECT_TRUE(Mentions(o.Validate(), "front_end_lead_s"));
  o.front_end_lead_s = 0.0;
  EXPECT_TRUE(o.Validate().ok());
  o.front_end_lead_track_range_m = -1.0;
  EXPECT_TRUE(Mentions(o.Validate(), "front_end_lead_track_range_m"));
}

// ---------------------------------------------------------------------------------------------
// Where the camera looks: along the path, or turned towards a track that left the view.

TrackedObstacle TrackAt(const Eigen::Vector3d& c_W, double last_seen_s) {
  TrackedObstacle t;
  t.box.center_W = c_W;
  t.last_seen_s = last_seen_s;
  return t;
}

double YawOf(const Eigen::Vector3d& d) { return std::atan2(d.y(), d.x()); }

TEST(LookDirection, FollowsThePathWithoutAnUnseenTrackAhead) {
  const Eigen::Vector3d p(0.0, 0.0, 2.0);
  const Eigen::Vector3d path(3.0, 0.0, 0.5);  // its vertical part does not count
  const double t = 10.0;
  const auto look = [&](const std::vector<TrackedObstacle>& tracks) {
    return LookDirection(path, p, tracks, t, 1.0, 6.0, 0.1, 1.0);
  };
  // The path's direction itself, bit for bit (so flights without such a track are unchanged).
  EXPECT_EQ(look({}), path);
  EXPECT_EQ(look({TrackAt({3.0, 3.0, 2.0}, t - 0.05)}), path);  // seen just now
  EXPECT_EQ(look({TrackAt({3.0, 3.0, 2.0}, t - 1.5)}), path);   // gone too long
  EXPECT_EQ(look({TrackAt({-2.0, 3.0, 2.0}, t - 0.5)}), path);  // behind
  EXPECT_EQ(look({TrackAt({6.0, 3.0, 2.0}, t - 0.5)}), path);   // 6.7 m: too far
  // A path with no horizontal part is returned as it is.
  EXPECT_TRUE(LookDirection({0.0, 0.0, 1.0}, p, {TrackAt({3.0, 3.0, 2.0}, t - 0.5)}, t, 1.0, 6.0, 0.1, 1.0)
                  .isApprox(Eigen::Vector3d::UnitZ()));
}

TEST(LookDirection, TurnsToTheBisectorTowardsTheNearestTrackThatLeftTheView) {
  const Eigen::Vector3d p(1.0, 2.0, 2.0);
  const double t = 5.0;
  // Path along +x; an unseen track 45 degrees to the left (3 m ahead, 3 m left), another one
  // farther to the right: the look turns half way to the nearer one, 22.5 degrees.
  const std::vector<TrackedObstacle> tracks = {TrackAt(p + Eigen::Vector3d(5.0, -3.0, 0.0), t - 0.3),
                                               TrackAt(p + Eigen::Vector3d(3.0, 3.0, 1.0), t - 0.4)};
  const Eigen::Vector3d d = LookDirection({2.0, 0.0, 0.0}, p, tracks, t, 1.0, 6.0, 0.1, 1.0);
  EXPECT_NEAR(d.norm(), 1.0, 1e-12);
  EXPECT_NEAR(d.z(), 0.0, 1e-12);
  EXPECT_NEAR(YawOf(d), 0.5 * std::atan2(3.0, 3.0), 1e-9);
  // Weight 0 keeps the path; a larger weight turns further, short of the track itself.
  EXPECT_NEAR(YawOf(LookDirection({2.0, 0.0, 0.0}, p, tracks, t, 0.0, 6.0, 0.1, 1.0)), 0.0, 1e-12);
  const double yaw3 = YawOf(LookDirection({2.0, 0.0, 0.0}, p, tracks, t, 3.0, 6.0, 0.1, 1.0));
  EXPECT_GT(yaw3, 0.5 * std::atan2(3.0, 3.0));
  EXPECT_LT(yaw3, std::atan2(3.0, 3.0));
}

// ---------------------------------------------------------------------------------------------
// Avoidance rows: half-spaces that keep one MPC step out of the predicted tracks.

bool Inside(const control::HalfSpace& h, const Eigen::Vector3d& x) { return h.n.dot(x) <= h.d + 1e-12; }

TEST(AvoidanceRows, KeepTheStepOutOfTheTrackOnThePlansSide) {
  const Eigen::Vector3d o(4.0, 1.0, 2.0);
  const std::vector<TrackedObstacle> tracks = {BoxTrack(o, {0.4, 0.4, 0.4})};
  const std::vector<Eigen::Vector3d> centers = {o};
  const Eigen::Vector3d q = o + Eigen::Vector3d(0.6, -0.8, 0.0);  // the last plan: 1 m away
  std::vector<control::HalfSpace> rows;
  AvoidanceRows(q, Eigen::Vector3d::Zero(), tracks, centers, 1.5, 0.35, 3, rows);
  ASSERT_EQ(rows.size(), 1U);
  const Eigen::Vector3d u(0.6, -0.8, 0.0);
  // The boundary lies the box's extent along u (0.4 x 1.4 = 0.56) + 0.35 from the center.
  const double r = 0.4 * (0.6 + 0.8) + 0.35;
  EXPECT_FALSE(Inside(rows[0], o));
  EXPECT_FALSE(Inside(rows[0], o + (r - 0.01) * u));
  EXPECT_TRUE(Inside(rows[0], o + (r + 0.01) * u));
  EXPECT_TRUE(Inside(rows[0], q));
  // The box's corner that faces q is kept out too.
  EXPECT_FALSE(Inside(rows[0], o + Eigen::Vector3d(0.4, -0.4, 0.0)));
}

TEST(AvoidanceRows, ALongObjectPushesByItsWidthNotItsLength) {
  // A car, 4.5 m long along x, 1.8 m wide: the plan beside it keeps 0.9 + 0.35 m from its
  // center line, not the 2.6 m a sphere around it would ask.
  const Eigen::Vector3d o(10.0, 0.0, 0.7);
  const std::vector<TrackedObstacle> tracks = {BoxTrack(o, {2.25, 0.9, 0.7})};
  std::vector<control::HalfSpace> rows;
  AvoidanceRows(o + Eigen::Vector3d(0.0, 1.4, 0.0), o, tracks, {o}, 1.5, 0.35, 3, rows);
  ASSERT_EQ(rows.size(), 1U);
  EXPECT_TRUE(Inside(rows[0], o + Eigen::Vector3d(0.0, 1.26, 0.0)));
  EXPECT_FALSE(Inside(rows[0], o + Eigen::Vector3d(0.0, 1.24, 0.0)));
}

TEST(AvoidanceRows, OnlyTheNearestTracksInRange) {
  const Eigen::Vector3d q(0.0, 0.0, 2.0);
  std::vector<TrackedObstacle> tracks;
  std::vector<Eigen::Vector3d> centers;
  for (const double d : {1.4, 0.5, 2.0, 1.0}) {  // 2.0 m is out of range
    centers.push_back(q + Eigen::Vector3d(d, 0.0, 0.0));
    tracks.push_back(BoxTrack(centers.back(), {0.1, 0.1, 0.1}));
  }
  std::vector<control::HalfSpace> rows;
  AvoidanceRows(q, q, tracks, centers, 1.5, 0.2, 16, rows);
  EXPECT_EQ(rows.size(), 3U);
  // Two rows: the tracks at 0.5 and 1.0 m, nearest first (each row's boundary is 0.3 m short
  // of its center, towards q).
  AvoidanceRows(q, q, tracks, centers, 1.5, 0.2, 2, rows);
  ASSERT_EQ(rows.size(), 2U);
  EXPECT_NEAR(rows[0].d, 0.5 - 0.3, 1e-12);
  EXPECT_NEAR(rows[1].d, 1.0 - 0.3, 1e-12);
  EXPECT_TRUE(rows[0].n.isApprox(Eigen::Vector3d::UnitX()));
  AvoidanceRows(q, q, tracks, centers, 1.5, 0.2, 0, rows);
  EXPECT_TRUE(rows.empty());
}

TEST(AvoidanceRows, APlanOnTheCenterIsPushedTowardsTheRobotOrUp) {
  const Eigen::Vector3d o(3.0, 0.0, 2.0);
  const std::vector<TrackedObstacle> tracks = {BoxTrack(o, {0.3, 0.3, 0.3})};
  std::vector<control::HalfSpace> rows;
  AvoidanceRows(o, Eigen::Vector3d(0.0, 0.0, 2.0), tracks, {o}, 1.5, 0.35, 3, rows);
  ASSERT_EQ(rows.size(), 1U);
  EXPECT_TRUE(rows[0].n.isApprox(Eigen::Vector3d::UnitX()));  // keep on the robot's side (-x)
  AvoidanceRows(o, o, tracks, {o}, 1.5, 0.35, 3, rows);
  ASSERT_EQ(rows.size(), 1U);
  EXPECT_TRUE(rows[0].n.isApprox(-Eigen::Vector3d::UnitZ()));  // above it
}

}  // namespace
}  // namespace dynfly::system

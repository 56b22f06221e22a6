// The simulator's loop: outcomes and their reasons, odometry, determinism of recordings.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "dynfly/sim/recording.hpp"
#include "dynfly/sim/simulator.hpp"

namespace dynfly::sim {
namespace {

namespace fs = std::filesystem;

Scene OpenScene() {
  Scene s;
  s.name = "test";
  s.source = "test";
  s.start_W = Eigen::Vector3d(0, 0, 2);
  s.goal_W = Eigen::Vector3d(10, 0, 2);
  s.time_limit_s = 5.0;
  s.sensor.width_px = 32;
  s.sensor.height_px = 24;
  return s;
}

RateThrustCommand Hover(const Scene& s) {
  RateThrustCommand c;
  c.thrust_n = s.vehicle.HoverThrustN();
  return c;
}

TEST(Simulator, HoverTimesOutWithReason) {
  const Scene s = OpenScene();
  Simulator sim(s, 1);
  SimulatorEvents ev;
  sim.AdvanceTo(10.0, Hover(s), ev);
  EXPECT_EQ(sim.status().outcome, Outcome::kTimeout);
  EXPECT_NEAR(sim.time_s(), 5.0, 2e-3);  // stops at the time limit
  EXPECT_NE(sim.status().reason.find("time limit"), std::string::npos);
  // Frames at 30 Hz and odometry at 100 Hz over [0, 5): the trial ends at 5 s, before the
  // events due then.
  EXPECT_EQ(ev.frames.size(), 150u);
  EXPECT_EQ(ev.odometry.size(), 500u);
  for (std::size_t i = 1; i < ev.frames.size(); ++i) {
    EXPECT_NEAR(ev.frames[i].cloud.stamp_s - ev.frames[i - 1].cloud.stamp_s, 1.0 / 30.0, 1e-9);
  }
  EXPECT_NEAR(sim.status().min_static_clearance_m, 2.0, 1e-6);  // the ground
}

TEST(Simulator, FallingHitsTheGround) {
  const Scene s = OpenScene();
  Simulator sim(s, 1);
  SimulatorEvents ev;
  RateThrustCommand off;
  sim.AdvanceTo(5.0, off, ev);
  EXPECT_EQ(sim.status().outcome, Outcome::kCollisionStatic);
  EXPECT_NE(sim.status().reason.find("the ground"), std::string::npos);
  EXPECT_NEAR(sim.status().end_p_W.z(), s.vehicle.collision_radius_m, 0.02);
  EXPECT_LT(sim.status().end_time_s, 1.0);
}

TEST(Simulator, ClimbingLeavesTheBounds) {
  Scene s = OpenScene();
  s.bounds_max_W.z() = 4.0;
  Simulator sim(s, 1);
  SimulatorEvents ev;
  RateThrustCommand up;
  up.thrust_n = 2.0 * s.vehicle.HoverThrustN();
  sim.AdvanceTo(5.0, up, ev);
  EXPECT_EQ(sim.status().outcome, Outcome::kOutOfBounds);
  EXPECT_NEAR(sim.status().end_p_W.z(), 4.0, 0.02);
}

TEST(Simulator, KinematicFlightReachesGoalAndHitsAMovingObject) {
  Scene s = OpenScene();
  MovingSpec m;
  m.object.name = "blocker";
  m.object.shape.type = ShapeType::kSphere;
  m.object.shape.radius_m = 0.5;
  m.object.motion = Linear{Eigen::Vector3d(5, 0, 2), Eigen::Vector3d::Zero(), 0.0};
  s.moving.push_back(m);
  Simulator sim(s, 1);
  SimulatorEvents ev;
  sim.AdvanceKinematicTo(4.0, StraightLineTrajectory(s.start_W, s.goal_W, 3.0), ev);
  EXPECT_EQ(sim.status().outcome, Outcome::kCollisionMoving);
  EXPECT_NE(sim.status().reason.find("blocker"), std::string::npos);
  // Touches at x = 5 - 0.5 - 0.25: t = 4.25 / 3.
  EXPECT_NEAR(sim.status().end_time_s, 4.25 / 3.0, 2e-3);
  EXPECT_LT(sim.status().min_moving_clearance_m, 0.0);  // the kinematic flight went on through it

  Scene clear = OpenScene();
  Simulator ok(clear, 1);
  ok.AdvanceKinematicTo(4.0, StraightLineTrajectory(clear.start_W, clear.goal_W, 3.0), ev);
  EXPECT_EQ(ok.status().outcome, Outcome::kSuccess);
  EXPECT_NEAR(ok.status().end_time_s, 9.5 / 3.0, 2e-3);
}

VehicleState StateAt(double t_s, const Eigen::Vector3d& p_W, double yaw_rad,
                     const Eigen::Vector3d& v_W = Eigen::Vector3d::Zero()) {
  VehicleState s;
  s.t_s = t_s;
  s.T_WB = Pose(Eigen::Quaterniond(Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitZ())), p_W);
  s.v_WB_W = v_W;
  return s;
}

TEST(SampledTrajectory, InterpolatesBetweenSamplesAndHoldsOutside) {
  const auto traj =
      SampledTrajectory({StateAt(1.0, {0, 0, 1}, 0.0, {2, 0, 0}), StateAt(2.0, {2, 0, 1}, M_PI / 2, {0, 2, 0})});
  const VehicleState mid = traj(1.25);
  EXPECT_DOUBLE_EQ(mid.t_s, 1.25);
  EXPECT_NEAR((mid.T_WB.p - Eigen::Vector3d(0.5, 0, 1)).norm(), 0.0, 1e-12);
  EXPECT_NEAR((mid.v_WB_W - Eigen::Vector3d(1.5, 0.5, 0)).norm(), 0.0, 1e-12);
  const Eigen::Vector3d x = mid.T_WB.R() * Eigen::Vector3d::UnitX();
  EXPECT_NEAR(std::atan2(x.y(), x.x()), M_PI / 8, 1e-9);  // slerp: a quarter of the way to 90 degrees
  const VehicleState before = traj(0.0);
  EXPECT_NEAR((before.T_WB.p - Eigen::Vector3d(0, 0, 1)).norm(), 0.0, 1e-12);
  EXPECT_EQ(before.v_WB_W, Eigen::Vector3d::Zero()) << "resting where the flight starts";
  // On a sample: that sample, rates included.
  EXPECT_NEAR((traj(1.0).v_WB_W - Eigen::Vector3d(2, 0, 0)).norm(), 0.0, 1e-12);
  EXPECT_NEAR((traj(2.0).v_WB_W - Eigen::Vector3d(0, 2, 0)).norm(), 0.0, 1e-12);
  EXPECT_NEAR((traj(2.0).T_WB.p - Eigen::Vector3d(2, 0, 1)).norm(), 0.0, 1e-12);
  const VehicleState after = traj(5.0);
  EXPECT_NEAR((after.T_WB.p - Eigen::Vector3d(2, 0, 1)).norm(), 0.0, 1e-12);
  EXPECT_EQ(after.v_WB_W, Eigen::Vector3d::Zero()) << "hovering where the flight ended";
  EXPECT_DOUBLE_EQ(after.t_s, 5.0);
}

TEST(SampledTrajectory, TheSignOfAQuaternionDoesNotMatter) {
  // The same attitudes, the second written as -q: slerp takes the shorter arc either way.
  VehicleState a = StateAt(0.0, {0, 0, 1}, 0.0), b = StateAt(1.0, {0, 0, 1}, M_PI / 2);
  VehicleState b_neg = b;
  b_neg.T_WB.q.coeffs() = -b.T_WB.q.coeffs();
  const Eigen::Matrix3d R = SampledTrajectory({a, b})(0.5).T_WB.R();
  const Eigen::Matrix3d R_neg = SampledTrajectory({a, b_neg})(0.5).T_WB.R();
  EXPECT_NEAR((R - R_neg).norm(), 0.0, 1e-12);
  const Eigen::Vector3d x = R_neg * Eigen::Vector3d::UnitX();
  EXPECT_NEAR(std::atan2(x.y(), x.x()), M_PI / 4, 1e-9);
}

TEST(SampledTrajectory, RefusesEmptyUnorderedOrNonFiniteSamples) {
  EXPECT_THROW(SampledTrajectory({}), Error);
  EXPECT_THROW(SampledTrajectory({StateAt(1.0, {0, 0, 1}, 0), StateAt(1.0, {1, 0, 1}, 0)}), Error);
  EXPECT_THROW(SampledTrajectory({StateAt(0.0, {0, 0, 1}, 0), StateAt(1.0, {NAN, 0, 1}, 0)}), Error);
  try {
    SampledTrajectory({StateAt(2.0, {0, 0, 1}, 0), StateAt(1.0, {1, 0, 1}, 0)});
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("sample 1"), std::string::npos) << e.what();
  }
}

TEST(Odometry, DelayDropoutsAndNoise) {
  OdometryOptions o;
  o.delay_s = 0.05;
  o.dropout_probability = 0.2;
  o.position_noise_m = 0.1;
  OdometrySource src(o, 4);
  std::vector<Odometry> out;
  VehicleState truth;
  double sum2 = 0.0;
  for (int i = 0; i < 5000; ++i) {
    truth.t_s = src.NextMeasurementTimeS();
    src.Measure(truth);
    const std::size_t before = out.size();
    src.Deliver(truth.t_s, out);
    for (std::size_t k = before; k < out.size(); ++k) {
      EXPECT_LE(out[k].t_s + o.delay_s, truth.t_s + 1e-9);  // never early
      EXPECT_GE(out[k].t_s + o.delay_s, truth.t_s - 0.011);  // delivered at the first tick after
      sum2 += out[k].T_WB.p.squaredNorm();
    }
  }
  EXPECT_NEAR(static_cast<double>(src.dropped()) / 5000.0, 0.2, 0.03);
  EXPECT_NEAR(std::sqrt(sum2 / (3.0 * out.size())), 0.1, 0.01);
  o.dropout_probability = 1.5;
  EXPECT_THROW(OdometrySource(o, 0), Error);
}

std::string ReadFile(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::map<std::string, std::string> ReadTree(const fs::path& dir) {
  std::map<std::string, std::string> files;
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    if (e.is_regular_file()) files[fs::relative(e.path(), dir).string()] = ReadFile(e.path());
  }
  return files;
}

TEST(Recording, SameSceneAndSeedGiveByteIdenticalSequences) {
  const Scene scene = LoadScene("paper_scene1");
  const fs::path root = fs::temp_directory_path() / "dynfly_recording_test";
  fs::remove_all(root);
  RecordOptions o;
  o.duration_s = 1.0;
  o.seed = 7;
  o.out_dir = (root / "a").string();
  const RecordSummary a = Record(scene, o);
  o.out_dir = (root / "b").string();
  Record(scene, o);
  o.seed = 8;
  o.out_dir = (root / "c").string();
  Record(scene, o);
  const auto ta = ReadTree(root / "a");
  const auto tb = ReadTree(root / "b");
  const auto tc = ReadTree(root / "c");
  EXPECT_EQ(a.frames, 30u);
  // bins, labels, poses, poses_true, times, calib, objects.csv, sequence.json
  ASSERT_EQ(ta.size(), 2u * 30u + 6u);
  EXPECT_TRUE(ta == tb);
  EXPECT_NE(ta.at("objects.csv"), tc.at("objects.csv"));  // phases are drawn from the seed

  // The files are what the format says: 16-byte points, one label word per point.
  const std::string bin = ta.at("velodyne/000010.bin");
  const std::string lab = ta.at("labels/000010.label");
  EXPECT_EQ(bin.size() % 16, 0u);
  EXPECT_EQ(bin.size() / 16, lab.size() / 4);
  std::istringstream poses(ta.at("poses.txt"));
  int lines = 0;
  for (std::string line; std::getline(poses, line);) {
    std::istringstream ls(line);
    double v = 0;
    int n = 0;
    while (ls >> v) ++n;
    EXPECT_EQ(n, 12);
    ++lines;
  }
  EXPECT_EQ(lines, 30);
  fs::remove_all(root);
}

TEST(Recording, AFlownPathIsFollowedAndReported) {
  // A quarter circle of radius 4 m at 2 m/s around (0, 4, 2), facing along the flight, sampled
  // at 100 Hz like a trial's trajectory.
  const Scene scene = LoadScene("paper_scene1");
  std::vector<VehicleState> flown;
  const double w = 2.0 / 4.0;
  for (int k = 0; k <= 100; ++k) {
    const double t = 0.01 * k;
    const double a = w * t;
    flown.push_back(StateAt(t, {4 * std::sin(a), 4 - 4 * std::cos(a), 2}, a, {2 * std::cos(a), 2 * std::sin(a), 0}));
  }
  const fs::path root = fs::temp_directory_path() / "dynfly_recording_flown_test";
  fs::remove_all(root);
  RecordOptions o;
  o.out_dir = root.string();
  o.flown = flown;
  o.flown_by = "test";
  const RecordSummary sum = Record(scene, o);
  EXPECT_EQ(sum.frames, 30u);  // the flown path's 1.0 s at 30 Hz (frames at 0, 1/30, ..., 29/30 s)
  EXPECT_DOUBLE_EQ(sum.sim_duration_s, 1.0);
  const std::string meta = ReadFile(root / "sequence.json");
  EXPECT_NE(meta.find("\"path\": \"flown\""), std::string::npos) << meta;
  EXPECT_NE(meta.find("\"flown_by\": \"test\""), std::string::npos) << meta;
  EXPECT_EQ(meta.find("speed_mps"), std::string::npos) << meta;
  // Frame k's true sensor pose is the path's body pose at its stamp times the extrinsic.
  std::istringstream poses(ReadFile(root / "poses_true.txt"));
  std::istringstream times(ReadFile(root / "times.txt"));
  const Pose T_BS = Simulator(scene, 0).sensor().T_BS();
  int k = 0;
  for (std::string line; std::getline(poses, line); ++k) {
    std::istringstream ls(line);
    double m[12];
    for (double& v : m) ls >> v;
    double t = 0;
    times >> t;
    const double a = w * t;
    const Pose T_WB(Eigen::Quaterniond(Eigen::AngleAxisd(a, Eigen::Vector3d::UnitZ())),
                    Eigen::Vector3d(4 * std::sin(a), 4 - 4 * std::cos(a), 2));
    const Pose T_WS = T_WB * T_BS;
    EXPECT_NEAR((Eigen::Vector3d(m[3], m[7], m[11]) - T_WS.p).norm(), 0.0, 2e-3) << "frame " << k;  // chords of 2 cm
    EXPECT_NEAR(m[0], T_WS.R()(0, 0), 1e-3) << "frame " << k;
  }
  EXPECT_EQ(k, 30);
  // A flown path keeps its own speeds.
  o.speed_mps = 2.0;
  EXPECT_THROW(Record(scene, o), Error);
  // Bad samples or a path that ends at t <= 0 are refused before anything is written.
  fs::remove_all(root);
  o.speed_mps = 0.0;
  o.flown = {StateAt(0.0, {0, 0, 2}, 0.0)};
  EXPECT_THROW(Record(scene, o), Error);
  o.flown = {StateAt(0.0, {0, 0, 2}, 0.0), StateAt(0.5, {NAN, 0, 2}, 0.0)};
  EXPECT_THROW(Record(scene, o), Error);
  EXPECT_FALSE(fs::exists(root));
  fs::remove_all(root);
}

TEST(Recording, InvalidOptionsAndUnwritableFolder) {
  const Scene scene = LoadScene("paper_scene1");
  RecordOptions o;
  EXPECT_THROW(Record(scene, o), Error);  // no folder
  o.out_dir = "/proc/dynfly_cannot_write_here";
  o.duration_s = 0.1;
  EXPECT_THROW(Record(scene, o), Error);
}

}  // namespace
}  // namespace dynfly::sim

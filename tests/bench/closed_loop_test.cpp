// Short deterministic closed-loop trials (simulator + Navigator), checked against the
// simulator's ground truth. Small scenes, a small depth image, a few seconds each.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <string>
#include <utility>

#include "dynfly/bench/campaign.hpp"
#include "dynfly/bench/replay.hpp"
#include "dynfly/bench/trial.hpp"
#include "dynfly/sim/recording.hpp"
#include "dynfly/sim/scene.hpp"

namespace dynfly::bench {
namespace {

// A scene with the given extra YAML (static objects, moving objects), 12 m long.
sim::Scene MakeScene(const std::string& name, const std::string& extra, double time_limit_s = 14.0) {
  const std::string yaml = "name: " + name +
                           "\n"
                           "start: [0, 0, 1.5]\n"
                           "goal: [12, 0, 1.5]\n"
                           "goal_tolerance_m: 0.5\n"
                           "time_limit_s: " +
                           std::to_string(time_limit_s) +
                           "\n"
                           "bounds_min: [-3, -6, 0]\n"
                           "bounds_max: [16, 6, 5]\n"
                           "ground: true\n"
                           "reference_speed_mps: 2.5\n"
                           "sensor: {type: depth_camera, rate_hz: 30, width_px: 80, height_px: 60}\n" +
                           extra;
  return sim::ParseScene(yaml, name);
}

TEST(ClosedLoop, EmptySceneReachesTheGoal) {
  const sim::Scene scene = MakeScene("empty", "");
  TrialOptions o;
  const TrialResult r = RunTrial(scene, o);
  EXPECT_TRUE(r.success) << r.reason;
  EXPECT_EQ(r.outcome, sim::Outcome::kSuccess);
  // The end point is within the goal tolerance (simulator truth), and it took a plausible time.
  EXPECT_LT((r.end_p_W - scene.goal_W).norm(), scene.goal_tolerance_m + 1e-9);
  EXPECT_GT(r.t_flight_s, 12.0 / 4.0);
  EXPECT_LT(r.t_flight_s, 12.0);
  EXPECT_LE(r.v_max_mps, 4.0 * std::sqrt(3.0) + 0.1);
  EXPECT_GT(r.nav.frames, 50u);
  EXPECT_EQ(r.nav.refused_frames, 0u);
}

TEST(ClosedLoop, AWallItCannotPassStopsItWithoutACollision) {
  // A wall across the whole flying volume at x = 6: no path exists; the vehicle must hold
  // (the trial times out), never touch it.
  const sim::Scene scene = MakeScene("wall", "static:\n  - {type: box, size: [0.4, 14, 6], center: [6, 0, 3]}\n", 8.0);
  TrialOptions o;
  const TrialResult r = RunTrial(scene, o);
  EXPECT_EQ(r.outcome, sim::Outcome::kTimeout) << r.reason;
  EXPECT_FALSE(r.success);
  EXPECT_GT(r.min_static_clearance_m, 0.25);
  EXPECT_LT(r.end_p_W.x(), 6.0 - 0.2 - 0.25);
  EXPECT_GT(r.nav.astar_failures, 0u);
  EXPECT_FALSE(r.reason.empty());
}

TEST(ClosedLoop, AvoidsASingleCrossingBall) {
  // A ball crossing the flight line at x = 6 when the vehicle gets there.
  const sim::Scene scene = MakeScene(
      "ball", "moving:\n  - name: ball\n    shape: {type: sphere, radius: 0.3}\n"
              "    motion: {model: linear, start: [6, -5, 1.5], velocity: [0, 2, 0], start_time_s: 0.5}\n");
  for (const char* planner : {"dynipc", "dynipc-oracle", "dynipc-truth-labels"}) {
    TrialOptions o;
    o.planner = system::ParsePlanner(planner);
    // Frames with moving points labelled but no track yet: the tracker confirming a new track.
    int untracked = 0;
    const TrialResult r = RunTrial(
        scene, o,
        [&](const sim::Simulator&, const system::Navigator& nav, const sim::SensorFrame* f, const RateThrustCommand*) {
          if (f == nullptr) return;
          const auto& labels = nav.last_labels();
          const bool moving = std::find(labels.begin(), labels.end(), PointLabel::kDynamic) != labels.end();
          untracked += moving && nav.tracks().empty() ? 1 : 0;
        });
    EXPECT_TRUE(r.success) << planner << ": " << r.reason;
    EXPECT_GT(r.min_moving_clearance_m, 0.25) << planner;
    EXPECT_EQ(r.nav.refused_frames, 0U) << planner;
    if (std::string(planner) == "dynipc-truth-labels") {
      // The trial hands it the truth labels: every moving point labelled, nothing else; and its
      // tracks are the tracker's, confirmed a few frames after the ball's first points.
      EXPECT_GT(r.det_tp, 100U);
      EXPECT_EQ(r.det_fp, 0U);
      EXPECT_EQ(r.det_fn, 0U);
      EXPECT_GE(untracked, 2);
    }
    if (std::string(planner) == "dynipc-oracle") {
      EXPECT_EQ(untracked, 0) << "the true objects come with every frame";
    }
  }
}

TEST(ClosedLoop, ARecordingOfAFlownTrialFollowsItToTheGoal) {
  // The oracle flies around a box on the straight line; the recording along its path reaches
  // the goal without the collision the straight line has.
  const sim::Scene scene = MakeScene("detour", "static:\n  - {type: box, size: [1, 2, 4], center: [6, 0, 2]}\n");
  TrialOptions o;
  o.planner = system::Planner::kDynIpcOracle;
  const TrialResult r = RunTrial(scene, o);
  ASSERT_TRUE(r.success) << r.reason;
  const std::vector<VehicleState> path = FlownPath(r);
  ASSERT_GT(path.size(), r.trajectory.size());
  EXPECT_DOUBLE_EQ(path.back().t_s, r.t_flight_s);
  EXPECT_EQ(path.back().T_WB.p, r.end_p_W);
  const auto dir = std::filesystem::temp_directory_path() / "dynfly_flown_recording_test";
  std::filesystem::remove_all(dir);
  sim::RecordOptions rec;
  rec.out_dir = dir.string();
  rec.seed = o.seed;
  rec.flown = path;
  const sim::RecordSummary flown = sim::Record(scene, rec);
  EXPECT_EQ(flown.status.outcome, sim::Outcome::kSuccess) << flown.status.reason;
  EXPECT_NEAR(flown.status.end_time_s, r.t_flight_s, 0.011);
  EXPECT_GT(flown.status.min_static_clearance_m, 0.25);
  rec.flown.clear();
  rec.duration_s = r.t_flight_s;
  const sim::RecordSummary straight = sim::Record(scene, rec);
  EXPECT_EQ(straight.status.outcome, sim::Outcome::kCollisionStatic) << straight.status.reason;
  std::filesystem::remove_all(dir);
}

TEST(ClosedLoop, SameSeedSameResult) {
  const sim::Scene scene = MakeScene(
      "ball2", "moving:\n  - name: ball\n    shape: {type: sphere, radius: 0.3}\n"
               "    motion: {model: linear, start: [6, -5, 1.5], velocity: [0, 2, 0], start_time_s: 0.5}\n",
      4.0);
  TrialOptions o;
  o.seed = 7;
  const TrialResult a = RunTrial(scene, o), b = RunTrial(scene, o);
  EXPECT_EQ(a.outcome, b.outcome);
  EXPECT_EQ(a.t_flight_s, b.t_flight_s);
  ASSERT_EQ(a.trajectory.size(), b.trajectory.size());
  for (std::size_t i = 0; i < a.trajectory.size(); ++i) {
    ASSERT_EQ(a.trajectory[i].T_WB.p, b.trajectory[i].T_WB.p) << "state " << i;
  }
  EXPECT_EQ(a.det_tp, b.det_tp);
  EXPECT_EQ(a.nav.replans, b.nav.replans);
}

TEST(ClosedLoop, IpcUsesNoDynamicLayerAndNoDynamicCost) {
  const sim::Scene scene = MakeScene(
      "ball3", "moving:\n  - name: ball\n    shape: {type: sphere, radius: 0.3}\n"
               "    motion: {model: linear, start: [4, -2, 1.5], velocity: [0, 1, 0], start_time_s: 0.0}\n",
      3.0);
  std::size_t dynamic_cells_ipc = 0, dynamic_cells_oracle = 0, obstacle_terms_ipc = 0, obstacle_terms_oracle = 0, labelled = 0;
  for (const char* planner : {"ipc", "dynipc-oracle"}) {
    TrialOptions o;
    o.planner = system::ParsePlanner(planner);
    const bool ipc = std::string(planner) == "ipc";
    RunTrial(
        scene, o,
        [&](const sim::Simulator&, const system::Navigator& nav, const sim::SensorFrame*, const RateThrustCommand*) {
          const std::size_t cells = nav.map().stats().dynamic_cells;
          const std::size_t terms = static_cast<std::size_t>(nav.mpc_result().obstacle_terms);
          (ipc ? dynamic_cells_ipc : dynamic_cells_oracle) += cells;
          (ipc ? obstacle_terms_ipc : obstacle_terms_oracle) += terms;
          if (ipc) {
            for (PointLabel l : nav.last_labels()) labelled += l == PointLabel::kDynamic;
            EXPECT_TRUE(nav.tracks().empty());
          }
        });
  }
  EXPECT_EQ(dynamic_cells_ipc, 0u);
  EXPECT_EQ(obstacle_terms_ipc, 0u);
  EXPECT_EQ(labelled, 0u);
  // The oracle, on the same scene, does use both (so the zeros above are not vacuous).
  EXPECT_GT(dynamic_cells_oracle, 0u);
  EXPECT_GT(obstacle_terms_oracle, 0u);
}

TEST(ClosedLoop, MetricsFollowTheSpec) {
  // T_flight over successful trials only; failures listed with seed and reason.
  TrialResult ok1, ok2, bad;
  ok1.scene = ok2.scene = bad.scene = "s";
  ok1.planner = ok2.planner = bad.planner = "dynipc";
  ok1.success = ok2.success = true;
  ok1.outcome = ok2.outcome = sim::Outcome::kSuccess;
  ok1.t_flight_s = 10.0;
  ok2.t_flight_s = 12.0;
  ok1.v_max_mps = 4.0;
  ok2.v_max_mps = 3.0;
  bad.outcome = sim::Outcome::kCollisionMoving;
  bad.t_flight_s = 2.0;
  bad.v_max_mps = 5.0;
  bad.seed = 9;
  bad.reason = "collision with moving object 1";
  ok1.times.perception = {1.0, 3.0};
  bad.times.perception = {5.0};
  ok1.min_static_clearance_m = ok2.min_static_clearance_m = 1.0;
  ok1.min_moving_clearance_m = ok2.min_moving_clearance_m = 2.0;
  bad.min_static_clearance_m = 0.8;
  bad.min_moving_clearance_m = 0.2;
  const CellSummary c = SummarizeCell({&ok1, &ok2, &bad});
  EXPECT_EQ(c.trials, 3);
  EXPECT_EQ(c.successes, 2);
  EXPECT_NEAR(c.success_rate, 2.0 / 3.0, 1e-12);
  EXPECT_NEAR(c.t_flight_s, 11.0, 1e-12);  // not 8: the failed trial does not count
  EXPECT_NEAR(c.v_max_mps, 3.5, 1e-12);
  EXPECT_NEAR(c.v_max_overall_mps, 5.0, 1e-12);
  EXPECT_EQ(c.collisions_moving, 1);
  EXPECT_NEAR(c.t_per_ms, 3.0, 1e-12);  // every frame of every trial
  EXPECT_NEAR(c.min_clearance_m, 0.2, 1e-12);
  ASSERT_EQ(c.failures.size(), 1u);
  EXPECT_EQ(c.failures[0].first, 9u);
  EXPECT_NE(c.failures[0].second.find("collision with moving object 1"), std::string::npos);
}

TEST(ClosedLoop, AFailingTrialReportsItsReasonAndTheReplayIsComplete) {
  // A wall right ahead and too little time: the trial fails, says why, and the replay has a
  // header, frame records and an end record.
  const sim::Scene scene = MakeScene("short", "static:\n  - {type: box, size: [0.4, 14, 6], center: [3, 0, 3]}\n", 1.5);
  TrialOptions o;
  const std::string dir = (std::filesystem::temp_directory_path() / "dynfly_closed_loop_replay").string();
  std::filesystem::remove_all(dir);
  ReplayWriter replay(dir, scene, o, 200);
  const TrialResult r = RunTrial(scene, o, replay.Observer());
  replay.Finish(r);
  EXPECT_FALSE(r.success);
  EXPECT_EQ(r.outcome, sim::Outcome::kTimeout);
  EXPECT_NE(r.reason.find("1.5"), std::string::npos) << r.reason;
  std::ifstream in(replay.path());
  std::string line, first, before_end, last;
  int lines = 0;
  while (std::getline(in, line)) {
    if (lines++ == 0) first = line;
    before_end = std::move(last);
    last = line;
  }
  EXPECT_NE(first.find("\"type\":\"header\""), std::string::npos);
  EXPECT_NE(last.find("\"type\":\"end\""), std::string::npos);
  EXPECT_EQ(static_cast<std::uint64_t>(lines), replay.records() + 2);
  EXPECT_GT(replay.records(), 20u);
  // Every frame the Navigator processed has its record, the one of the trial's final period
  // (1.5 s: camera frame 45, no tick after it) too, without a command.
  EXPECT_EQ(replay.records(), r.nav.frames);
  EXPECT_NE(before_end.find("\"frame_t\":1.5"), std::string::npos) << before_end.substr(0, 200);
  EXPECT_EQ(before_end.find("\"cmd\""), std::string::npos);
  EXPECT_THROW(RunTrial(scene, TrialOptions{system::Planner::kDynIpc, 1, 0.01, "fast", {}}), Error);
}

TEST(ClosedLoop, AFailedCorridorQpIsSolvedAgainWithLessOfTheCorridor) {
  // paper_scene2's clutter makes corridor QPs infeasible at polytope transitions. With the
  // retry the command comes from a QP of the tick almost always; without it those ticks replay
  // the last plan. The retry first keeps the robot's polytope (on every step, then on the first
  // steps), and only then drops the corridor. The oracle planner keeps perception out of it.
  // The front end runs without its clearance cost and its lead along the velocity: the plain
  // paths hug the boxes and turn where the vehicle is, so the QPs fail often enough in 6 s to
  // exercise every level (with either, the polytope as drawn was no longer dropped on this
  // flight).
  sim::Scene scene = sim::LoadScene("paper_scene2");
  scene.sensor.width_px = 80;
  scene.sensor.height_px = 60;
  scene.time_limit_s = 6.0;
  // The oracle without the clearance cost and the lead, with `change` made to its options.
  const auto plain = [](void (*change)(system::NavigatorOptions&)) {
    TrialOptions t;
    t.planner = system::Planner::kDynIpcOracle;
    t.configure = [change](system::NavigatorOptions& o) {
      o.search.clearance_weight = 0.0;
      o.front_end_lead_s = 0.0;
      change(o);
    };
    return t;
  };
  const TrialOptions with = plain([](system::NavigatorOptions&) {});
  const TrialOptions drop_only = plain([](system::NavigatorOptions& o) { o.corridor_retry_narrow = false; });
  const TrialOptions without = plain([](system::NavigatorOptions& o) { o.corridor_retry = false; });
  // The robot's polytope as the corridor drew it.
  const TrialOptions as_drawn = plain([](system::NavigatorOptions& o) { o.corridor_retry_stoppable = false; });
  const TrialResult a = RunTrial(scene, with);
  const TrialResult d = RunTrial(scene, drop_only);
  const TrialResult b = RunTrial(scene, without);
  const TrialResult s = RunTrial(scene, as_drawn);
  EXPECT_EQ(b.nav.corridor_drops + b.nav.corridor_narrowed, 0u);
  ASSERT_GT(b.nav.qp_failures, 0u) << "no corridor QP failed: the scene no longer exercises the retry";
  EXPECT_GT(d.nav.corridor_drops, 0u);
  EXPECT_EQ(d.nav.corridor_narrowed, 0u);
  EXPECT_LT(d.nav.qp_failures, b.nav.qp_failures);
  EXPECT_GT(a.nav.corridor_narrowed, 0u) << "the robot's polytope holds on some of those ticks";
  EXPECT_LT(a.nav.qp_failures, b.nav.qp_failures);
  // The robot on its polytope's border moving out cannot keep it from the first step; with the
  // half-spaces it cannot stop before moved out, the corridor is dropped on fewer ticks (here
  // none: 0 against 7 on a 6 s flight).
  EXPECT_GT(s.nav.corridor_narrowed, 0u);
  EXPECT_LT(a.nav.corridor_drops, s.nav.corridor_drops);
  std::printf(
      "[ summary  ] corridor narrowed / dropped: stoppable %llu / %llu, as drawn %llu / %llu, narrowing off - / %llu\n",
      static_cast<unsigned long long>(a.nav.corridor_narrowed), static_cast<unsigned long long>(a.nav.corridor_drops),
      static_cast<unsigned long long>(s.nav.corridor_narrowed), static_cast<unsigned long long>(s.nav.corridor_drops),
      static_cast<unsigned long long>(d.nav.corridor_drops));
}

}  // namespace
}  // namespace dynfly::bench

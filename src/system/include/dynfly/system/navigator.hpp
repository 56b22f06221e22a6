// The Navigator (spec 00 "the pipeline", spec 40 section 6): one object that takes sensor
// frames and odometry and returns rate-thrust commands, wiring
//   detect -> (static points) map static layer, (dynamic points) track -> map dynamic layer
//   -> front end (A* + pruning, when the remaining path collides, there is none, or the goal
//      changed) -> back end at 100 Hz (reference sampling, corridor from static points, MPC with
//      the dynamic cost, differential flatness).
// It knows nothing of the simulator. Planner configurations (spec 40 "baselines"):
//   dynipc         the full system;
//   ipc            IPC's original behaviour: no detection or tracking, every point goes into
//                  the static layer, no dynamic layer, no dynamic cost;
//   dynipc-oracle  the full planner fed with ground-truth labels and object states (the caller
//                  passes them with the frame), to separate perception errors from planning ones;
//   dynipc-truth-labels  dynipc with the detector replaced by ground-truth point labels (passed
//                  with the frame) and the tracker kept: it separates the detector's errors from
//                  the tracker's (ours, not in spec 40).
// Never throws after construction: bad input is refused with a Status, and Tick always returns
// a finite command within the vehicle's limits (a hover when nothing better is known).
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "dynfly/control/flatness.hpp"
#include "dynfly/control/mpc.hpp"
#include "dynfly/core/obstacle.hpp"
#include "dynfly/core/point_cloud.hpp"
#include "dynfly/core/state.hpp"
#include "dynfly/detect/detector.hpp"
#include "dynfly/map/occupancy_map.hpp"
#include "dynfly/plan/astar.hpp"
#include "dynfly/plan/corridor.hpp"
#include "dynfly/track/tracker.hpp"

namespace dynfly::system {

enum class Planner : std::uint8_t { kDynIpc = 0, kIpc, kDynIpcOracle, kDynIpcTruthLabels };
// Every planner, in the order of their names in messages and the CLI.
inline constexpr Planner kPlanners[] = {Planner::kDynIpc, Planner::kIpc, Planner::kDynIpcOracle,
                                        Planner::kDynIpcTruthLabels};
const char* ToString(Planner p);
// "dynipc", "ipc", "dynipc-oracle", "dynipc-truth-labels"; throws dynfly::Error naming the value
// and the known names otherwise.
Planner ParsePlanner(const std::string& name);
// What the caller of Navigator::OnFrame must pass with every frame for planner p: the per-point
// truth labels (dynipc-oracle, dynipc-truth-labels) and the true object states (dynipc-oracle).
inline bool TakesTruthLabels(Planner p) { return p == Planner::kDynIpcOracle || p == Planner::kDynIpcTruthLabels; }
inline bool TakesTruthTracks(Planner p) { return p == Planner::kDynIpcOracle; }

struct NavigatorOptions {
  Planner planner = Planner::kDynIpc;
  detect::DetectorOptions detector = detect::DetectorOptions::Preset("depth_camera");
  track::TrackerOptions tracker;
  map::MapOptions map;
  plan::SearchOptions search;
  plan::CorridorOptions corridor;
  control::MpcOptions mpc;
  double reference_speed_mps = 3.0;     // speed of the MPC reference along the path; the scene's reference_speed_mps
  double mass_kg = 1.5;                 // for collective thrust; spec 10 vehicle
  double max_thrust_n = 4.0 * 1.5 * kGravityMps2;  // thrust-to-weight 4; spec 10
  double max_body_rate_radps = 10.0;    // command saturation; spec 10 vehicle
  double goal_tolerance_m = 0.5;        // at the goal the reference is the goal itself
  double replan_period_s = 0.0;         // also replan at least this often (0: only when needed); our choice
  int reference_lead_steps = 1;         // reference n is the path point at t + n dt (docs/system.md); spec 40 reads 0
  // The A* search starts where the velocity takes the vehicle in front_end_lead_s (half or a
  // quarter of it when that segment is blocked), and the path runs from the vehicle through that
  // point: a path that turns away at the vehicle's position is one it cannot fly at speed. 0:
  // from the position. Not for ipc, nor within the goal's distance (docs/system.md). Ours;
  // 0.2 s measured against 0.3 s and none (docs/system.md).
  double front_end_lead_s = 0.2;
  // No lead while a track's center is within this distance [m]: then the turn away from it must
  // start at once. Ours; measured (docs/system.md).
  double front_end_lead_track_range_m = 5.0;
  double retry_period_s = 0.2;          // after a failed search, retry at most this often; our choice
  double yaw_rate_max_radps = 2.0;      // yaw follows the path at most this fast; our choice
  // With a camera (the detector preset's view is a pinhole), the yaw also looks at a track that
  // has left the view: one unseen for unseen_look_after_s up to the tracker's max_coast_s, its
  // last center ahead within unseen_look_range_m, turns the camera to path direction +
  // unseen_look_weight x the direction to it (1: the bisector), so an object turning out of the
  // view is seen coming back (docs/system.md). Weight 0: off. Ours.
  double unseen_look_weight = 1.0;
  double unseen_look_range_m = 6.0;
  double unseen_look_after_s = 0.1;
  double attitude_gain_per_s = 4.0;     // rate-mode attitude feedback to the flat attitude; our choice
  // Avoidance rows (ours; docs/system.md). Eq. 4's obstacle cost pulls the MPC's plan away from
  // the predicted obstacles; these half-spaces keep it out of them: for every step n within
  // avoid_horizon_s and every track whose predicted center o_n lies within avoid_range_m of the
  // last plan's position q_n at that time (the robot's position without a plan), p_n stays at
  // least the track box's extent along u = (q_n - o_n) / |q_n - o_n| + avoid_clearance_m from
  // o_n along u, for the nearest avoid_max_rows_per_step tracks of the step. Rows the corridor
  // contradicts are dropped for the tick (the corridor comes first). 0 rows: off.
  double avoid_clearance_m = 0.35;  // the vehicle's collision radius 0.25 + 0.1
  double avoid_range_m = 1.5;
  // Measured: over the whole horizon the pendulum's wrong predictions cost forest_dynamic.
  double avoid_horizon_s = 0.6;
  int avoid_max_rows_per_step = 3;
  bool corridor_retry = true;  // a failed corridor QP is solved again with less of the corridor (docs/system.md); ours
  bool corridor_retry_narrow = true;   // first with the robot's polytope on every step, then on the first steps; ours
  int corridor_retry_short_steps = 5;  // those first steps (0: skip that level); measured on forest_dynamic
  // In those levels each half-space of the robot's polytope that the robot can no longer stop
  // before (on its border moving out) is moved out to where it can; measured on forest_dynamic.
  bool corridor_retry_stoppable = true;

  Status Validate() const;
};

// Per-stage compute times of the last frame / tick [ms] (steady clock, one thread).
struct StageTimes {
  double detect_ms = 0.0, track_ms = 0.0, map_ms = 0.0, astar_ms = 0.0;  // frame stages
  double corridor_ms = 0.0, qp_ms = 0.0, mpc_ms = 0.0, flatness_ms = 0.0;  // tick stages (qp inside mpc)
};

struct NavigatorStats {
  std::uint64_t frames = 0, ticks = 0, replans = 0, astar_failures = 0, holds = 0;
  std::uint64_t qp_failures = 0;        // ticks whose command did not come from a QP of the tick (fallback or hold)
  // Ticks flown on the QP with the robot's polytope only (moved out where the robot cannot stop
  // before it) after the corridor QP failed.
  std::uint64_t corridor_narrowed = 0;
  std::uint64_t corridor_drops = 0;     // ticks flown on the QP without corridor after the corridor QP failed
  std::uint64_t refused_frames = 0;
  std::string last_error;               // the last refused input
};

// The avoidance rows of one MPC step (NavigatorOptions avoid_*): for the nearest max_rows
// (at most 16) tracks whose predicted centers (centers_W, aligned with tracks) lie within range_m
// of q_W, the last plan's position at the step, the half-space keeping the step's position at
// least the track box's extent along u + clearance_m from the center along u = unit(q - center);
// when q is on the center, u = unit(p_W - center), else up.
void AvoidanceRows(const Eigen::Vector3d& q_W, const Eigen::Vector3d& p_W, const std::vector<TrackedObstacle>& tracks,
                   const std::vector<Eigen::Vector3d>& centers_W, double range_m, double clearance_m, int max_rows,
                   std::vector<control::HalfSpace>& rows);

// The horizontal direction the camera should look at time t_s from p_W: `path_dir_W` (its
// horizontal part, unit) turned towards the nearest track that has not been seen for at least
// after_s and at most max_unseen_s and whose last center lies ahead of p_W (positive along the
// path) within range_m: the horizontal unit vector along path + weight x towards it.
// path_dir_W itself, unchanged, when no track qualifies, the weight is 0 or the path's direction
// has no horizontal part.
Eigen::Vector3d LookDirection(const Eigen::Vector3d& path_dir_W, const Eigen::Vector3d& p_W,
                              const std::vector<TrackedObstacle>& tracks, double t_s, double weight, double range_m,
                              double after_s, double max_unseen_s);

class Navigator {
 public:
  // Throws dynfly::Error on invalid options.
  explicit Navigator(const NavigatorOptions& options);
  ~Navigator();

  void SetGoal(const Eigen::Vector3d& goal_W);
  // The latest odometry (pose, velocity at its time). Refused if not finite, not a rotation
  // (quaternion norm off 1 by more than 1e-6) or going back.
  Status OnOdometry(const Odometry& odom);
  // One sensor frame: points in S, T_WS the sensor pose at the stamp. For dynipc-oracle the
  // caller passes per-point truth labels (truth_dynamic, aligned with the points) and the true
  // object states as tracks, for dynipc-truth-labels the labels alone; the other planners
  // ignore them.
  Status OnFrame(const PointCloud& cloud, const Pose& T_WS, const std::vector<std::uint8_t>* truth_dynamic = nullptr,
                 const std::vector<TrackedObstacle>* truth_tracks = nullptr);
  // The 100 Hz back end at time t_s (>= the last odometry's time). Never throws.
  RateThrustCommand Tick(double t_s);

  // What the last frame and tick produced (for the replay and the tests).
  const std::vector<PointLabel>& last_labels() const { return labels_; }
  const std::vector<TrackedObstacle>& tracks() const { return tracks_; }
  const plan::Path& path() const { return path_; }
  const plan::Corridor& corridor() const { return corridor_; }
  const std::vector<Eigen::Vector3d>& reference() const { return reference_; }
  const control::MpcResult& mpc_result() const { return mpc_result_; }
  const SampledTrajectory& mpc_plan() const { return mpc_->plan(); }
  const plan::SearchResult& last_search() const { return search_; }
  const map::OccupancyMap& map() const { return *map_; }
  const StageTimes& frame_times() const { return frame_times_; }
  const StageTimes& tick_times() const { return tick_times_; }
  const NavigatorStats& stats() const { return stats_; }
  const NavigatorOptions& options() const { return options_; }
  bool has_odometry() const { return has_odom_; }

 private:
  void FrontEnd(double t_s);
  // Where the A* search starts: the vehicle's position led along its velocity (front_end_lead_s).
  Eigen::Vector3d SearchStart(const Eigen::Vector3d& p_W, map::UnknownIs unknown) const;
  RateThrustCommand Hover(double t_s) const;
  RateThrustCommand Flatness(double t_s, const Eigen::Vector3d& a_W, const Eigen::Vector3d& j_W, double yaw, double yaw_rate);

  NavigatorOptions options_;
  std::unique_ptr<detect::MovingPointDetector> detector_;
  std::unique_ptr<track::Tracker> tracker_;
  track::SensorView view_;  // the sensor's field of view and its pose at the current frame
  std::unique_ptr<map::OccupancyMap> map_;
  std::unique_ptr<plan::AStar> astar_;
  std::unique_ptr<plan::CorridorBuilder> corridor_builder_;
  std::unique_ptr<control::Mpc> mpc_;
  control::FlatnessOptions flatness_options_;

  bool has_goal_ = false, goal_changed_ = false, has_odom_ = false;
  Eigen::Vector3d goal_W_ = Eigen::Vector3d::Zero();
  Odometry odom_;
  double last_replan_s_ = -1e9;
  Eigen::Vector3d last_a_cmd_W_ = Eigen::Vector3d::Zero();
  double yaw_ref_ = 0.0;
  bool yaw_init_ = false;
  std::vector<control::HalfSpace> own_rows_;  // the corridor retry's rows of the robot's polytope
  std::vector<std::vector<control::HalfSpace>> avoid_rows_;  // per MPC step: the avoidance rows
  double last_tick_s_ = -1e9;

  // Scratch reused across frames and ticks.
  detect::FrameLabels frame_labels_;
  std::vector<PointLabel> labels_;
  std::vector<Eigen::Vector3f> static_W_, dynamic_W_;
  std::vector<TrackedObstacle> tracks_;
  plan::SearchResult search_;
  plan::Path path_, pruned_, here_;  // here_: the robot-to-reference segment when there is no path
  plan::Corridor corridor_;
  std::vector<Eigen::Vector3d> reference_;
  std::vector<int> step_polytope_;
  control::MpcInput mpc_input_;
  control::MpcResult mpc_result_;
  StageTimes frame_times_, tick_times_;
  NavigatorStats stats_;
};

}  // namespace dynfly::system

// One closed-loop trial (spec 50): the simulator and the Navigator in lock-step.
//
// Loop: the simulator advances one control period (10 ms) under the held command; the
// odometry and sensor frames it produced go to the Navigator in time order (frames carry the
// truth labels and object states only for dynipc-oracle, the labels for dynipc-truth-labels);
// then the Navigator's 100 Hz tick computes the next command. With latency injection the
// command computed at t is applied from t + delay (fixed, or the measured compute time of the
// frame stages plus the tick); measured latency makes a run depend on the machine, and the
// result says so.
// Metrics per trial: outcome and reason (the simulator's), flight time, maximum and mean
// speed, path length, integrated squared jerk of the flown trajectory, minimum clearances to
// static and moving obstacles (true geometry), per-stage compute times, the end-to-end
// latency (frame arrival to the first command computed after it: frame stages + that tick),
// QP failures, and detection counts against the truth labels.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "dynfly/sim/scene.hpp"
#include "dynfly/sim/simulator.hpp"
#include "dynfly/system/navigator.hpp"

namespace dynfly::bench {

struct TrialOptions {
  system::Planner planner = system::Planner::kDynIpc;
  std::uint64_t seed = 1;
  double control_period_s = 0.01;   // the back end's 100 Hz; spec 40
  std::string latency = "none";     // none | measured | a fixed delay in ms ("5")
  // Optional overrides of the Navigator's options (after they are derived from the scene).
  std::function<void(system::NavigatorOptions&)> configure;
};

// The detector preset of a sensor's type, its view and ranges made the sensor's: free space at
// its maximum range (where the preset uses free space), the free-space view its field of view
// (a camera's, a LiDAR's elevation band), the depth images' view that field plus the preset's
// margins (12 degrees a side for a camera, 2 for a LiDAR), min_range_m raised to the sensor's
// minimum range and max_range_m to its maximum. Not fitted: the pixel sizes and the point pool
// (a wider view of the same pixels drops points beyond max_points_per_image, counted in the
// detector's stats). The built-in presets are these for the
// simulated sensors' defaults. Without it a Mid-360 set to 20 m would take the pixels left
// empty by its shorter range for free space out to the preset's 40 m (docs/detect.md).
detect::DetectorOptions DetectorOptionsFor(const sim::SensorOptions& sensor);

// Navigator options for a scene: the detector of its sensor (DetectorOptionsFor), the flight
// band and the corridor box from its bounds, the reference speed, the vehicle's mass and limits.
system::NavigatorOptions NavigatorOptionsFor(const sim::Scene& scene, system::Planner planner);

// Per-frame / per-tick samples of one stage [ms].
struct StageSamples {
  std::vector<double> detect, track, map, astar, corridor, qp, mpc, flatness, perception, replan, latency;
};

struct TrialResult {
  std::string scene;
  std::string planner;
  std::uint64_t seed = 0;
  sim::Outcome outcome = sim::Outcome::kRunning;
  std::string reason;
  bool success = false;
  double t_flight_s = 0.0;          // time to the goal (successful trials) or to the end
  double v_max_mps = 0.0;
  double mean_speed_mps = 0.0;
  double path_length_m = 0.0;
  double jerk_integral = 0.0;       // integral of |jerk|^2 over the flight [m^2/s^5]
  double min_static_clearance_m = 0.0;
  double min_moving_clearance_m = 0.0;
  Eigen::Vector3d end_p_W = Eigen::Vector3d::Zero();
  system::NavigatorStats nav;       // the Navigator's counters at the end (frames, ticks, replans, QP fallbacks, ...)
  std::uint64_t det_tp = 0, det_fp = 0, det_fn = 0;  // moving points, detector against truth
  bool latency_measured = false;    // the run depended on measured compute time
  StageSamples times;
  std::vector<VehicleState> trajectory;  // true states at odometry rate
};

// Called after every tick (for the replay): the simulator and the Navigator as they stand, the
// frame processed in this period (nullptr if none) and the tick's command. Also once when the
// trial ends in a period that processed a frame (a collision or the goal during that period):
// then with that frame and cmd nullptr, as no tick followed it.
using TrialObserver = std::function<void(const sim::Simulator&, const system::Navigator&, const sim::SensorFrame* frame,
                                         const RateThrustCommand* cmd)>;

// Runs one trial to its end. Throws dynfly::Error for invalid options (an unknown latency).
TrialResult RunTrial(const sim::Scene& scene, const TrialOptions& options, const TrialObserver& observer = {});

// The states a trial flew, for `sim::RecordOptions::flown`: its true trajectory (odometry
// rate) with the state where it ended appended, so a recording along it ends where the flight
// did (at the goal, or at its collision).
std::vector<VehicleState> FlownPath(const TrialResult& result);

// Truth for dynipc-oracle: the moving objects that exist at t_s as tracks with their exact
// current state and a constant-velocity prediction.
std::vector<TrackedObstacle> TruthTracks(const sim::World& world, double t_s);

}  // namespace dynfly::bench

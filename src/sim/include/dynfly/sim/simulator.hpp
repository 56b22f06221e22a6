// The headless, deterministic simulator (spec 10): one trial of one scene with one seed.
//
// Time advances in physics steps (vehicle_options.physics_dt_s), shortened to land exactly on
// every sensor batch and odometry time, which fire at their own simulated times. After each
// step the world moves, the collision and success checks run, and the minimum clearances are
// updated. Compute time never feeds back into simulated time here (lock-step).
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "dynfly/sim/odometry.hpp"
#include "dynfly/sim/quadrotor.hpp"
#include "dynfly/sim/scene.hpp"
#include "dynfly/sim/sensors.hpp"
#include "dynfly/sim/world.hpp"

namespace dynfly::sim {

enum class Outcome : std::uint8_t {
  kRunning = 0,
  kSuccess,
  kCollisionStatic,
  kCollisionMoving,
  kOutOfBounds,
  kNonFinite,
  kTimeout,
};
const char* OutcomeName(Outcome outcome);

struct TrialStatus {
  Outcome outcome = Outcome::kRunning;
  std::string reason;                 // human-readable, e.g. "collision with moving object 2 (ball1) at t=3.41 s"
  double end_time_s = 0.0;
  Eigen::Vector3d end_p_W = Eigen::Vector3d::Zero();  // where it ended (the collision point)
  std::uint32_t object_id = 0;        // the object hit, if a collision
  double min_static_clearance_m = World::kClearanceCapM;  // center to surface, minus nothing
  double min_moving_clearance_m = World::kClearanceCapM;
};

struct SimulatorEvents {
  std::vector<SensorFrame> frames;
  std::vector<Odometry> odometry;
  void clear() {
    frames.clear();
    odometry.clear();
  }
};

class Simulator {
 public:
  Simulator(const Scene& scene, std::uint64_t trial_seed);

  // Closed loop: advances under the held command to t_s, or until the trial ends.
  void AdvanceTo(double t_s, const RateThrustCommand& cmd, SimulatorEvents& events);
  // Kinematic: the vehicle follows `trajectory` exactly (recordings). A collision is recorded
  // in status() but does not stop the run.
  using KinematicTrajectory = std::function<VehicleState(double t_s)>;
  void AdvanceKinematicTo(double t_s, const KinematicTrajectory& trajectory, SimulatorEvents& events);

  double time_s() const { return state_.t_s; }
  const VehicleState& state() const { return state_; }
  bool done() const { return status_.outcome != Outcome::kRunning; }
  const TrialStatus& status() const { return status_; }
  const Scene& scene() const { return scene_; }
  const World& world() const { return world_; }
  const Sensor& sensor() const { return sensor_; }
  const Quadrotor& vehicle() const { return quad_; }
  // True vehicle states at odometry rate, for scoring.
  const std::vector<VehicleState>& true_trajectory() const { return true_trajectory_; }
  std::uint64_t rays_cast() const { return rays_cast_; }

 private:
  void Advance(double t_s, const RateThrustCommand* cmd, const KinematicTrajectory* trajectory, SimulatorEvents& events);
  // Updates clearances; the first terminal event (collision, bounds, goal, time) sets status_.
  void CheckOutcome();

  Scene scene_;
  World world_;
  Quadrotor quad_;
  Sensor sensor_;
  OdometrySource odometry_;
  VehicleState state_;
  TrialStatus status_;
  std::vector<VehicleState> true_trajectory_;
  std::uint64_t rays_cast_ = 0;
};

// The straight start-to-goal flight at constant speed, level, facing the goal, hovering at the
// goal after arrival: the trajectory of `dynfly record`.
Simulator::KinematicTrajectory StraightLineTrajectory(const Eigen::Vector3d& start_W, const Eigen::Vector3d& goal_W,
                                                      double speed_mps);

// A flight given by its samples (e.g. Simulator::true_trajectory() of a closed-loop trial):
// position, velocity, acceleration and body rates interpolated linearly, attitude by slerp;
// before the first sample and after the last the vehicle rests there (zero rates). Throws
// dynfly::Error when the samples are empty, not finite or their times are not increasing.
Simulator::KinematicTrajectory SampledTrajectory(std::vector<VehicleState> samples);

}  // namespace dynfly::sim

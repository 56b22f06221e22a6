#include "dynfly/sim/simulator.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace dynfly::sim {
namespace {

constexpr double kTimeEps = 1e-9;

std::string Format(const char* fmt, double a, double b = 0.0) {
  char buf[128];
  std::snprintf(buf, sizeof(buf), fmt, a, b);
  return buf;
}

}  // namespace

const char* OutcomeName(Outcome outcome) {
  switch (outcome) {
    case Outcome::kRunning:
      return "running";
    case Outcome::kSuccess:
      return "success";
    case Outcome::kCollisionStatic:
      return "collision_static";
    case Outcome::kCollisionMoving:
      return "collision_moving";
    case Outcome::kOutOfBounds:
      return "out_of_bounds";
    case Outcome::kNonFinite:
      return "non_finite_state";
    case Outcome::kTimeout:
      return "timeout";
  }
  return "unknown";
}

Simulator::Simulator(const Scene& scene, std::uint64_t trial_seed)
    : scene_(scene),
      world_(scene.Instantiate(trial_seed)),
      quad_(scene.vehicle),
      sensor_(scene.sensor, Scene::StreamSeed(trial_seed, 1)),
      odometry_(scene.odometry, Scene::StreamSeed(trial_seed, 2)) {
  scene_.Validate().ThrowIfError(scene_.source);
  const Eigen::Vector3d to_goal = scene_.goal_W - scene_.start_W;
  const double yaw = std::atan2(to_goal.y(), to_goal.x());
  state_.T_WB = Pose::FromXyzRpy(scene_.start_W, 0.0, 0.0, yaw);
  quad_.Reset(state_);
  world_.SetTime(0.0, state_.T_WB.p);
  CheckOutcome();
}

void Simulator::AdvanceTo(double t_s, const RateThrustCommand& cmd, SimulatorEvents& events) {
  Advance(t_s, &cmd, nullptr, events);
}

void Simulator::AdvanceKinematicTo(double t_s, const KinematicTrajectory& trajectory, SimulatorEvents& events) {
  Advance(t_s, nullptr, &trajectory, events);
}

void Simulator::Advance(double t_end, const RateThrustCommand* cmd, const KinematicTrajectory* trajectory,
                        SimulatorEvents& events) {
  const bool kinematic = trajectory != nullptr;
  const double dt = scene_.vehicle.physics_dt_s;
  // Events in [now, t_end) fire in this call; one at exactly t_end fires in the next.
  while (state_.t_s < t_end - kTimeEps && (kinematic || !done())) {
    const double t = state_.t_s;
    while (sensor_.NextBatchTimeS() <= t + kTimeEps) {
      if (sensor_.CastNextBatch(state_.T_WB, world_)) {
        events.frames.push_back(sensor_.TakeFrame());
        rays_cast_ += events.frames.back().rays_cast;
      }
    }
    while (odometry_.NextMeasurementTimeS() <= t + kTimeEps) {
      odometry_.Measure(state_);
      true_trajectory_.push_back(state_);
    }
    odometry_.Deliver(t, events.odometry);

    const double t_next = std::min({t_end, t + dt, sensor_.NextBatchTimeS(), odometry_.NextMeasurementTimeS()});
    if (kinematic) {
      const VehicleState next = (*trajectory)(t_next);
      state_ = next;
      state_.t_s = t_next;
    } else {
      quad_.AdvanceTo(t_next, *cmd);
      state_ = quad_.state();
    }
    world_.SetTime(state_.t_s, state_.T_WB.p);
    CheckOutcome();
  }
  odometry_.Deliver(state_.t_s, events.odometry);
}

void Simulator::CheckOutcome() {
  const bool first = status_.outcome == Outcome::kRunning;
  const auto end = [&](Outcome o, std::string reason, std::uint32_t id = 0) {
    if (!first) return;
    status_.outcome = o;
    status_.reason = std::move(reason);
    status_.end_time_s = state_.t_s;
    status_.end_p_W = state_.T_WB.p;
    status_.object_id = id;
  };
  if (!state_.AllFinite()) {
    end(Outcome::kNonFinite, "non-finite vehicle state" + Format(" at t=%.3f s", state_.t_s));
    return;
  }
  const Eigen::Vector3d& p = state_.T_WB.p;
  const Clearance c = world_.ClearanceAt(p);
  status_.min_static_clearance_m = std::min(status_.min_static_clearance_m, c.static_m);
  status_.min_moving_clearance_m = std::min(status_.min_moving_clearance_m, c.moving_m);
  const double r = scene_.vehicle.collision_radius_m;
  if (c.moving_m < r) {
    const std::string& name = world_.description().moving[c.moving_id - 1].name;
    end(Outcome::kCollisionMoving,
        "collision with moving object " + std::to_string(c.moving_id) + " (" + name + ")" +
            Format(" at t=%.3f s, clearance %.3f m", state_.t_s, c.moving_m),
        c.moving_id);
  } else if (c.static_m < r) {
    const std::string what = c.static_id == kGroundId ? std::string("the ground") : "static object " + std::to_string(c.static_id);
    end(Outcome::kCollisionStatic, "collision with " + what + Format(" at t=%.3f s, clearance %.3f m", state_.t_s, c.static_m),
        c.static_id);
  } else if ((p.array() < scene_.bounds_min_W.array()).any() || (p.array() > scene_.bounds_max_W.array()).any()) {
    end(Outcome::kOutOfBounds, "left the flying bounds" + Format(" at t=%.3f s", state_.t_s));
  } else if ((p - scene_.goal_W).norm() <= scene_.goal_tolerance_m) {
    end(Outcome::kSuccess, "reached the goal" + Format(" at t=%.3f s", state_.t_s));
  } else if (state_.t_s >= scene_.time_limit_s) {
    end(Outcome::kTimeout, "not at the goal by the time limit" + Format(" of %.1f s", scene_.time_limit_s));
  }
}

Simulator::KinematicTrajectory StraightLineTrajectory(const Eigen::Vector3d& start_W, const Eigen::Vector3d& goal_W,
                                                      double speed_mps) {
  const Eigen::Vector3d delta = goal_W - start_W;
  const double length = delta.norm();
  const Eigen::Vector3d dir = length > 0.0 ? Eigen::Vector3d(delta / length) : Eigen::Vector3d::UnitX();
  const double yaw = std::atan2(dir.y(), dir.x());
  const Eigen::Quaterniond q(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()));
  return [=](double t_s) {
    VehicleState s;
    s.t_s = t_s;
    const double travelled = std::clamp(speed_mps * t_s, 0.0, length);
    s.T_WB = Pose(q, start_W + dir * travelled);
    s.v_WB_W = (t_s >= 0.0 && speed_mps * t_s < length) ? Eigen::Vector3d(dir * speed_mps) : Eigen::Vector3d::Zero();
    return s;
  };
}

Simulator::KinematicTrajectory SampledTrajectory(std::vector<VehicleState> samples) {
  if (samples.empty()) throw Error("sampled trajectory: no samples");
  for (std::size_t i = 0; i < samples.size(); ++i) {
    const std::string which = "sampled trajectory: sample " + std::to_string(i);
    if (!samples[i].AllFinite()) throw Error(which + " is not finite");
    if (i > 0 && !(samples[i].t_s > samples[i - 1].t_s)) {
      throw Error(which + Format(" at t=%.6f s does not follow t=%.6f s", samples[i].t_s, samples[i - 1].t_s));
    }
  }
  return [samples = std::move(samples)](double t_s) {
    VehicleState s;
    const auto at_rest = [&s](const VehicleState& held) {
      s = held;  // hovering where the flight starts or ends
      s.v_WB_W.setZero();
      s.w_WB_B.setZero();
      s.a_WB_W.setZero();
    };
    if (!(t_s >= samples.front().t_s)) {  // before the flight (or a NaN time)
      at_rest(samples.front());
    } else if (t_s >= samples.back().t_s) {
      if (t_s == samples.back().t_s) {
        s = samples.back();
      } else {
        at_rest(samples.back());
      }
    } else {
      // front <= t < back: the first sample after t is neither the first nor past the end.
      const auto after = std::upper_bound(samples.begin(), samples.end(), t_s,
                                          [](double t, const VehicleState& x) { return t < x.t_s; });
      const VehicleState& a = *(after - 1);
      const VehicleState& b = *after;
      const double u = (t_s - a.t_s) / (b.t_s - a.t_s);
      s.T_WB = Interpolate(a.T_WB, b.T_WB, u);
      s.v_WB_W = a.v_WB_W + u * (b.v_WB_W - a.v_WB_W);
      s.w_WB_B = a.w_WB_B + u * (b.w_WB_B - a.w_WB_B);
      s.a_WB_W = a.a_WB_W + u * (b.a_WB_W - a.a_WB_W);
    }
    s.t_s = t_s;
    return s;
  };
}

}  // namespace dynfly::sim

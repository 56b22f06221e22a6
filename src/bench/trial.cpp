#include "dynfly/bench/trial.hpp"

#include <algorithm>
#include <cmath>
#include <deque>

#include "dynfly/core/time.hpp"

namespace dynfly::bench {

detect::DetectorOptions DetectorOptionsFor(const sim::SensorOptions& sensor) {
  detect::DetectorOptions o = detect::DetectorOptions::Preset(sensor.type);
  o.min_range_m = std::max(o.min_range_m, sensor.min_range_m);
  o.max_range_m = std::max(o.max_range_m, sensor.max_range_m);
  if (o.free_space_range_m > 0.0) o.free_space_range_m = sensor.max_range_m;
  if (sensor.Type() == sim::SensorType::kDepthCamera) {
    constexpr double kTurnMarginDeg = 12.0;  // the camera's yaw within an image's life
    o.free_hfov_deg = sensor.hfov_deg;
    o.free_vfov_deg = sensor.vfov_deg;
    o.az_max_deg = std::min(0.5 * sensor.hfov_deg + kTurnMarginDeg, 180.0);
    o.az_min_deg = -o.az_max_deg;
    o.el_max_deg = std::min(0.5 * sensor.vfov_deg + kTurnMarginDeg, 90.0);
    o.el_min_deg = -o.el_max_deg;
  } else {
    constexpr double kMarginDeg = 2.0;
    o.free_el_min_deg = sensor.elevation_min_deg;
    o.free_el_max_deg = sensor.elevation_max_deg;
    o.el_min_deg = std::max(sensor.elevation_min_deg - kMarginDeg, -90.0);
    o.el_max_deg = std::min(sensor.elevation_max_deg + kMarginDeg, 90.0);
  }
  return o;
}

system::NavigatorOptions NavigatorOptionsFor(const sim::Scene& scene, system::Planner planner) {
  system::NavigatorOptions o;
  o.planner = planner;
  o.detector = DetectorOptionsFor(scene.sensor);
  // The flight box: the scene's bounds less a margin, and a band above the ground by the
  // vehicle's size (at most 4 m up: higher flights are not what the scenes are about).
  const Eigen::Vector3d margin = Eigen::Vector3d::Constant(0.5);
  o.search.bounds_min_m = scene.bounds_min_W + margin;
  o.search.bounds_max_m = scene.bounds_max_W - margin;
  o.search.bounds_max_m.z() = std::min(o.search.bounds_max_m.z(), scene.bounds_min_W.z() + 4.0);
  // Unseen space is extruded under what was seen down to where it could still inflate a cell
  // of the flight box (docs/map.md); a configure hook that changes the box or the radius
  // must set this again.
  o.map.extrude_min_z_m = o.search.bounds_min_m.z() - o.map.inflation_radius_m;
  o.corridor.bounds_min_m = scene.bounds_min_W + Eigen::Vector3d::Constant(0.3);
  o.corridor.bounds_max_m = scene.bounds_max_W - Eigen::Vector3d::Constant(0.3);
  o.reference_speed_mps = scene.reference_speed_mps;
  o.corridor.horizon_length_m = scene.reference_speed_mps * o.mpc.horizon_steps * o.mpc.step_s;
  o.goal_tolerance_m = 0.5 * scene.goal_tolerance_m;
  // Trials are deterministic: the search is bounded by expansions only, not by wall time (the
  // QP has no time limit by default either).
  o.search.max_time_ms = 0.0;
  // Room for two polytopes of ~40 planes over the 15 steps (forest clutter gives 35).
  o.mpc.max_corridor_rows = 40 * o.mpc.horizon_steps;
  o.mass_kg = scene.vehicle.mass_kg;
  o.max_thrust_n = scene.vehicle.MaxThrustN();
  o.max_body_rate_radps = scene.vehicle.max_body_rate_radps;
  return o;
}

std::vector<TrackedObstacle> TruthTracks(const sim::World& world, double t_s) {
  std::vector<TrackedObstacle> out;
  for (std::size_t i = 0; i < world.description().moving.size(); ++i) {
    const sim::MovingObjectState s = world.MovingStateAt(i, t_s);
    if (!s.exists) continue;
    TrackedObstacle t;
    t.id = world.MovingId(i);
    t.box.center_W = s.primitive.center_W;
    t.box.half_size = 0.5 * (s.primitive.AabbMax() - s.primitive.AabbMin());
    t.v_W = s.v_W;
    t.motion = MotionClass::kConstantVelocity;
    t.prediction.t0_s = t_s;
    t.prediction.coeffs[0] = t.box.center_W;
    t.prediction.coeffs[1] = s.v_W;
    t.last_seen_s = t_s;
    t.detections = 100;
    out.push_back(t);
  }
  return out;
}

std::vector<VehicleState> FlownPath(const TrialResult& result) {
  std::vector<VehicleState> path = result.trajectory;
  // The flight ended between two odometry samples.
  if (!path.empty() && result.t_flight_s > path.back().t_s) {
    VehicleState end = path.back();
    end.t_s = result.t_flight_s;
    end.T_WB.p = result.end_p_W;
    path.push_back(end);
  }
  return path;
}

namespace {

double FixedLatencyMs(const std::string& latency) {
  if (latency == "none" || latency == "measured") return 0.0;
  char* end = nullptr;
  const double ms = std::strtod(latency.c_str(), &end);
  if (end == latency.c_str() || *end != '\0' || !(ms >= 0.0) || ms > 1000.0) {
    throw Error("latency '" + latency + "': none, measured, or a delay in milliseconds (0 to 1000)");
  }
  return ms;
}

}  // namespace

TrialResult RunTrial(const sim::Scene& scene, const TrialOptions& options, const TrialObserver& observer) {
  const double fixed_ms = FixedLatencyMs(options.latency);
  const bool measured = options.latency == "measured";
  if (!(options.control_period_s > 0.0 && options.control_period_s <= 0.1)) {
    throw Error("control_period_s must be in (0, 0.1] s");
  }
  system::NavigatorOptions nav_options = NavigatorOptionsFor(scene, options.planner);
  if (options.configure) options.configure(nav_options);
  system::Navigator nav(nav_options);
  nav.SetGoal(scene.goal_W);
  sim::Simulator sim(scene, options.seed);

  TrialResult r;
  r.scene = scene.name;
  r.planner = system::ToString(options.planner);
  r.seed = options.seed;
  r.latency_measured = measured;

  sim::SimulatorEvents events;
  RateThrustCommand applied;
  applied.thrust_n = scene.vehicle.HoverThrustN();
  // Commands waiting for their application time (latency injection).
  std::deque<std::pair<double, RateThrustCommand>> pending;
  const bool pass_labels = system::TakesTruthLabels(options.planner);
  const bool pass_tracks = system::TakesTruthTracks(options.planner);
  std::vector<std::uint8_t> truth_dynamic;
  double t = 0.0;
  const double period = options.control_period_s;
  while (!sim.done()) {
    // Advance, applying any delayed command at its time.
    const double t_next = t + period;
    while (!pending.empty() && pending.front().first <= t_next && !sim.done()) {
      if (pending.front().first > sim.time_s()) sim.AdvanceTo(pending.front().first, applied, events);
      applied = pending.front().second;
      pending.pop_front();
    }
    if (!sim.done()) sim.AdvanceTo(t_next, applied, events);
    t = t_next;
    for (const Odometry& o : events.odometry) nav.OnOdometry(o);
    const sim::SensorFrame* last_frame = nullptr;
    double frame_ms = 0.0;
    bool had_frame = false;
    for (const sim::SensorFrame& f : events.frames) {
      std::vector<TrackedObstacle> truth_tracks;
      if (pass_labels) {
        truth_dynamic.resize(f.truth.size());
        for (std::size_t i = 0; i < f.truth.size(); ++i) truth_dynamic[i] = f.truth[i].moving ? 1 : 0;
      }
      if (pass_tracks) truth_tracks = TruthTracks(sim.world(), f.cloud.stamp_s);
      const Status s =
          nav.OnFrame(f.cloud, f.T_WS, pass_labels ? &truth_dynamic : nullptr, pass_tracks ? &truth_tracks : nullptr);
      if (!s.ok()) continue;
      const system::StageTimes& ft = nav.frame_times();
      r.times.detect.push_back(ft.detect_ms);
      r.times.track.push_back(ft.track_ms);
      r.times.map.push_back(ft.map_ms);
      r.times.astar.push_back(ft.astar_ms);
      r.times.perception.push_back(ft.detect_ms + ft.track_ms);
      frame_ms += ft.detect_ms + ft.track_ms + ft.map_ms + ft.astar_ms;
      had_frame = true;
      // Detection scored against the truth labels (moving class).
      const auto& labels = nav.last_labels();
      for (std::size_t i = 0; i < labels.size() && i < f.truth.size(); ++i) {
        const bool pred = labels[i] == PointLabel::kDynamic, truth = f.truth[i].moving;
        r.det_tp += pred && truth;
        r.det_fp += pred && !truth;
        r.det_fn += !pred && truth;
      }
      last_frame = &f;
    }
    if (sim.done()) {
      // The trial ended in this period: its last frame is still observed, without a command.
      if (observer && last_frame != nullptr) observer(sim, nav, last_frame, nullptr);
      break;
    }
    const RateThrustCommand cmd = nav.Tick(sim.time_s());
    const system::StageTimes& tt = nav.tick_times();
    r.times.corridor.push_back(tt.corridor_ms);
    r.times.qp.push_back(tt.qp_ms);
    r.times.mpc.push_back(tt.mpc_ms);
    r.times.flatness.push_back(tt.flatness_ms);
    const double tick_ms = tt.corridor_ms + tt.mpc_ms + tt.flatness_ms;
    if (had_frame) {
      r.times.replan.push_back(nav.frame_times().astar_ms + tick_ms);
      r.times.latency.push_back(frame_ms + tick_ms);
    }
    if (observer) observer(sim, nav, last_frame, &cmd);
    const double delay_s = (measured ? (frame_ms + tick_ms) : fixed_ms) / 1000.0;
    if (delay_s > 0.0) {
      pending.emplace_back(sim.time_s() + delay_s, cmd);
    } else {
      applied = cmd;
    }
    events.clear();
  }

  const sim::TrialStatus& st = sim.status();
  r.outcome = st.outcome;
  r.reason = st.reason;
  r.success = st.outcome == sim::Outcome::kSuccess;
  r.t_flight_s = st.end_time_s;
  r.end_p_W = st.end_p_W;
  r.min_static_clearance_m = st.min_static_clearance_m;
  r.min_moving_clearance_m = st.min_moving_clearance_m;
  r.trajectory = sim.true_trajectory();
  const auto& traj = r.trajectory;
  for (std::size_t i = 0; i < traj.size(); ++i) {
    r.v_max_mps = std::max(r.v_max_mps, traj[i].v_WB_W.norm());
    if (i == 0) continue;
    const double dt = traj[i].t_s - traj[i - 1].t_s;
    r.path_length_m += (traj[i].T_WB.p - traj[i - 1].T_WB.p).norm();
    if (dt > 0) r.jerk_integral += ((traj[i].a_WB_W - traj[i - 1].a_WB_W) / dt).squaredNorm() * dt;
  }
  r.mean_speed_mps = r.t_flight_s > 0 ? r.path_length_m / r.t_flight_s : 0.0;
  r.nav = nav.stats();
  return r;
}

}  // namespace dynfly::bench

#include "dynfly/system/navigator.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "dynfly/core/time.hpp"
#include "dynfly/control/flatness.hpp"
#include "dynfly/plan/path.hpp"

namespace dynfly::system {

const char* ToString(Planner p) {
  switch (p) {
    case Planner::kDynIpc: return "dynipc";
    case Planner::kIpc: return "ipc";
    case Planner::kDynIpcOracle: return "dynipc-oracle";
    case Planner::kDynIpcTruthLabels:
      return "dynipc-truth-labels";
  }
  return "unknown";
}

namespace {

// A half-space the robot cannot stop before is moved this much beyond where it can (the corridor
// retry's stoppable polytope); ours.
constexpr double kStopMarginM = 0.05;

// The MPC rows of one step: the half-spaces of `poly`, none for nullptr.
void SetCorridorRows(const plan::Polytope* poly, std::vector<control::HalfSpace>& rows) {
  rows.clear();
  if (poly == nullptr) return;
  for (const plan::HalfSpace& h : poly->planes) rows.push_back({h.n, h.d});
}

// The rows of `poly` with each half-space moved out, where needed, to where the robot at p with
// velocity v and acceleration a can still stop along its normal, plus `margin`. max_acc and
// max_jerk are magnitudes the MPC's per-axis limits allow along any unit direction. Returns
// whether a half-space moved.
bool StoppableRows(const plan::Polytope& poly, const Eigen::Vector3d& p, const Eigen::Vector3d& v,
                   const Eigen::Vector3d& a, double max_acc, double max_jerk, double margin,
                   std::vector<control::HalfSpace>& rows) {
  rows.clear();
  bool moved = false;
  for (const plan::HalfSpace& h : poly.planes) {
    const double reach = h.n.dot(p) + control::StoppingDistance(h.n.dot(v), h.n.dot(a), max_acc, max_jerk) + margin;
    moved = moved || reach > h.d;
    rows.push_back({h.n, std::max(h.d, reach)});
  }
  return moved;
}

}  // namespace

Planner ParsePlanner(const std::string& name) {
  for (const Planner p : kPlanners) {
    if (name == ToString(p)) return p;
  }
  std::string known;
  for (const Planner p : kPlanners) known += (known.empty() ? "" : ", ") + std::string(ToString(p));
  throw Error("unknown planner '" + name + "' (" + known + ")");
}

Status NavigatorOptions::Validate() const {
  for (const Status& s : {detector.Validate(), tracker.Validate(), map.Validate(), search.Validate(), corridor.Validate(),
                          mpc.Validate()}) {
    if (!s.ok()) return s;
  }
  return check::First(
      {check::InRange("reference_speed_mps", reference_speed_mps, 0.01, 50.0), check::Positive("mass_kg", mass_kg),
       check::Positive("max_thrust_n", max_thrust_n), check::Positive("max_body_rate_radps", max_body_rate_radps),
       check::NonNegative("goal_tolerance_m", goal_tolerance_m), check::NonNegative("replan_period_s", replan_period_s),
       check::NonNegative("retry_period_s", retry_period_s),
       check::InRange("front_end_lead_s", front_end_lead_s, 0.0, 2.0),  // beyond 2 s: past the map's 5 m ray range at speed
       check::NonNegative("front_end_lead_track_range_m", front_end_lead_track_range_m),
       check::InRange("reference_lead_steps", reference_lead_steps, 0, 10),
       check::InRange("corridor_retry_short_steps", corridor_retry_short_steps, 0, 1000),
       check::Positive("yaw_rate_max_radps", yaw_rate_max_radps),
       check::NonNegative("unseen_look_weight", unseen_look_weight),
       check::NonNegative("unseen_look_range_m", unseen_look_range_m),
       check::NonNegative("unseen_look_after_s", unseen_look_after_s),
       check::NonNegative("attitude_gain_per_s", attitude_gain_per_s),
       check::NonNegative("avoid_clearance_m", avoid_clearance_m), check::NonNegative("avoid_range_m", avoid_range_m),
       check::NonNegative("avoid_horizon_s", avoid_horizon_s),
       check::InRange("avoid_max_rows_per_step", avoid_max_rows_per_step, 0, 16)});
}

void AvoidanceRows(const Eigen::Vector3d& q_W, const Eigen::Vector3d& p_W, const std::vector<TrackedObstacle>& tracks,
                   const std::vector<Eigen::Vector3d>& centers_W, double range_m, double clearance_m, int max_rows,
                   std::vector<control::HalfSpace>& rows) {
  rows.clear();
  constexpr int kMaxRows = 16;
  max_rows = std::min(max_rows, kMaxRows);
  if (max_rows <= 0) return;
  // The nearest max_rows tracks within range of q (a partial insertion: few tracks).
  struct Near {
    double dist;
    std::size_t k;
  };
  Near nearest[kMaxRows];
  int count = 0;
  for (std::size_t k = 0; k < tracks.size() && k < centers_W.size(); ++k) {
    const double dist = (q_W - centers_W[k]).norm();
    if (!(dist <= range_m) || !centers_W[k].allFinite()) continue;
    int at = std::min(count, max_rows);
    while (at > 0 && nearest[at - 1].dist > dist) {
      if (at < max_rows) nearest[at] = nearest[at - 1];
      --at;
    }
    if (at < max_rows) {
      nearest[at] = {dist, k};
      count = std::min(count + 1, max_rows);
    }
  }
  for (int i = 0; i < count; ++i) {
    const Eigen::Vector3d& o = centers_W[nearest[i].k];
    Eigen::Vector3d u = q_W - o;
    // q on the center (no side to keep): away from it towards the robot, else up.
    if (u.norm() < 1e-6) u = p_W - o;
    if (u.norm() < 1e-6) u = Eigen::Vector3d::UnitZ();
    u.normalize();
    // The box's extent along u (its support function): the plane touches the box, not the
    // sphere around it, so a long object (a car) beside the plan pushes it away by its half
    // width, not its half length.
    const Eigen::Vector3d& h = tracks[nearest[i].k].box.half_size;
    const double r = u.cwiseAbs().dot(h) + clearance_m;
    // u . p >= u . o + r, as n' p <= d.
    rows.push_back({-u, -(u.dot(o) + r)});
  }
}

Eigen::Vector3d LookDirection(const Eigen::Vector3d& path_dir_W, const Eigen::Vector3d& p_W,
                              const std::vector<TrackedObstacle>& tracks, double t_s, double weight, double range_m,
                              double after_s, double max_unseen_s) {
  const Eigen::Vector2d h = path_dir_W.head<2>();
  if (!(h.norm() > 0.0) || !h.allFinite()) return path_dir_W;
  const Eigen::Vector2d fwd = h.normalized();
  double nearest = std::numeric_limits<double>::infinity();
  Eigen::Vector2d toward = Eigen::Vector2d::Zero();
  for (const TrackedObstacle& tr : tracks) {
    const double unseen = t_s - tr.last_seen_s;
    if (!(unseen >= after_s && unseen <= max_unseen_s)) continue;
    const Eigen::Vector2d d = (tr.box.center_W - p_W).head<2>();
    const double dist = d.norm();
    if (!(dist > 0.0 && dist <= range_m && d.dot(fwd) > 0.0) || dist >= nearest) continue;
    nearest = dist;
    toward = d / dist;
  }
  if (!(nearest < std::numeric_limits<double>::infinity()) || weight == 0.0) return path_dir_W;
  const Eigen::Vector2d dir = fwd + weight * toward;
  if (!(dir.norm() > 1e-9)) return path_dir_W;
  const Eigen::Vector2d u = dir.normalized();
  return Eigen::Vector3d(u.x(), u.y(), 0.0);
}

Navigator::Navigator(const NavigatorOptions& options) : options_(options) {
  options_.Validate().ThrowIfError("NavigatorOptions");
  if (options_.planner == Planner::kDynIpc) detector_ = std::make_unique<detect::MovingPointDetector>(options_.detector);
  tracker_ = std::make_unique<track::Tracker>(options_.tracker);
  view_.fov = detect::SensorFieldOfView(options_.detector);  // the sensor's view, as its detector preset describes it
  map_ = std::make_unique<map::OccupancyMap>(options_.map);
  astar_ = std::make_unique<plan::AStar>(*map_, options_.search);
  corridor_builder_ = std::make_unique<plan::CorridorBuilder>(options_.corridor);
  mpc_ = std::make_unique<control::Mpc>(options_.mpc);
  flatness_options_.mass_kg = options_.mass_kg;
  const int n = options_.mpc.horizon_steps;
  mpc_input_.reference_W.resize(n);
  mpc_input_.corridor.resize(n);
  mpc_input_.obstacles_W.resize(n);
  for (auto& c : mpc_input_.corridor) c.reserve(64);
  for (auto& o : mpc_input_.obstacles_W) o.reserve(16);
  avoid_rows_.resize(n);
  for (auto& r : avoid_rows_) r.reserve(static_cast<std::size_t>(options_.avoid_max_rows_per_step));
}

Navigator::~Navigator() = default;

void Navigator::SetGoal(const Eigen::Vector3d& goal_W) {
  if (!goal_W.allFinite()) return;
  goal_changed_ = !has_goal_ || (goal_W - goal_W_).norm() > 1e-9;
  goal_W_ = goal_W;
  has_goal_ = true;
}

Status Navigator::OnOdometry(const Odometry& odom) {
  if (!std::isfinite(odom.t_s) || !odom.T_WB.AllFinite() || !odom.v_WB_W.allFinite()) {
    return Status::Invalid("odometry: non-finite time, pose or velocity");
  }
  if (Status s = CheckUnitRotation(odom.T_WB, "odometry: the pose"); !s.ok()) return s;
  if (has_odom_ && odom.t_s < odom_.t_s) {
    return Status::Invalid("odometry: time went backwards (" + FormatFieldValue(odom.t_s) + " < " + FormatFieldValue(odom_.t_s) + ")");
  }
  odom_ = odom;
  has_odom_ = true;
  return map_->SetRobotPosition(odom.T_WB.p);
}

Status Navigator::OnFrame(const PointCloud& cloud, const Pose& T_WS, const std::vector<std::uint8_t>* truth_dynamic,
                          const std::vector<TrackedObstacle>* truth_tracks) {
  const auto refuse = [&](Status s) {
    ++stats_.refused_frames;
    stats_.last_error = s.message();
    return s;
  };
  if (!has_odom_) return refuse(Status::Invalid("frame before the first odometry"));
  if (!T_WS.AllFinite()) return refuse(Status::Invalid("frame: non-finite sensor pose"));
  if (Status s = CheckUnitRotation(T_WS, "frame: the sensor pose"); !s.ok()) return refuse(s);
  const bool oracle = TakesTruthTracks(options_.planner);
  const bool truth_labels = TakesTruthLabels(options_.planner);
  const bool own_tracks = options_.planner == Planner::kDynIpc || options_.planner == Planner::kDynIpcTruthLabels;
  if (truth_labels) {
    const char* name = ToString(options_.planner);
    if (truth_dynamic == nullptr) {
      return refuse(Status::Invalid(std::string(name) + " needs per-point truth labels with every frame; none given"));
    }
    if (truth_dynamic->size() != cloud.size()) {
      return refuse(Status::Invalid(std::string(name) + " needs a truth label per point: got " +
                                    std::to_string(truth_dynamic->size()) + " for " + std::to_string(cloud.size()) +
                                    " points"));
    }
    if (oracle && truth_tracks == nullptr) {
      return refuse(Status::Invalid("dynipc-oracle needs the true object states with every frame; none given"));
    }
  }
  frame_times_ = StageTimes{};
  const double t = cloud.stamp_s;

  // Perception: labels per point.
  SteadyTimer timer;
  labels_.assign(cloud.size(), PointLabel::kStatic);
  if (options_.planner == Planner::kDynIpc) {
    const Status s = detector_->Detect(t, T_WS, cloud.points, frame_labels_);
    if (!s.ok()) return refuse(s);
    labels_ = frame_labels_.final_labels(options_.detector.frame_out);
  } else if (truth_labels) {
    for (std::size_t i = 0; i < cloud.size(); ++i) labels_[i] = (*truth_dynamic)[i] ? PointLabel::kDynamic : PointLabel::kStatic;
  }
  frame_times_.detect_ms = timer.ElapsedMs();

  static_W_.clear();
  dynamic_W_.clear();
  const Eigen::Matrix3f R = T_WS.R().cast<float>();
  const Eigen::Vector3f p = T_WS.p.cast<float>();
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    const Point& q = cloud.points[i];
    if (!std::isfinite(q.x) || !std::isfinite(q.y) || !std::isfinite(q.z)) continue;
    const Eigen::Vector3f w = R * q.xyz() + p;
    (labels_[i] == PointLabel::kDynamic ? dynamic_W_ : static_W_).push_back(w);
  }

  // Tracking and prediction.
  timer.Restart();
  if (own_tracks) {
    view_.T_WS = T_WS;
    view_.static_points_W = &static_W_;  // the occluders of objects coming out from behind them
    const Status s = tracker_->Update(t, dynamic_W_, &T_WS.p, &view_);
    if (!s.ok()) return refuse(s);
    tracks_ = tracker_->ConfirmedTracks();
  } else if (oracle) {
    tracks_ = *truth_tracks;
  } else {
    tracks_.clear();
  }
  frame_times_.track_ms = timer.ElapsedMs();

  // Map: static layer from static points; dynamic layer from the predictions.
  timer.Restart();
  Status s = map_->InsertStaticPoints(T_WS.p, static_W_);
  if (s.ok() && options_.planner != Planner::kIpc) s = map_->UpdateDynamic(tracks_, t);
  frame_times_.map_ms = timer.ElapsedMs();
  if (!s.ok()) return refuse(s);
  ++stats_.frames;

  timer.Restart();
  FrontEnd(t);
  frame_times_.astar_ms = timer.ElapsedMs();
  return Status::Ok();
}

void Navigator::FrontEnd(double t_s) {
  if (!has_goal_ || !has_odom_) return;
  const Eigen::Vector3d p = odom_.T_WB.p;
  const map::UnknownIs unknown = options_.search.unknown();
  bool need = path_.empty() || goal_changed_;
  if (!need) {
    const plan::PathProjection proj = plan::ProjectOntoPath(path_, p);
    need = !plan::CheckPath(*map_, path_, proj.s_m, unknown).free;
    // The local goal was on the window border: replan when the robot is within a quarter
    // window of it.
    need = need || (search_.goal_projected && (path_.back() - p).norm() < 0.25 * options_.map.window_size_m.minCoeff());
  }
  if (!need && options_.replan_period_s > 0.0 && t_s - last_replan_s_ >= options_.replan_period_s) need = true;
  // After a failed search, retry at most every retry_period_s (an exhausted window costs the
  // whole window) unless the goal changed.
  if (need && path_.empty() && !goal_changed_ && search_.status != plan::SearchStatus::kFound &&
      t_s - last_replan_s_ < options_.retry_period_s) {
    need = false;
  }
  if (!need) return;
  goal_changed_ = false;
  last_replan_s_ = t_s;
  ++stats_.replans;
  Eigen::Vector3d start = SearchStart(p, unknown);
  astar_->Search(start, goal_W_, search_);
  const bool start_failed = search_.start_snapped || search_.status == plan::SearchStatus::kStartBlocked ||
                            search_.status == plan::SearchStatus::kInvalidInput;
  if (start != p && start_failed) {
    // The search moved the led point or could not start there: from the vehicle after all. (No
    // path or an exhausted budget from the led point would mostly repeat from p, at the price of
    // a whole window's search.) SearchStart's checks make this a guard: no test reaches it.
    start = p;
    astar_->Search(start, goal_W_, search_);
  }
  if (search_.status != plan::SearchStatus::kFound) {
    ++stats_.astar_failures;
    path_.clear();  // no safe path: the back end holds position
    return;
  }
  plan::PrunePath(*map_, search_.path, unknown, pruned_, astar_->clearance());
  if (start != p) pruned_.insert(pruned_.begin(), p);  // the path still begins at the vehicle
  path_.swap(pruned_);
}

Eigen::Vector3d Navigator::SearchStart(const Eigen::Vector3d& p_W, map::UnknownIs unknown) const {
  // Where the velocity takes the vehicle in the lead time, or in half or a quarter of it when
  // that segment is blocked; the position itself when all three are, when the vehicle is nearly
  // still, when the goal is no farther than the lead (the path would pass it and come back), or
  // when a track's center is near. The point's cell must be one the search takes as it is (in
  // the window, its center in the flight box).
  const double lead_s = options_.front_end_lead_s;
  // ipc has no tracks to tell where the turn must start at once, so it keeps IPC's front end.
  if (!(lead_s > 0.0) || !odom_.v_WB_W.allFinite() || options_.planner == Planner::kIpc) return p_W;
  // Near a moving object the turn away from it must start at once.
  for (const TrackedObstacle& tr : tracks_) {
    if ((tr.box.center_W - p_W).norm() < options_.front_end_lead_track_range_m) return p_W;
  }
  const double to_goal = (goal_W_ - p_W).norm();
  const plan::SearchOptions& so = options_.search;
  for (const double f : {1.0, 0.5, 0.25}) {
    const Eigen::Vector3d q = p_W + odom_.v_WB_W * (lead_s * f);
    const double lead_m = (q - p_W).norm();
    if (lead_m < options_.map.resolution_m) break;
    if (to_goal <= lead_m + options_.goal_tolerance_m) continue;
    const map::OccupancyMap::Cell c = map_->CellOf(q);
    const Eigen::Vector3d center = map_->CellCenter(c);
    const bool in_box = (center.array() >= so.bounds_min_m.array()).all() && (center.array() <= so.bounds_max_m.array()).all();
    if (in_box && map_->InWindow(c) && !map_->Blocked(q, unknown) && map_->LineOfSight(p_W, q, unknown)) return q;
  }
  return p_W;
}

RateThrustCommand Navigator::Hover(double t_s) const {
  RateThrustCommand c;
  c.t_s = t_s;
  c.thrust_n = std::min(options_.mass_kg * kGravityMps2, options_.max_thrust_n);
  return c;
}

RateThrustCommand Navigator::Flatness(double t_s, const Eigen::Vector3d& a_W, const Eigen::Vector3d& j_W, double yaw,
                                      double yaw_rate) {
  control::FlatInput in;
  in.a_W = a_W;
  in.j_W = j_W;
  in.v_W = odom_.v_WB_W;
  in.yaw_rad = yaw;
  in.yaw_rate_radps = yaw_rate;
  const control::FlatOutput out = control::Flatness(in, odom_.T_WB.q, flatness_options_);
  RateThrustCommand c = control::ToRateThrustCommand(out, t_s);
  // The autopilot is in rate mode: the flat rates are feedforward, and the attitude error to
  // the flat attitude is fed back (w -= k * rotation vector of R_des^T R), or the attitude
  // would drift away from the one the MPC's acceleration needs.
  const Eigen::AngleAxisd err(out.q_WB.conjugate() * odom_.T_WB.q);
  c.w_cmd_B -= options_.attitude_gain_per_s * err.angle() * err.axis();
  c.thrust_n = std::clamp(c.thrust_n, 0.0, options_.max_thrust_n);
  for (int k = 0; k < 3; ++k) c.w_cmd_B[k] = std::clamp(c.w_cmd_B[k], -options_.max_body_rate_radps, options_.max_body_rate_radps);
  if (!c.AllFinite()) return Hover(t_s);
  return c;
}

RateThrustCommand Navigator::Tick(double t_s) {
  tick_times_ = StageTimes{};
  ++stats_.ticks;
  if (!has_odom_ || !std::isfinite(t_s)) {
    ++stats_.holds;
    return Hover(std::isfinite(t_s) ? t_s : 0.0);
  }
  const Eigen::Vector3d p = odom_.T_WB.p;
  const int n = options_.mpc.horizon_steps;
  const double dt = options_.mpc.step_s;

  // Reference: along the path; at the goal (or with no path) the current position or goal.
  SteadyTimer timer;
  const bool at_goal = has_goal_ && (goal_W_ - p).norm() <= options_.goal_tolerance_m;
  if (at_goal) {
    reference_.assign(n, goal_W_);
  } else if (path_.empty()) {
    reference_.assign(n, p);
  } else {
    // Reference point n is where the robot should be at t + n dt; with lead 0 the first is the
    // robot's own projection (spec 40), with lead k the points start k steps ahead.
    plan::SampleReference(path_, p, options_.reference_speed_mps, dt, n + options_.reference_lead_steps, reference_);
    reference_.erase(reference_.begin(), reference_.begin() + options_.reference_lead_steps);
  }
  // Corridor from static points, around the path (or the robot alone).
  if (path_.empty() || at_goal) {
    here_.assign({p, reference_.back()});
    corridor_builder_->BuildAlongPath(*map_, here_, p, corridor_);
  } else {
    corridor_builder_->BuildAlongPath(*map_, path_, p, corridor_);
  }
  corridor_.AssignSteps(reference_, step_polytope_);
  tick_times_.corridor_ms = timer.ElapsedMs();

  // MPC input.
  mpc_input_.t_s = t_s;
  mpc_input_.p_W = p;
  mpc_input_.v_W = odom_.v_WB_W;
  mpc_input_.a_W = last_a_cmd_W_;
  bool all_first = true;  // every step is in the robot's polytope
  for (int k = 0; k < n; ++k) {
    mpc_input_.reference_W[k] = reference_[k];
    const int polytope = std::min(step_polytope_[k], corridor_.count - 1);
    all_first = all_first && polytope <= 0;
    SetCorridorRows(corridor_.count > 0 ? &corridor_.polytopes[polytope] : nullptr, mpc_input_.corridor[k]);
    auto& obs = mpc_input_.obstacles_W[k];
    obs.clear();
    avoid_rows_[k].clear();
    if (options_.planner != Planner::kIpc) {
      const double tk = t_s + (k + 1) * dt;
      for (const TrackedObstacle& tr : tracks_) obs.push_back(tr.prediction.Position(tk));
      if ((k + 1) * dt <= options_.avoid_horizon_s + 1e-9) {
        const Eigen::Vector3d q = mpc_->has_plan() ? mpc_->PlanAt(tk).p_W : p;
        AvoidanceRows(q, p, tracks_, obs, options_.avoid_range_m, options_.avoid_clearance_m,
                      options_.avoid_max_rows_per_step, avoid_rows_[k]);
      }
    }
  }
  // The avoidance rows, nearest steps first, as far as the MPC's preallocated rows allow.
  int free_rows = options_.mpc.max_corridor_rows;
  for (const auto& c : mpc_input_.corridor) free_rows -= static_cast<int>(c.size());
  for (int k = 0; k < n; ++k) {
    auto& rows = avoid_rows_[k];
    rows.resize(static_cast<std::size_t>(std::clamp(free_rows, 0, static_cast<int>(rows.size()))));
    free_rows -= static_cast<int>(rows.size());
    mpc_input_.corridor[k].insert(mpc_input_.corridor[k].end(), rows.begin(), rows.end());
  }
  mpc_result_ = mpc_->Solve(mpc_input_);
  tick_times_.mpc_ms = mpc_result_.total_us / 1000.0;
  tick_times_.qp_ms = mpc_result_.qp_solve_us / 1000.0;
  bool any_avoid = false;
  for (const auto& r : avoid_rows_) any_avoid = any_avoid || !r.empty();
  if (any_avoid && mpc_result_.status != control::MpcStatus::kOptimal && mpc_result_.input.ok()) {
    // The avoidance rows contradict the corridor (or the dynamics): the static corridor comes
    // first, so solve without them (the obstacle cost of eq. 4 remains).
    for (int k = 0; k < n; ++k) {
      auto& rows = mpc_input_.corridor[k];  // the avoidance rows are its last ones
      rows.resize(rows.size() - avoid_rows_[k].size());
    }
    mpc_result_ = mpc_->Solve(mpc_input_);
    tick_times_.mpc_ms += mpc_result_.total_us / 1000.0;
    tick_times_.qp_ms += mpc_result_.qp_solve_us / 1000.0;
  }
  if (mpc_result_.status != control::MpcStatus::kOptimal && corridor_.count > 0 && options_.corridor_retry &&
      mpc_result_.input.ok()) {
    // The corridor rows contradict each other or the dynamics (typically where the reference
    // passes from polytope 1 to 2 faster than the vehicle can follow, or where the robot is on
    // its polytope's border moving out). Rather than replaying the last plan open loop, keep
    // what of the corridor the vehicle can keep: the robot's own polytope on every step, then
    // on the first corridor_retry_short_steps steps only; last, track this tick's reference,
    // which A* keeps d_rad clear of the static map, with the dynamic-obstacle cost and the
    // limits alone. With corridor_retry_stoppable the robot's polytope has each half-space
    // the robot cannot stop before moved out to where it can.
    const plan::Polytope& own = corridor_.polytopes[0];
    bool moved = false;
    if (!options_.corridor_retry_narrow) {
      own_rows_.clear();  // only the drop level follows
    } else if (options_.corridor_retry_stoppable) {
      const control::MpcOptions& m = options_.mpc;
      const double max_acc =
          std::min({m.max_acceleration_xy_mps2, m.max_acceleration_up_mps2, m.max_acceleration_down_mps2});
      moved = StoppableRows(own, p, odom_.v_WB_W, last_a_cmd_W_, max_acc, m.max_jerk_mps3, kStopMarginM, own_rows_);
    } else {
      SetCorridorRows(&own, own_rows_);
    }
    const auto solve_again = [&](int steps_in_first) {
      for (int k = 0; k < n; ++k) {
        if (k < steps_in_first) {
          mpc_input_.corridor[k] = own_rows_;
        } else {
          mpc_input_.corridor[k].clear();
        }
      }
      mpc_result_ = mpc_->Solve(mpc_input_);
      tick_times_.mpc_ms += mpc_result_.total_us / 1000.0;
      tick_times_.qp_ms += mpc_result_.qp_solve_us / 1000.0;
      return mpc_result_.status == control::MpcStatus::kOptimal;
    };
    // A level that would pose the QP that just failed is skipped: the robot's polytope (none of
    // its half-spaces moved) on every step when every step had it already, and the first steps
    // when they are all of them.
    const int short_steps = options_.corridor_retry_short_steps;
    if (options_.corridor_retry_narrow && (((!all_first || moved) && solve_again(n)) ||
                                           (short_steps > 0 && short_steps < n && solve_again(short_steps)))) {
      ++stats_.corridor_narrowed;
    } else if (solve_again(0)) {
      ++stats_.corridor_drops;
    }
  }
  if (mpc_result_.status != control::MpcStatus::kOptimal) ++stats_.qp_failures;
  if (mpc_result_.status == control::MpcStatus::kHold) ++stats_.holds;

  // Yaw along the path (towards the reference's end), rate limited.
  timer.Restart();
  if (!yaw_init_) {
    yaw_ref_ = odom_.T_WB.Yaw();
    yaw_init_ = true;
  }
  const double tick_dt = last_tick_s_ > -1e8 ? std::clamp(t_s - last_tick_s_, 0.0, 0.1) : 0.0;
  // Below this horizontal distance to the reference's end the yaw is held (YawAlongPath).
  constexpr double kMinYawHorizontalM = 0.3;
  Eigen::Vector3d look = reference_.back() - p;
  // Only a sensor with a bounded horizontal view (a camera) gains by turning: a LiDAR that sees
  // all around keeps the path's direction (measured, docs/system.md).
  if (options_.unseen_look_weight > 0.0 && view_.fov.kind == FieldOfView::Kind::kPinhole &&
      look.head<2>().norm() >= kMinYawHorizontalM) {
    // Unchanged (bit for bit) when no track qualifies, so flights without one fly as before.
    look = LookDirection(look, p, tracks_, t_s, options_.unseen_look_weight, options_.unseen_look_range_m,
                         options_.unseen_look_after_s, options_.tracker.max_coast_s);
  }
  const control::YawReference yaw =
      control::YawAlongPath(look, yaw_ref_, tick_dt, options_.yaw_rate_max_radps, kMinYawHorizontalM);
  yaw_ref_ = yaw.yaw_rad;
  last_tick_s_ = t_s;
  const control::MpcCommand& mc = mpc_result_.command;
  last_a_cmd_W_ = mc.a_W;
  const RateThrustCommand cmd = Flatness(t_s, mc.a_W, mc.j_W, yaw.yaw_rad, yaw.yaw_rate_radps);
  tick_times_.flatness_ms = timer.ElapsedMs();
  return cmd;
}

}  // namespace dynfly::system

#include "dynfly/bench/replay.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <tuple>

#include <nlohmann/json.hpp>

namespace dynfly::bench {
namespace {

int FloorDiv(int a, int b) { return a >= 0 ? a / b : -((-a + b - 1) / b); }

nlohmann::json V(const Eigen::Vector3d& v) {
  // Millimetre precision keeps the file small.
  return {std::round(v.x() * 1000.0) / 1000.0, std::round(v.y() * 1000.0) / 1000.0, std::round(v.z() * 1000.0) / 1000.0};
}

nlohmann::json ShapeJson(const sim::Primitive& p) {
  nlohmann::json j;
  j["type"] = sim::ShapeName(p.shape.type);
  j["center"] = V(p.center_W);
  switch (p.shape.type) {
    case sim::ShapeType::kBox:
      j["size"] = V(p.shape.size);
      j["yaw_rad"] = p.shape.yaw_rad;
      break;
    case sim::ShapeType::kCylinder:
      j["radius"] = p.shape.radius_m;
      j["height"] = p.shape.height_m;
      break;
    case sim::ShapeType::kSphere:
      j["radius"] = p.shape.radius_m;
      break;
  }
  return j;
}

}  // namespace

ReplayWriter::ReplayWriter(const std::string& dir, const sim::Scene& scene, const TrialOptions& options, int max_points)
    : max_points_(max_points) {
  std::filesystem::create_directories(dir);
  path_ = (std::filesystem::path(dir) / "replay.jsonl").string();
  out_.open(path_);
  if (!out_) throw Error(path_ + ": cannot write");
  const sim::WorldDescription world = scene.Instantiate(options.seed);
  nlohmann::json h;
  h["type"] = "header";
  h["format"] = "dynfly-replay";
  h["version"] = 1;
  h["scene"] = scene.name;
  h["planner"] = system::ToString(options.planner);
  h["seed"] = options.seed;
  h["start"] = V(scene.start_W);
  h["goal"] = V(scene.goal_W);
  h["goal_tolerance_m"] = scene.goal_tolerance_m;
  h["bounds_min"] = V(scene.bounds_min_W);
  h["bounds_max"] = V(scene.bounds_max_W);
  h["ground"] = world.ground;
  h["sensor"] = scene.sensor.type;
  nlohmann::json statics = nlohmann::json::array();
  for (const sim::Primitive& p : world.statics) statics.push_back(ShapeJson(p));
  h["statics"] = statics;
  nlohmann::json moving = nlohmann::json::array();
  for (std::size_t i = 0; i < world.moving.size(); ++i) {
    sim::Primitive shape;
    shape.shape = world.moving[i].shape;
    nlohmann::json m = ShapeJson(shape);
    m.erase("center");
    m["id"] = i + 1;
    m["name"] = world.moving[i].name;
    moving.push_back(m);
  }
  h["moving"] = moving;
  out_ << h.dump() << "\n";
}

TrialObserver ReplayWriter::Observer() {
  return [this](const sim::Simulator& sim, const system::Navigator& nav, const sim::SensorFrame* frame,
                const RateThrustCommand* cmd) {
    if (frame != nullptr) WriteFrame(sim, nav, *frame, cmd);
  };
}

void ReplayWriter::WriteFrame(const sim::Simulator& sim, const system::Navigator& nav, const sim::SensorFrame& frame,
                              const RateThrustCommand* cmd) {
  nlohmann::json j;
  j["type"] = "frame";
  j["t"] = sim.time_s();
  j["frame_t"] = frame.cloud.stamp_s;
  const VehicleState& s = sim.state();
  j["p"] = V(s.T_WB.p);
  j["q"] = {s.T_WB.q.w(), s.T_WB.q.x(), s.T_WB.q.y(), s.T_WB.q.z()};
  j["v"] = V(s.v_WB_W);
  // Points: every k-th, in W, with [x, y, z, label (0 unknown, 1 static, 2 dynamic), truth moving].
  const auto& labels = nav.last_labels();
  const std::size_t n = frame.cloud.size();
  const std::size_t step = std::max<std::size_t>(1, (n + static_cast<std::size_t>(max_points_) - 1) / static_cast<std::size_t>(max_points_));
  nlohmann::json pts = nlohmann::json::array();
  for (std::size_t i = 0; i < n; i += step) {
    const Point& q = frame.cloud.points[i];
    if (!std::isfinite(q.x) || !std::isfinite(q.y) || !std::isfinite(q.z)) continue;
    const Eigen::Vector3d w = frame.T_WS * q.xyz().cast<double>();
    nlohmann::json p = V(w);
    p.push_back(i < labels.size() ? static_cast<int>(labels[i]) : 0);
    p.push_back(i < frame.truth.size() && frame.truth[i].moving ? 1 : 0);
    pts.push_back(p);
  }
  j["points"] = pts;
  // True moving objects now.
  nlohmann::json objs = nlohmann::json::array();
  for (std::size_t i = 0; i < sim.world().description().moving.size(); ++i) {
    const sim::MovingObjectState& m = sim.world().moving_states()[i];
    if (!m.exists) continue;
    objs.push_back({{"id", i + 1}, {"center", V(m.primitive.center_W)}, {"v", V(m.v_W)}});
  }
  j["objects"] = objs;
  // Tracks and their predictions over the MPC horizon.
  const double horizon = nav.options().mpc.horizon_steps * nav.options().mpc.step_s;
  nlohmann::json tracks = nlohmann::json::array();
  for (const TrackedObstacle& t : nav.tracks()) {
    nlohmann::json pred = nlohmann::json::array();
    for (double h = 0.0; h <= horizon + 1e-9; h += 0.1) pred.push_back(V(t.prediction.Position(frame.cloud.stamp_s + h)));
    tracks.push_back({{"id", t.id}, {"center", V(t.box.center_W)}, {"half_size", V(t.box.half_size)}, {"v", V(t.v_W)},
                      {"motion", static_cast<int>(t.motion)}, {"prediction", pred}});
  }
  j["tracks"] = tracks;
  nlohmann::json path = nlohmann::json::array();
  for (const Eigen::Vector3d& p : nav.path()) path.push_back(V(p));
  j["path"] = path;
  nlohmann::json corridor = nlohmann::json::array();
  for (int k = 0; k < nav.corridor().count; ++k) {
    nlohmann::json planes = nlohmann::json::array();
    for (const plan::HalfSpace& h : nav.corridor().polytopes[k].planes) {
      planes.push_back({h.n.x(), h.n.y(), h.n.z(), h.d});
    }
    corridor.push_back(planes);
  }
  j["corridor"] = corridor;
  // The dynamic layer, coarsened to blocks of kDynBlock cells per axis (a block is listed when
  // any of its cells is swept), at most kMaxDynBlocks of them, nearest to the vehicle first.
  nav.map().DynamicCells(dyn_cells_);
  const double res = nav.map().options().resolution_m;
  dyn_blocks_.clear();
  for (const map::OccupancyMap::Cell& c : dyn_cells_) {
    dyn_blocks_.emplace_back(FloorDiv(c.x(), kDynBlock), FloorDiv(c.y(), kDynBlock), FloorDiv(c.z(), kDynBlock));
  }
  std::sort(dyn_blocks_.begin(), dyn_blocks_.end(),
            [](const Eigen::Vector3i& a, const Eigen::Vector3i& b) { return std::tie(a.x(), a.y(), a.z()) < std::tie(b.x(), b.y(), b.z()); });
  dyn_blocks_.erase(std::unique(dyn_blocks_.begin(), dyn_blocks_.end()), dyn_blocks_.end());
  const double block_m = res * kDynBlock;
  if (dyn_blocks_.size() > kMaxDynBlocks) {
    const Eigen::Vector3d p = s.T_WB.p / block_m;
    std::nth_element(dyn_blocks_.begin(), dyn_blocks_.begin() + kMaxDynBlocks, dyn_blocks_.end(),
                     [&](const Eigen::Vector3i& a, const Eigen::Vector3i& b) {
                       return (a.cast<double>() - p).squaredNorm() < (b.cast<double>() - p).squaredNorm();
                     });
    dyn_blocks_.resize(kMaxDynBlocks);
  }
  nlohmann::json cells = nlohmann::json::array();
  for (const Eigen::Vector3i& b : dyn_blocks_) cells.push_back({b.x(), b.y(), b.z()});
  j["dyn"] = {{"res", block_m}, {"cells", cells}, {"swept_cells", dyn_cells_.size()}};
  const system::StageTimes& ft = nav.frame_times();
  j["ms"] = {{"detect", ft.detect_ms}, {"track", ft.track_ms}, {"map", ft.map_ms}, {"astar", ft.astar_ms}};
  if (cmd != nullptr) {  // a tick followed the frame (not so for a trial's final frame)
    nlohmann::json mpc = nlohmann::json::array();
    for (const TrajectorySample& p : nav.mpc_plan()) mpc.push_back(V(p.p_W));
    j["mpc"] = mpc;
    j["mpc_status"] = control::ToString(nav.mpc_result().status);
    j["cmd"] = {{"thrust_n", cmd->thrust_n}, {"rates", V(cmd->w_cmd_B)}};
    const system::StageTimes& tt = nav.tick_times();
    j["ms"].update({{"corridor", tt.corridor_ms}, {"qp", tt.qp_ms}, {"mpc", tt.mpc_ms}, {"flatness", tt.flatness_ms}});
  }
  out_ << j.dump() << "\n";
  ++records_;
}

void ReplayWriter::Finish(const TrialResult& r) {
  nlohmann::json j;
  j["type"] = "end";
  j["success"] = r.success;
  j["outcome"] = sim::OutcomeName(r.outcome);
  j["reason"] = r.reason;
  j["t"] = r.t_flight_s;
  j["end_p"] = V(r.end_p_W);
  out_ << j.dump() << "\n";
  out_.flush();
  if (!out_) throw Error(path_ + ": write failed");
}

}  // namespace dynfly::bench

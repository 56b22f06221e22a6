#include "dynfly/sim/recording.hpp"

#include <nlohmann/json.hpp>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <memory>

#include "dynfly/core/time.hpp"
#include "dynfly/io/sequence.hpp"

namespace dynfly::sim {
namespace {

namespace fs = std::filesystem;

struct FileCloser {
  void operator()(std::FILE* f) const { std::fclose(f); }
};
using File = std::unique_ptr<std::FILE, FileCloser>;

File Open(const fs::path& path, const char* mode) {
  File f(std::fopen(path.c_str(), mode));
  if (!f) throw Error("cannot write " + path.string() + ": " + std::strerror(errno));
  return f;
}

}  // namespace

Status RecordOptions::Validate() const {
  if (out_dir.empty()) return Status::Invalid("out_dir must not be empty");
  if (!flown.empty() && speed_mps > 0.0)
    return Status::Invalid("speed_mps applies to the straight line, not to a flown path");
  if (!flown.empty() && !(flown.back().t_s > 0.0)) {
    return Status::Invalid("the flown path must end after t = 0, its last sample is at " +
                           FormatFieldValue(flown.back().t_s) + " s");
  }
  return check::First({check::NonNegative("duration_s", duration_s), check::NonNegative("speed_mps", speed_mps)});
}

RecordSummary Record(const Scene& scene, const RecordOptions& options) {
  options.Validate().ThrowIfError("record");
  const SteadyTimer total_timer;
  const double speed = options.speed_mps > 0.0 ? options.speed_mps : scene.reference_speed_mps;
  const double length = (scene.goal_W - scene.start_W).norm();
  const bool flown = !options.flown.empty();
  const double flight_s = flown ? options.flown.back().t_s : length / speed;
  const double duration = options.duration_s > 0.0 ? options.duration_s : std::min(flight_s, scene.time_limit_s);

  // Built (and its samples checked) before anything is written.
  const auto trajectory =
      flown ? SampledTrajectory(options.flown) : StraightLineTrajectory(scene.start_W, scene.goal_W, speed);

  const fs::path dir(options.out_dir);
  std::error_code ec;
  fs::create_directories(dir / "velodyne", ec);
  fs::create_directories(dir / "labels", ec);
  if (ec) throw Error("cannot create " + dir.string() + ": " + ec.message());

  Simulator sim(scene, options.seed);
  OdometrySource odometry(scene.odometry, Scene::StreamSeed(options.seed, 3));

  File poses = Open(dir / "poses.txt", "w");
  File poses_true = Open(dir / "poses_true.txt", "w");
  File times = Open(dir / "times.txt", "w");
  File objects = Open(dir / "objects.csv", "w");
  std::fprintf(objects.get(), "frame,t_s,id,name,shape,exists,x,y,z,vx,vy,vz,half_x,half_y,half_z\n");

  RecordSummary summary;
  SimulatorEvents events;
  std::vector<std::uint32_t> labels;
  // Advance one frame period at a time so that files are written as frames complete and memory
  // stays bounded by one frame.
  const double step = 1.0 / scene.sensor.rate_hz;
  for (double t = 0.0; t < duration + 1e-9 && summary.frames < 100'000'000;) {
    t = std::min(t + step, duration);
    const SteadyTimer sim_timer;
    sim.AdvanceKinematicTo(t, trajectory, events);
    summary.sim_wall_s += sim_timer.ElapsedS();
    for (const SensorFrame& f : events.frames) {
      const std::uint64_t i = f.index;
      io::WritePoints(dir / "velodyne" / io::FrameFileName(i, ".bin"), f.cloud.points);
      labels.resize(f.truth.size());
      for (std::size_t k = 0; k < f.truth.size(); ++k) {
        labels[k] = KittiLabelWord(f.truth[k]);
        summary.moving_points += f.truth[k].moving ? 1 : 0;
      }
      io::WriteLabels(dir / "labels" / io::FrameFileName(i, ".label"), labels);
      // The odometry pose at the frame time, as the robot would pair it by timestamp.
      VehicleState truth = trajectory(f.cloud.stamp_s);
      const Odometry odo = odometry.Corrupt(truth);
      std::fputs(io::PoseLine(odo.T_WB * sim.sensor().T_BS()).c_str(), poses.get());
      std::fputs(io::PoseLine(f.T_WS).c_str(), poses_true.get());
      std::fprintf(times.get(), "%.9f\n", f.cloud.stamp_s);
      // Objects at the frame stamp (the world is at a later time now).
      const auto& desc = sim.world().description();
      for (std::size_t m = 0; m < desc.moving.size(); ++m) {
        const MovingObject& obj = desc.moving[m];
        const MovingObjectState st = sim.world().MovingStateAt(m, f.cloud.stamp_s);
        const Eigen::Vector3d& p = st.primitive.center_W;
        const Eigen::Vector3d h = obj.shape.HalfExtent();
        std::fprintf(objects.get(), "%llu,%.6f,%u,%s,%s,%d,%.6f,%.6f,%.6f,%.6f,%.6f,%.6f,%.4f,%.4f,%.4f\n",
                     static_cast<unsigned long long>(i), f.cloud.stamp_s, sim.world().MovingId(m), obj.name.c_str(),
                     ShapeName(obj.shape.type), st.exists ? 1 : 0, p.x(), p.y(), p.z(), st.v_W.x(), st.v_W.y(),
                     st.v_W.z(), h.x(), h.y(), h.z());
      }
      ++summary.frames;
      summary.points += f.cloud.points.size();
      summary.rays += f.rays_cast;
    }
    events.clear();
    if (t >= duration) break;
  }
  summary.sim_duration_s = duration;
  summary.status = sim.status();

  {
    File calib = Open(dir / "calib.txt", "w");
    std::fprintf(calib.get(), "Tr: 1 0 0 0 0 1 0 0 0 0 1 0\nT_BS: %s", io::PoseLine(sim.sensor().T_BS()).c_str());
  }
  nlohmann::ordered_json meta;
  meta["format"] = "dynfly-sequence-1";
  meta["scene"] = scene.name;
  meta["scene_source"] = scene.source;
  meta["seed"] = options.seed;
  meta["path"] = flown ? "flown" : "straight";
  if (flown) meta["flown_by"] = options.flown_by;
  if (!flown) meta["speed_mps"] = speed;
  meta["duration_s"] = duration;
  meta["sensor"] = scene.sensor.type;
  meta["sensor_rate_hz"] = scene.sensor.rate_hz;
  // The sensor's range and view, from which eval-detect fits its preset (docs/recording.md).
  meta["sensor_range_m"] = {scene.sensor.min_range_m, scene.sensor.max_range_m};
  if (scene.sensor.Type() == SensorType::kDepthCamera) {
    meta["sensor_fov_deg"] = {scene.sensor.hfov_deg, scene.sensor.vfov_deg};
  } else {
    meta["sensor_elevation_deg"] = {scene.sensor.elevation_min_deg, scene.sensor.elevation_max_deg};
  }
  meta["rays_per_frame"] = scene.sensor.RaysPerFrame();
  meta["frames"] = summary.frames;
  meta["points"] = summary.points;
  meta["moving_points"] = summary.moving_points;
  meta["moving_objects"] = sim.world().description().moving.size();
  meta["static_objects"] = sim.world().description().statics.size();
  meta["path_outcome"] = OutcomeName(summary.status.outcome);
  meta["path_reason"] = summary.status.reason;
  std::ofstream(dir / "sequence.json") << meta.dump(2) << "\n";
  summary.wall_s = total_timer.ElapsedS();
  return summary;
}

}  // namespace dynfly::sim

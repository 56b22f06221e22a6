// Speed of the moving-point detector (Release, one core). Run: build/bench/detect_benchmarks
// Target (issue 3): at most 0.5 us per point with the Mid-360 preset; the counters give
// s_per_point, s_per_frame and the detector's memory.
//
// Frames are cast once by the simulator's sensors (vehicle flying along x at 2 m/s through
// the scene, world moving), then replayed: the detector sees the same stream each replay.
// Only the steady state is timed: each replay first fills the depth-image ring (the preset's
// max_depth_images x depth_image_dur_s plus the buffer delay, untimed), then times 3 s of
// frames against a full ring. (Timing the filling too, as before 2026-12-21, averaged in
// frames tested against fewer images and understated the Mid-360's cost by a third.)
#include <benchmark/benchmark.h>

#include <algorithm>

#include "dynfly/detect/detector.hpp"
#include "dynfly/sim/scene.hpp"
#include "dynfly/sim/sensors.hpp"
#include "dynfly/sim/world.hpp"

namespace dynfly::detect {
namespace {

struct Frame {
  double stamp_s;
  Pose T_WS;
  std::vector<Point> points;
};

std::vector<Frame> CastFrames(const char* scene_name, double seconds) {
  sim::Scene scene = sim::LoadScene(scene_name);
  sim::World world(scene.Instantiate(1));
  sim::Sensor sensor(scene.sensor, 1);
  std::vector<Frame> frames;
  const double speed_mps = 2.0;
  while (frames.empty() || frames.back().stamp_s < seconds) {
    bool done = false;
    while (!done) {
      const double t = sensor.NextBatchTimeS();
      const Pose T_WB = Pose::FromXyzRpy(scene.start_W + Eigen::Vector3d(speed_mps * t, 0, 0), 0, 0, 0);
      world.SetTime(t, T_WB.p);
      done = sensor.CastNextBatch(T_WB, world);
    }
    sim::SensorFrame f = sensor.TakeFrame();
    frames.push_back({f.cloud.stamp_s, f.T_WS, std::move(f.cloud.points)});
  }
  return frames;
}

void DetectStream(benchmark::State& state, const char* scene_name, const char* preset) {
  const DetectorOptions options = DetectorOptions::Preset(preset);
  const double warm_s = options.max_depth_images * options.depth_image_dur_s + options.buffer_delay_s;
  const std::vector<Frame> frames = CastFrames(scene_name, warm_s + 3.0);
  const auto first_timed = static_cast<std::size_t>(
      std::find_if(frames.begin(), frames.end(), [&](const Frame& f) { return f.stamp_s > warm_s; }) - frames.begin());
  std::size_t points = 0;
  std::size_t memory = 0;
  FrameLabels labels;
  for (auto _ : state) {
    state.PauseTiming();
    MovingPointDetector detector(options);
    for (std::size_t k = 0; k < first_timed; ++k) {
      detector.Detect(frames[k].stamp_s, frames[k].T_WS, frames[k].points, labels).ThrowIfError("benchmark");
    }
    state.ResumeTiming();
    for (std::size_t k = first_timed; k < frames.size(); ++k) {
      const Frame& f = frames[k];
      detector.Detect(f.stamp_s, f.T_WS, f.points, labels).ThrowIfError("benchmark");
      points += f.points.size();
    }
    benchmark::DoNotOptimize(labels.frame_out.data());
    memory = detector.MemoryBytes();
  }
  // Seconds per point and per frame, printed with SI prefixes (n, u, m).
  state.counters["s_per_point"] =
      benchmark::Counter(static_cast<double>(points), benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
  const auto timed_frames = static_cast<double>(state.iterations() * (frames.size() - first_timed));
  state.counters["s_per_frame"] =
      benchmark::Counter(timed_frames, benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
  state.counters["memory_mb"] = static_cast<double>(memory) / 1e6;
  state.counters["points_per_frame"] = static_cast<double>(points) / timed_frames;
}
BENCHMARK_CAPTURE(DetectStream, paper_scene2_depth_camera, "paper_scene2", "depth_camera")->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(DetectStream, forest_dynamic_mid360, "forest_dynamic", "mid360")->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace dynfly::detect

BENCHMARK_MAIN();

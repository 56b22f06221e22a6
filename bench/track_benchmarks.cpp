// Speed of the tracker (Release, one core). Run: build/bench/track_benchmarks
// Target (issue 4): one frame of 10 objects of 200 points each in at most 0.2 ms. The third
// argument: static points given with the view (the occluder test; 19,200 = a 160 x 120 frame).
#include <benchmark/benchmark.h>

#include <cmath>
#include <random>

#include "dynfly/track/tracker.hpp"

namespace dynfly::track {
namespace {

void TrackerFrame(benchmark::State& state) {
  const int objects = static_cast<int>(state.range(0));
  const int per_object = static_cast<int>(state.range(1));
  std::mt19937_64 rng(1);
  std::normal_distribution<double> blob(0.0, 0.12);
  std::uniform_real_distribution<double> pos(-8.0, 8.0), vel(-4.0, 4.0);
  std::vector<Eigen::Vector3d> start(objects), v(objects);
  for (int k = 0; k < objects; ++k) {
    start[k] = Eigen::Vector3d(pos(rng), pos(rng), 1.5);
    v[k] = Eigen::Vector3d(vel(rng), vel(rng), 0.0);
  }
  // 64 frames at 30 Hz, replayed: the tracker sees time advance and objects move.
  std::vector<std::vector<Eigen::Vector3f>> frames(64);
  for (int f = 0; f < 64; ++f) {
    for (int k = 0; k < objects; ++k) {
      const Eigen::Vector3d c = start[k] + v[k] * (f / 30.0);
      for (int i = 0; i < per_object; ++i) {
        frames[f].push_back((c + Eigen::Vector3d(blob(rng), blob(rng), blob(rng))).cast<float>());
      }
    }
  }
  // Static points over the camera's view at 2-12 m: the frame's surfaces.
  const auto n_static = static_cast<std::size_t>(state.range(2));
  std::vector<Eigen::Vector3f> statics;
  std::uniform_real_distribution<double> u(-0.95, 0.95), w(-0.55, 0.55), range(2.0, 12.0);
  for (std::size_t i = 0; i < n_static; ++i) {
    const Eigen::Vector3d d = Eigen::Vector3d(1.0, u(rng), w(rng)).normalized();
    statics.push_back((range(rng) * d).cast<float>());
  }
  Tracker tracker;
  // As the Navigator runs it: with the sensor origin (depth completion) and a depth camera's
  // view at the origin (the border test of every clustered point), with the frame's static points.
  const Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  SensorView view;
  view.fov = FieldOfView::Pinhole(87.0 * M_PI / 180.0, 58.0 * M_PI / 180.0);
  view.static_points_W = n_static > 0 ? &statics : nullptr;
  double t = 0.0;
  std::size_t f = 0;
  for (auto _ : state) {
    if (f % 64 == 0) {
      state.PauseTiming();
      tracker = Tracker();  // a replay starts over
      state.ResumeTiming();
    }
    tracker.Update(t, frames[f % 64], &origin, &view);
    t += 1.0 / 30.0;
    ++f;
  }
  state.counters["tracks"] = static_cast<double>(tracker.tracks().size());
}
BENCHMARK(TrackerFrame)
    ->Args({10, 200, 0})
    ->Args({3, 2000, 0})
    ->Args({10, 200, 19200})
    ->Args({3, 2000, 19200})
    ->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace dynfly::track

BENCHMARK_MAIN();

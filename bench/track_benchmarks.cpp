// Speed of the tracker (Release, one core). Run: build/bench/track_benchmarks
// Target (issue 4): one frame of 10 objects of 200 points each in at most 0.2 ms.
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
  Tracker tracker;
  // As the Navigator runs it: with the sensor origin (depth completion) and a depth camera's
  // view at the origin (the border test of every clustered point).
  const Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  SensorView view;
  view.fov = FieldOfView::Pinhole(87.0 * M_PI / 180.0, 58.0 * M_PI / 180.0);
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
BENCHMARK(TrackerFrame)->Args({10, 200})->Args({3, 2000})->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace dynfly::track

BENCHMARK_MAIN();

// Speed of the two-layer map (Release, one core). Run: build/bench/map_benchmarks
// Targets (issue 5): static update of 20,000 rays up to 5 m at 0.1 m including inflation
// <= 2 ms; dynamic update of 10 tracks over 1.5 s <= 0.2 ms; a point query <= 10 ns.
#include <benchmark/benchmark.h>

#include <random>

#include "dynfly/map/occupancy_map.hpp"

namespace dynfly::map {
namespace {

// Frames of a depth-camera-like sensor at the window center: rays in an 87 x 58 degree
// frustum ending on surfaces 1 to 6 m away (the ones beyond 5 m are cut: misses only).
std::vector<std::vector<Eigen::Vector3f>> Frames(int rays, int frames) {
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> az(-0.76, 0.76), el(-0.5, 0.5), depth(1.0, 6.0);
  std::vector<std::vector<Eigen::Vector3f>> out(frames);
  // A scene of surfaces: each direction cell keeps its depth across frames up to noise, as a
  // static world would, with 2 % of the rays changing (moving things, noise).
  std::vector<double> base(rays);
  for (double& d : base) d = depth(rng);
  std::normal_distribution<double> noise(0.0, 0.02);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (int f = 0; f < frames; ++f) {
    std::mt19937_64 dir_rng(7);
    for (int i = 0; i < rays; ++i) {
      const double a = az(dir_rng);
      const double e = el(dir_rng);
      if (u(rng) < 0.02) base[i] = depth(rng);
      const double d = base[i] + noise(rng);
      const Eigen::Vector3d dir(std::cos(e) * std::cos(a), std::cos(e) * std::sin(a), std::sin(e));
      out[f].push_back((Eigen::Vector3d(0.05, 0.05, 3.05) + d * dir).cast<float>());
    }
  }
  return out;
}

// A depth camera's frames in a structured scene: a 160 x 125 grid of rays over 87 x 58 degrees
// ending on the ground 3 m below, a wall 4.5 m ahead with a bump, or cut at 5 m; the sensor
// sways by a few centimetres between frames.
std::vector<std::vector<Eigen::Vector3f>> CameraFrames(int frames) {
  std::vector<std::vector<Eigen::Vector3f>> out(frames);
  for (int f = 0; f < frames; ++f) {
    const Eigen::Vector3d o(0.05 + 0.01 * f, 0.05, 3.05);
    for (int v = 0; v < 125; ++v) {
      for (int u = 0; u < 160; ++u) {
        const double az = (u / 159.0 - 0.5) * 1.518;
        const double el = (v / 124.0 - 0.5) * 1.012;
        const Eigen::Vector3d d(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el));
        double t = 6.0;
        if (d.z() < 0) t = std::min(t, -o.z() / d.z());
        const double wall_x = 4.5 - 0.8 * std::exp(-4.0 * (d.y() / d.x() * 4.5 - 1.0) * (d.y() / d.x() * 4.5 - 1.0));
        if (d.x() > 0) t = std::min(t, (wall_x - o.x()) / d.x());
        out[f].push_back((o + t * d).cast<float>());
      }
    }
  }
  return out;
}

void StaticUpdateCamera(benchmark::State& state) {
  MapOptions options;
  options.dedupe_end_cells = state.range(0) != 0;
  OccupancyMap map(options);
  map.SetRobotPosition({0.05, 0.05, 3.05});
  const auto frames = CameraFrames(8);
  std::size_t f = 0;
  std::size_t visited = 0;
  for (auto _ : state) {
    const auto& frame = frames[f++ % frames.size()];
    map.InsertStaticPoints(Eigen::Vector3d(0.05 + 0.01 * ((f - 1) % frames.size()), 0.05, 3.05), frame);
    visited += map.stats().cells_visited;
  }
  state.counters["rays"] = 20000;
  state.counters["cells_per_frame"] = static_cast<double>(visited) / static_cast<double>(state.iterations());
}
BENCHMARK(StaticUpdateCamera)->Arg(1)->Arg(0)->Unit(benchmark::kMillisecond);

// Worst case: every ray ends in its own cell (random depths), so nothing is deduplicated.
void StaticUpdateWith(benchmark::State& state, bool simd_ray_walk) {
  MapOptions options;
  options.simd_ray_walk = simd_ray_walk;
  OccupancyMap map(options);
  if (simd_ray_walk && !map.simd_ray_walk()) state.SetLabel("no AVX-512 here: scalar walk");
  map.SetRobotPosition({0.05, 0.05, 3.05});
  const int rays = static_cast<int>(state.range(0));
  const auto frames = Frames(rays, 16);
  std::size_t f = 0;
  std::size_t visited = 0;
  std::size_t changed = 0;
  for (auto _ : state) {
    map.InsertStaticPoints({0.05, 0.05, 3.05}, frames[f++ % frames.size()]);
    visited += map.stats().cells_visited;
    changed += map.stats().cells_changed;
  }
  state.counters["changes_per_frame"] = static_cast<double>(changed) / static_cast<double>(state.iterations());
  state.counters["rays"] = rays;
  state.counters["cells_per_frame"] = static_cast<double>(visited) / static_cast<double>(state.iterations());
  state.counters["memory_MB"] = static_cast<double>(map.MemoryBytes()) / 1e6;
}
void StaticUpdate(benchmark::State& state) { StaticUpdateWith(state, true); }
BENCHMARK(StaticUpdate)->Arg(5000)->Arg(10000)->Arg(20000)->Unit(benchmark::kMillisecond);
// The same with the scalar walk (CPUs without AVX-512, or simd_ray_walk: false).
void StaticUpdateScalarWalk(benchmark::State& state) { StaticUpdateWith(state, false); }
BENCHMARK(StaticUpdateScalarWalk)->Arg(20000)->Unit(benchmark::kMillisecond);

void DynamicUpdate(benchmark::State& state) {
  OccupancyMap map;
  map.SetRobotPosition({0, 0, 3});
  std::vector<TrackedObstacle> tracks;
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> pos(-6.0, 6.0), vel(-3.0, 3.0);
  for (int i = 0; i < 10; ++i) {
    TrackedObstacle t;
    t.id = static_cast<std::uint32_t>(i + 1);
    t.box.half_size = Eigen::Vector3d(0.3, 0.3, 0.5);
    t.prediction.t0_s = 0.0;
    t.prediction.coeffs[0] = Eigen::Vector3d(pos(rng), pos(rng), 2.0);
    t.prediction.coeffs[1] = Eigen::Vector3d(vel(rng), vel(rng), 0.0);
    if (i % 5 == 0) t.prediction.coeffs[2] = Eigen::Vector3d(0, 0, -4.905);  // a thrown ball
    tracks.push_back(t);
  }
  for (auto _ : state) {
    map.UpdateDynamic(tracks, 0.0);
    benchmark::DoNotOptimize(map.stats().dynamic_cells);
  }
  state.counters["cells_marked"] = static_cast<double>(map.stats().dynamic_cells);
}
BENCHMARK(DynamicUpdate)->Unit(benchmark::kMicrosecond);

// The window's slide as the robot moves: trunks (vertical columns of points every 0.25 m in z,
// 0.1 m radius, on a 1.5 m grid) over the whole window, as a flight leaves them behind it,
// inserted from 16 places across the window; then the robot moves 0.4 m along x (one slide: 4
// cells of the window leave, 4 enter) and back. Timed: the two slides; the insertions that
// refill the map between them are not.
void Slide(benchmark::State& state) {
  std::vector<Eigen::Vector3f> points;
  for (double x = -9.75; x <= 9.75; x += 1.5) {
    for (double y = -9.75; y <= 9.75; y += 1.5) {
      for (double z = 0.25; z < 6.0; z += 0.25) {
        for (int k = 0; k < 8; ++k) {
          const double a = k * 0.785;
          points.emplace_back(Eigen::Vector3d(x + 0.1 * std::cos(a), y + 0.1 * std::sin(a), z).cast<float>());
        }
      }
    }
  }
  OccupancyMap map;
  const Eigen::Vector3d home(0.05, 0.05, 3.05);
  const Eigen::Vector3d away = home + Eigen::Vector3d(0.4, 0.0, 0.0);
  map.SetRobotPosition(home);
  std::size_t occupied = 0;
  for (auto _ : state) {
    state.PauseTiming();
    occupied = 0;
    for (double ox = -7.5; ox < 8.0; ox += 5.0) {
      for (double oy = -7.5; oy < 8.0; oy += 5.0) {
        map.InsertStaticPoints(Eigen::Vector3d(ox, oy, 2.05), points);
        occupied += map.stats().cells_changed;
      }
    }
    state.ResumeTiming();
    map.SetRobotPosition(away);
    map.SetRobotPosition(home);
    benchmark::DoNotOptimize(map.stats().slides);
  }
  state.counters["slides"] = static_cast<double>(map.stats().slides);
  state.counters["cells_changed"] = static_cast<double>(occupied);
  state.counters["memory_MB"] = static_cast<double>(map.MemoryBytes()) / 1e6;
}
BENCHMARK(Slide)->Unit(benchmark::kMillisecond);

void PointQuery(benchmark::State& state) {
  OccupancyMap map;
  map.SetRobotPosition({0.05, 0.05, 3.05});
  const auto frames = Frames(20000, 2);
  map.InsertStaticPoints({0.05, 0.05, 3.05}, frames[0]);
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(-9.5, 9.5), z(0.5, 5.5);
  std::vector<Eigen::Vector3d> queries(4096);
  for (auto& q : queries) q = Eigen::Vector3d(u(rng), u(rng), z(rng));
  std::size_t i = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(map.Blocked(queries[i++ & 4095], UnknownIs::kFree));
  }
}
BENCHMARK(PointQuery);  // uniform over the window: mostly cache misses (the worst case)

// Queries as a planner makes them: a walk through neighbouring cells (A* expansions, segment
// checks), so the cells are mostly in the cache.
void PointQueryLocal(benchmark::State& state) {
  OccupancyMap map;
  map.SetRobotPosition({0.05, 0.05, 3.05});
  map.InsertStaticPoints({0.05, 0.05, 3.05}, Frames(20000, 1)[0]);
  std::mt19937_64 rng(5);
  std::uniform_int_distribution<int> step(-1, 1);
  std::vector<Eigen::Vector3d> queries(4096);
  Eigen::Vector3d p(0.05, 0.05, 3.05);
  for (auto& q : queries) {
    p += 0.1 * Eigen::Vector3d(step(rng), step(rng), step(rng));
    p = p.cwiseMax(Eigen::Vector3d(-9.5, -9.5, 0.5)).cwiseMin(Eigen::Vector3d(9.5, 9.5, 5.5));
    q = p;
  }
  std::size_t i = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(map.Blocked(queries[i++ & 4095], UnknownIs::kFree));
  }
}
BENCHMARK(PointQueryLocal);

}  // namespace
}  // namespace dynfly::map

BENCHMARK_MAIN();

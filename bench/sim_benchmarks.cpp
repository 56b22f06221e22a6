// Speed of the simulator's stages (Release, one core). Run: build/bench/sim_benchmarks
//   rays/s per sensor model in the built-in scenes, a physics step, a clearance query, a
//   world move, and simulated-to-wall time ratios of recordings.
#include <benchmark/benchmark.h>

#include "dynfly/sim/scene.hpp"
#include "dynfly/sim/simulator.hpp"

namespace dynfly::sim {
namespace {

// One sensor frame cast from the start pose in a built-in scene (world at t = 1 s).
void CastFrame(benchmark::State& state, const char* scene_name, const char* sensor_type) {
  Scene scene = LoadScene(scene_name);
  scene.sensor = SensorOptions::Preset(sensor_type);
  World world(scene.Instantiate(1));
  Sensor sensor(scene.sensor, 1);
  const Pose T_WB = Pose::FromXyzRpy(scene.start_W + Eigen::Vector3d(2, 0, 0), 0, 0, 0);
  std::uint64_t rays = 0;
  for (auto _ : state) {
    bool done = false;
    while (!done) {
      world.SetTime(1.0 + sensor.NextBatchTimeS() * 1e-3, T_WB.p);
      done = sensor.CastNextBatch(T_WB, world);
    }
    const SensorFrame f = sensor.TakeFrame();
    rays += f.rays_cast;
    benchmark::DoNotOptimize(f.cloud.points.data());
  }
  state.counters["rays_per_s"] = benchmark::Counter(static_cast<double>(rays), benchmark::Counter::kIsRate);
}
BENCHMARK_CAPTURE(CastFrame, paper_scene1_depth_camera, "paper_scene1", "depth_camera")->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(CastFrame, paper_scene2_depth_camera, "paper_scene2", "depth_camera")->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(CastFrame, forest_dynamic_mid360, "forest_dynamic", "mid360")->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(CastFrame, forest_dynamic_spinning_lidar, "forest_dynamic", "spinning_lidar")->Unit(benchmark::kMillisecond);

void QuadrotorStep(benchmark::State& state) {
  VehicleOptions o;
  Quadrotor q(o);
  RateThrustCommand cmd;
  cmd.thrust_n = o.HoverThrustN();
  cmd.w_cmd_B = Eigen::Vector3d(0.1, -0.1, 0.2);
  for (auto _ : state) {
    q.Step(o.physics_dt_s, cmd);
    benchmark::DoNotOptimize(q.state().T_WB.p.data());
  }
}
BENCHMARK(QuadrotorStep);

void ClearanceQuery(benchmark::State& state) {
  const Scene scene = LoadScene("forest_dynamic");
  World world(scene.Instantiate(1));
  Eigen::Vector3d p(0, 0, 1.5);
  for (auto _ : state) {
    p.x() = p.x() > 30 ? 0.0 : p.x() + 0.01;
    benchmark::DoNotOptimize(world.ClearanceAt(p));
  }
}
BENCHMARK(ClearanceQuery);

// A recording's simulation part (sensors + world + vehicle), as simulated seconds per wall second.
void Simulate(benchmark::State& state, const char* scene_name) {
  const Scene scene = LoadScene(scene_name);
  const double seconds = static_cast<double>(state.range(0));
  double simulated = 0.0;
  for (auto _ : state) {
    Simulator sim(scene, 1);
    SimulatorEvents ev;
    const auto traj = StraightLineTrajectory(scene.start_W, scene.goal_W, scene.reference_speed_mps);
    for (double t = 0.0; t < seconds;) {
      t += 1.0;
      sim.AdvanceKinematicTo(t, traj, ev);
      ev.clear();
    }
    simulated += seconds;
  }
  state.counters["sim_s_per_wall_s"] = benchmark::Counter(simulated, benchmark::Counter::kIsRate);
}
BENCHMARK_CAPTURE(Simulate, paper_scene1, "paper_scene1")->Arg(3)->Unit(benchmark::kMillisecond)->Iterations(1);
BENCHMARK_CAPTURE(Simulate, forest_dynamic, "forest_dynamic")->Arg(3)->Unit(benchmark::kMillisecond)->Iterations(1);

}  // namespace
}  // namespace dynfly::sim

BENCHMARK_MAIN();

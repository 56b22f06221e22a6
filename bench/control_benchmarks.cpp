// Speed of the back end (Release, one core). Run: taskset -c 1 build/bench/control_benchmarks
// Targets (issue 7): the N = 15 MPC QP with about 300 corridor rows, warm-started as in flight:
// median solve <= 0.2 ms, 99th percentile <= 1 ms; a full back-end tick (build the QP, solve,
// flatness) <= 0.4 ms median.
//
// The flight (tests/control/synthetic_flight.hpp) is recorded once: 100 Hz ticks of a vehicle
// tracking its commands at 3 m/s through a random obstacle cloud, two corridor polytopes grown
// every tick (about 250-300 rows over the horizon), a ball crossing the path. The benchmarks
// replay it on a fresh MPC, warm-starting each tick from the last as in flight, and time every
// tick after the first 20 (the take-off from rest); Time is the mean, the counters give the
// median, 99th percentile and maximum of the per-tick times in microseconds.
// MpcQpSolve/1 times QpSolver::Solve (factorization included); MpcQpSolve/10 replays every
// 10th tick only, so that each QP moves ten times farther from its warm start (a robustness
// figure, not a target). BackEndTick times Mpc::Solve (input checks, building P, q, A, bounds and
// warm start, the QP) plus the yaw and flatness.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <vector>

#include "../tests/control/synthetic_flight.hpp"
#include "dynfly/control/flatness.hpp"
#include "dynfly/control/mpc.hpp"

namespace dynfly::control {
namespace {

constexpr int kTicks = 600;  // 6 s of flight
constexpr int kWarmUp = 20;

const std::vector<MpcInput>& Recording() {
  static const std::vector<MpcInput> inputs = [] {
    std::vector<MpcInput> out;
    Mpc mpc{MpcOptions{}};
    testing::SyntheticFlight flight;
    for (int k = 0; k < kTicks; ++k) {
      out.push_back(flight.Next(k));
      flight.Advance(mpc.Solve(out.back()).command);
    }
    return out;
  }();
  return inputs;
}

// The next tick to time: wraps around the recording, where the take-off is replayed untimed.
int NextTick(Mpc& mpc, const std::vector<MpcInput>& inputs, int k, int stride) {
  if (k >= kTicks) k = 0;
  if (k == 0) {
    mpc.Reset();
    for (; k < kWarmUp; k += stride) mpc.Solve(inputs[k]);
  }
  return k;
}

struct Stats {
  std::vector<double> us;
  double Percentile(double p) {
    if (us.empty()) return 0.0;
    const std::size_t k = std::min(us.size() - 1, static_cast<std::size_t>(p * static_cast<double>(us.size())));
    std::nth_element(us.begin(), us.begin() + static_cast<long>(k), us.end());
    return us[k];
  }
  void Report(benchmark::State& state, const char* prefix) {
    state.counters[std::string(prefix) + "median_us"] = Percentile(0.5);
    state.counters[std::string(prefix) + "p99_us"] = Percentile(0.99);
    state.counters[std::string(prefix) + "max_us"] = us.empty() ? 0.0 : *std::max_element(us.begin(), us.end());
  }
};

void MpcQpSolve(benchmark::State& state) {
  const std::vector<MpcInput>& inputs = Recording();
  const int stride = static_cast<int>(state.range(0));
  Mpc mpc{MpcOptions{}};
  Stats solve;
  double iterations = 0.0, rows = 0.0, failures = 0.0;
  int k = 0;
  for (auto _ : state) {
    k = NextTick(mpc, inputs, k, stride);
    const MpcResult r = mpc.Solve(inputs[k]);
    state.SetIterationTime(1e-6 * r.qp_solve_us);
    solve.us.push_back(r.qp_solve_us);
    iterations += r.qp_iterations;
    rows += r.corridor_rows;
    failures += r.status != MpcStatus::kOptimal;
    k += stride;
  }
  const double n = static_cast<double>(solve.us.size());
  solve.Report(state, "");
  state.counters["qp_iterations"] = iterations / n;
  state.counters["corridor_rows"] = rows / n;
  state.counters["fallbacks"] = failures;
}
BENCHMARK(MpcQpSolve)->Arg(1)->Arg(10)->UseManualTime()->Unit(benchmark::kMicrosecond);

void BackEndTick(benchmark::State& state) {
  using Clock = std::chrono::steady_clock;
  const std::vector<MpcInput>& inputs = Recording();
  Mpc mpc{MpcOptions{}};
  const FlatnessOptions flat_options;
  Stats tick, build;
  double yaw = 0.0, thrust = 0.0;
  int k = 0;
  for (auto _ : state) {
    k = NextTick(mpc, inputs, k, 1);
    const MpcInput& in = inputs[k];
    const Clock::time_point start = Clock::now();
    const MpcResult r = mpc.Solve(in);
    const YawReference y = YawAlongPath(in.reference_W.back() - in.p_W, yaw, 0.01, 3.0);
    FlatInput f;
    f.a_W = r.command.a_W;
    f.j_W = r.command.j_W;
    f.v_W = r.command.v_W;
    f.yaw_rad = y.yaw_rad;
    f.yaw_rate_radps = y.yaw_rate_radps;
    const FlatOutput out = Flatness(f, Eigen::Quaterniond(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ())), flat_options);
    const double us = std::chrono::duration<double, std::micro>(Clock::now() - start).count();
    benchmark::DoNotOptimize(out);
    state.SetIterationTime(1e-6 * us);
    tick.us.push_back(us);
    build.us.push_back(r.build_us);
    yaw = y.yaw_rad;
    thrust += out.thrust_n;
    ++k;
  }
  tick.Report(state, "");
  build.Report(state, "build_");
  benchmark::DoNotOptimize(thrust);
}
BENCHMARK(BackEndTick)->UseManualTime()->Unit(benchmark::kMicrosecond);

// A dense QP of the MPC's size solved from scratch each time (cold), for scale.
void ColdMpcQp(benchmark::State& state) {
  const std::vector<MpcInput>& inputs = Recording();
  Mpc mpc{MpcOptions{}};
  for (int k = 0; k <= 300; ++k) mpc.Solve(inputs[k]);
  const QpProblem p = mpc.CurrentQp();
  QpSettings s = MpcQpSettings();
  s.warm_start = false;
  s.max_iterations = 20000;
  QpSolver solver;
  solver.Setup(p, s).ThrowIfError();
  double iterations = 0.0;
  for (auto _ : state) {
    solver.Solve();
    iterations += solver.summary().iterations;
  }
  state.counters["qp_iterations"] = iterations / static_cast<double>(state.iterations());
  state.counters["rows"] = p.m();
}
BENCHMARK(ColdMpcQp)->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace dynfly::control

BENCHMARK_MAIN();

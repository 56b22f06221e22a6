// `dynfly run`: one closed-loop flight (the README's main job); `dynfly bench`: campaigns.
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <sstream>
#include <unistd.h>

#include <nlohmann/json.hpp>

#include "commands.hpp"
#include "dynfly/bench/campaign.hpp"
#include "dynfly/bench/replay.hpp"
#include "dynfly/bench/trial.hpp"
#include "dynfly/sim/scene.hpp"

namespace dynfly::apps {

using bench::Stat;
using bench::Summarize;

void PrintTrialSummary(const bench::TrialResult& r) {
  const auto& t = r.times;
  std::printf("%s  %s  seed %llu: %s%s%s\n", r.scene.c_str(), r.planner.c_str(), static_cast<unsigned long long>(r.seed),
              r.success ? "SUCCESS" : "FAILED", r.reason.empty() ? "" : " - ", r.reason.c_str());
  std::printf("  flight %.2f s, path %.1f m, v_max %.2f m/s, mean %.2f m/s\n", r.t_flight_s, r.path_length_m, r.v_max_mps,
              r.mean_speed_mps);
  std::printf("  min clearance: static %.2f m, moving %.2f m (true geometry, from the center)\n", r.min_static_clearance_m,
              r.min_moving_clearance_m);
  std::printf(
      "  frames %llu, replans %llu, A* failures %llu, QP fallbacks %llu, corridor narrowed %llu, dropped %llu / %llu "
      "ticks\n",
      static_cast<unsigned long long>(r.nav.frames), static_cast<unsigned long long>(r.nav.replans),
      static_cast<unsigned long long>(r.nav.astar_failures), static_cast<unsigned long long>(r.nav.qp_failures),
      static_cast<unsigned long long>(r.nav.corridor_narrowed), static_cast<unsigned long long>(r.nav.corridor_drops),
      static_cast<unsigned long long>(r.nav.ticks));
  const auto line = [](const char* name, const std::vector<double>& v) {
    const Stat s = Summarize(v);
    std::printf("  %-11s mean %7.3f  median %7.3f  p99 %7.3f ms\n", name, s.mean, s.median, s.p99);
  };
  line("perception", t.perception);
  line("map", t.map);
  line("A*", t.astar);
  line("corridor", t.corridor);
  line("QP", t.qp);
  line("MPC", t.mpc);
  line("flatness", t.flatness);
  line("replan", t.replan);
  line("latency", t.latency);
}

void AddFlightCommands(CLI::App& app) {
  struct RunArgs {
    std::string scene = "paper_scene1";
    std::string planner = "dynipc";
    std::uint64_t seed = 1;
    std::string out = "run";
    std::string latency = "none";
  };
  auto args = std::make_shared<RunArgs>();
  CLI::App* run = app.add_subcommand("run", "fly one closed-loop trial and write DIR/summary.json");
  run->add_option("scene", args->scene, "built-in scene name or YAML file (default: paper_scene1)");
  run->add_option("--planner", args->planner, "dynipc, ipc, dynipc-oracle or dynipc-truth-labels")
      ->capture_default_str();
  run->add_option("--seed", args->seed, "trial seed (clutter, phases, noise)")->capture_default_str();
  run->add_option("--out", args->out, "output folder")->capture_default_str();
  run->add_option("--latency", args->latency, "none, measured, or a fixed delay in ms")->capture_default_str();
  run->callback([args] {
    const sim::Scene scene = sim::LoadScene(args->scene);
    bench::TrialOptions to;
    to.planner = system::ParsePlanner(args->planner);
    to.seed = args->seed;
    to.latency = args->latency;
    bench::ReplayWriter replay(args->out, scene, to);
    const bench::TrialResult r = bench::RunTrial(scene, to, replay.Observer());
    replay.Finish(r);
    PrintTrialSummary(r);
    const std::string path = (std::filesystem::path(args->out) / "summary.json").string();
    std::ofstream f(path);
    if (!f) throw Error(path + ": cannot write");
    f << bench::TrialSummaryJson(r) << "\n";
    std::printf("wrote %s and %s (%llu frames)\n", path.c_str(), replay.path().c_str(),
                static_cast<unsigned long long>(replay.records()));
  });

  struct BenchArgs {
    std::vector<std::string> scenes;
    int trials = 30;
    std::string planners = "dynipc,ipc,dynipc-oracle";
    std::uint64_t seed = 1;
    int jobs = 1;
    std::string out = "bench";
    std::string latency = "none";
    bool plots = true;
  };
  auto b = std::make_shared<BenchArgs>();
  CLI::App* bench_cmd = app.add_subcommand("bench", "closed-loop campaign: the paper's table, results.json, trials.csv, plots");
  bench_cmd->add_option("scenes", b->scenes, "scene names or YAML files")->required();
  bench_cmd->add_option("--trials", b->trials, "trials per scene and planner")->capture_default_str();
  bench_cmd->add_option("--planners", b->planners, "comma-separated: dynipc, ipc, dynipc-oracle, dynipc-truth-labels")
      ->capture_default_str();
  bench_cmd->add_option("--seed", b->seed, "trial i uses seed + i, the same for every planner")->capture_default_str();
  bench_cmd->add_option("--jobs", b->jobs, "trials run in parallel (threads)")->capture_default_str();
  bench_cmd->add_option("--out", b->out, "output folder")->capture_default_str();
  bench_cmd->add_option("--latency", b->latency, "none, measured, or a fixed delay in ms")->capture_default_str();
  bench_cmd->add_flag("!--no-plots", b->plots, "skip the PNG plots");
  bench_cmd->callback([b] {
    bench::CampaignOptions o;
    o.scenes = b->scenes;
    o.planners.clear();
    std::stringstream ss(b->planners);
    for (std::string p; std::getline(ss, p, ',');)
      if (!p.empty()) o.planners.push_back(p);
    o.trials = b->trials;
    o.seed = b->seed;
    o.jobs = b->jobs;
    o.latency = b->latency;
    const bool tty = isatty(fileno(stdout)) != 0;
    const bench::CampaignResult r = bench::RunCampaign(o, [tty](int done, int total) {
      if (!tty) return;
      const int width = 40, filled = width * done / total;
      std::printf("\r[%s%s] %d/%d trials", std::string(filled, '#').c_str(), std::string(width - filled, '.').c_str(), done, total);
      if (done == total) std::printf("\n");
      std::fflush(stdout);
    });
    std::printf("%s", bench::FormatTable(r).c_str());
    std::printf("(T_flight and v_max over the successful trials; %d trials per column, seeds %llu..%llu; %.1f s wall with %d jobs)\n",
                o.trials, static_cast<unsigned long long>(o.seed), static_cast<unsigned long long>(o.seed + o.trials - 1), r.wall_s, o.jobs);
    for (const bench::CellSummary& c : r.cells)
      for (const auto& [seed, reason] : c.failures)
        std::printf("failed: %s %s --seed %llu: %s\n", c.scene.c_str(), c.planner.c_str(), static_cast<unsigned long long>(seed),
                    reason.c_str());
    bench::WriteCampaign(r, b->out);
    std::printf("wrote %s/results.json, trials.csv, trajectories.csv\n", b->out.c_str());
    if (b->plots) {
      const std::string script = std::string(DYNFLY_SOURCE_DIR) + "/scripts/plot_bench.py";
      const std::string cmd = "/usr/bin/python3 '" + script + "' '" + b->out + "'";
      std::fflush(stdout);
      if (std::system(cmd.c_str()) != 0) std::printf("plots: %s failed (python3-matplotlib missing?)\n", script.c_str());
    }
  });
}

}  // namespace dynfly::apps

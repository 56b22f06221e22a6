#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "commands.hpp"
#include "dynfly/bench/trial.hpp"
#include "dynfly/sim/recording.hpp"
#include "dynfly/sim/scene.hpp"

namespace dynfly::apps {
namespace {

struct RecordArgs {
  std::string scene = "paper_scene1";
  std::string path = "straight";
  std::string planner = "dynipc-oracle";
  sim::RecordOptions options;
};

std::vector<std::string> PlannerNames() {
  std::vector<std::string> names;
  for (const system::Planner p : system::kPlanners) names.emplace_back(system::ToString(p));
  return names;
}

void RunRecord(const RecordArgs& args) {
  const sim::Scene scene = sim::LoadScene(args.scene);
  sim::RecordOptions options = args.options;
  if (args.path != "flown" && args.planner != "dynipc-oracle") throw Error("--planner applies to --path flown");
  if (args.path == "flown") {
    if (options.speed_mps > 0.0) throw Error("--speed applies to --path straight; a flown path keeps its own speeds");
    // By default the closed loop with ground-truth perception, so the recording does not
    // depend on the detector or tracker that will be evaluated on it; another planner's flight
    // (up to its collision) replays what that planner saw.
    bench::TrialOptions trial;
    trial.planner = system::ParsePlanner(args.planner);
    trial.seed = options.seed;
    const bench::TrialResult flight = bench::RunTrial(scene, trial);
    std::printf("flew %s seed %llu with %s: %s (%s), %.2f s\n", scene.name.c_str(),
                static_cast<unsigned long long>(options.seed), flight.planner.c_str(), sim::OutcomeName(flight.outcome),
                flight.reason.c_str(), flight.t_flight_s);
    options.flown = bench::FlownPath(flight);
    options.flown_by = flight.planner;
  }
  std::printf("recording %s (%s) seed %llu -> %s\n", scene.name.c_str(), scene.sensor.type.c_str(),
              static_cast<unsigned long long>(options.seed), options.out_dir.c_str());
  const sim::RecordSummary s = sim::Record(scene, options);
  const double ratio = s.sim_wall_s > 0.0 ? s.sim_duration_s / s.sim_wall_s : 0.0;
  std::printf("  frames             %llu (%.1f Hz, %.2f s simulated)\n", static_cast<unsigned long long>(s.frames),
              scene.sensor.rate_hz, s.sim_duration_s);
  std::printf("  points             %llu (%.1f %% on moving objects)\n", static_cast<unsigned long long>(s.points),
              s.points > 0 ? 100.0 * static_cast<double>(s.moving_points) / static_cast<double>(s.points) : 0.0);
  std::printf("  rays cast          %llu (%.2f M rays/s of simulation wall time)\n", static_cast<unsigned long long>(s.rays),
              s.sim_wall_s > 0.0 ? 1e-6 * static_cast<double>(s.rays) / s.sim_wall_s : 0.0);
  std::printf("  simulation         %.3f s wall, %.1f x faster than real time\n", s.sim_wall_s, ratio);
  std::printf("  total with writing %.3f s wall\n", s.wall_s);
  std::printf("  %-18s %s: %s\n", args.path == "flown" ? "flown path" : "straight line",
              sim::OutcomeName(s.status.outcome), s.status.reason.c_str());
  std::printf("  min clearance      static %.2f m, moving %.2f m\n", s.status.min_static_clearance_m,
              s.status.min_moving_clearance_m);
}

}  // namespace

void AddSceneCommands(CLI::App& app) {
  auto args = std::make_shared<RecordArgs>();
  CLI::App* rec = app.add_subcommand("record",
                                     "Fly the straight start-to-goal line, or a closed-loop flight, kinematically "
                                     "and write the sensor stream as a SemanticKITTI-style sequence "
                                     "(docs/recording.md)");
  rec->add_option("scene", args->scene, "Scene file or built-in scene name")->capture_default_str();
  rec->add_option("--out", args->options.out_dir, "Output folder")->required();
  rec->add_option("--seed", args->options.seed, "Trial seed (world draws, phases, noise)")->capture_default_str();
  rec->add_option("--duration", args->options.duration_s, "Seconds to record; 0: until the goal (capped by the time limit)")
      ->capture_default_str()->check(CLI::NonNegativeNumber);
  rec->add_option("--speed", args->options.speed_mps,
                  "Flight speed [m/s] of the straight line; 0: the scene's reference_speed_mps")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  rec->add_option("--path", args->path,
                  "straight: the start-to-goal line at --speed (may run through obstacles); flown: the flight of a "
                  "closed-loop trial with the same seed (by --planner; collision-free where it succeeds)")
      ->capture_default_str()
      ->check(CLI::IsMember({"straight", "flown"}));
  rec->add_option("--planner", args->planner,
                  "With --path flown: the planner whose flight is recorded (dynipc-oracle, dynipc, ipc, "
                  "dynipc-truth-labels)")
      ->capture_default_str()
      ->check(CLI::IsMember(PlannerNames()));
  rec->callback([args] { RunRecord(*args); });

  CLI::App* list = app.add_subcommand("scenes", "List the built-in scenes");
  list->callback([] {
    for (const std::string& name : sim::BuiltinSceneNames()) {
      const sim::Scene s = sim::LoadScene(name);
      std::printf("%-18s %-14s %s\n", name.c_str(), s.sensor.type.c_str(), s.description.c_str());
    }
  });

  auto check_file = std::make_shared<std::string>();
  auto check_seed = std::make_shared<std::uint64_t>(0);
  CLI::App* chk = app.add_subcommand("check-scene", "Validate a scene file and print what one trial of it contains");
  chk->add_option("scene", *check_file, "Scene file or built-in scene name")->required();
  chk->add_option("--seed", *check_seed, "Trial seed")->capture_default_str();
  chk->callback([check_file, check_seed] {
    const sim::Scene s = sim::LoadScene(*check_file);
    const sim::WorldDescription w = s.Instantiate(*check_seed);
    std::printf("%s: ok\n  name %s, sensor %s (%d rays per frame at %.1f Hz)\n  %zu static objects, %zu moving objects\n",
                s.source.c_str(), s.name.c_str(), s.sensor.type.c_str(), s.sensor.RaysPerFrame(), s.sensor.rate_hz,
                w.statics.size(), w.moving.size());
    for (const sim::MovingObject& m : w.moving) {
      std::printf("  moving %-12s %-9s %s\n", m.name.c_str(), sim::ShapeName(m.shape.type), sim::MotionModelName(m.motion));
    }
  });
}

}  // namespace dynfly::apps

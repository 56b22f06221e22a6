#include <cstdio>
#include <fstream>
#include <memory>
#include <string>

#include <nlohmann/json.hpp>

#include "commands.hpp"
#include "dynfly/bench/track_eval.hpp"

namespace dynfly::apps {
namespace {

struct EvalTrackArgs {
  std::string sequence;
  std::string json_path;
  bench::TrackEvalOptions options;
};

nlohmann::ordered_json ToJson(const bench::TrackEvalResult& r) {
  nlohmann::ordered_json j;
  j["frames"] = r.frames;
  j["objects"] = r.objects;
  j["tracks_confirmed"] = r.tracks_confirmed;
  j["id_switches"] = r.id_switches;
  j["id_switches_outside_crossings"] = r.id_switches_outside_crossings;
  j["missed_objects"] = r.missed_objects;
  j["false_tracks"] = r.false_tracks;
  j["matched_fraction"] = r.matched_fraction;
  nlohmann::ordered_json pe = nlohmann::ordered_json::object();
  for (const auto& [cls, by_h] : r.prediction_error) {
    for (const auto& [h, s] : by_h) {
      pe[cls][h] = {{"count", s.count}, {"mean_m", s.mean_m}, {"p95_m", s.p95_m}, {"max_m", s.max_m}};
    }
  }
  j["prediction_error"] = pe;
  j["ms_per_frame_median"] = r.ms_per_frame_median;
  j["ms_per_frame_p99"] = r.ms_per_frame_p99;
  return j;
}

void RunEvalTrack(const EvalTrackArgs& args) {
  const bench::TrackEvalResult r = bench::EvaluateTracking(args.sequence, args.options);
  std::printf("eval-track %s (labels: %s)\n", args.sequence.c_str(), args.options.labels.c_str());
  std::printf("  frames %zu, objects %zu, confirmed tracks %zu, matched %.1f %% of visible object-frames\n", r.frames,
              r.objects, r.tracks_confirmed, 100.0 * r.matched_fraction);
  std::printf("  id_switches %zu (%zu outside crossings), missed_objects %zu, false_tracks %zu\n", r.id_switches,
              r.id_switches_outside_crossings, r.missed_objects, r.false_tracks);
  std::printf("  prediction error [m]        horizon   count    mean     p95     max\n");
  for (const auto& [cls, by_h] : r.prediction_error) {
    for (const auto& [h, s] : by_h) {
      std::printf("    %-24s %5s s %7zu %7.3f %7.3f %7.3f\n", cls.c_str(), h.c_str(), s.count, s.mean_m, s.p95_m, s.max_m);
    }
  }
  std::printf("  tracker time per frame: median %.4f ms, p99 %.4f ms\n", r.ms_per_frame_median, r.ms_per_frame_p99);
  if (!args.json_path.empty()) {
    std::ofstream out(args.json_path);
    if (!out) throw Error("cannot write " + args.json_path);
    out << ToJson(r).dump(2) << "\n";
  }
}

}  // namespace

void AddEvalCommands(CLI::App& app) {
  auto args = std::make_shared<EvalTrackArgs>();
  CLI::App* cmd = app.add_subcommand("eval-track", "Run the tracker over a recorded sequence and score it against objects.csv");
  cmd->add_option("sequence", args->sequence, "Sequence folder (from dynfly record, or real data in the same layout)")
      ->required();
  cmd->add_option("--labels", args->options.labels, "Where the moving points come from: truth or detector")
      ->capture_default_str()
      ->check(CLI::IsMember({"truth", "detector"}));
  cmd->add_option("--json", args->json_path, "Also write the scores as JSON to this file");
  cmd->callback([args] { RunEvalTrack(*args); });
}

}  // namespace dynfly::apps

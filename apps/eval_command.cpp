#include <cstdio>
#include <fstream>
#include <memory>
#include <string>

#include <nlohmann/json.hpp>

#include "commands.hpp"
#include "dynfly/bench/detect_eval.hpp"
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

struct EvalDetectArgs {
  std::string sequence;
  std::string json_path;
  bench::DetectEvalOptions options;
};

nlohmann::ordered_json ScoreJson(const bench::MovingScore& s) {
  return {{"iou", s.iou}, {"precision", s.precision}, {"recall", s.recall}, {"tp", s.tp}, {"fp", s.fp}, {"fn", s.fn}};
}

nlohmann::ordered_json ToJson(const bench::DetectEvalResult& r) {
  nlohmann::ordered_json j;
  j["preset"] = r.preset;
  j["mode"] = r.mode;
  j["iou"] = r.score.iou;
  j["precision"] = r.score.precision;
  j["recall"] = r.score.recall;
  j["frames"] = r.frames;
  j["points"] = r.points;
  j["moving_points"] = r.moving_points;
  j["false_positive_rate"] = r.false_positive_rate;
  j["ms_per_frame_median"] = r.ms_per_frame_median;
  j["ms_per_frame_p99"] = r.ms_per_frame_p99;
  j["us_per_point"] = r.us_per_point;
  j["detection_delay_s"] = r.detection_delay_s;
  j["detection_delay_frames"] = r.detection_delay_frames;
  j["detection_delay_max_s"] = r.detection_delay_max_s;
  j["detection_delay_visible_s"] = r.detection_delay_visible_s;
  j["detection_delay_visible_frames"] = r.detection_delay_visible_frames;
  j["objects"] = r.objects;
  j["objects_detected"] = r.objects_detected;
  j["memory_mb"] = r.memory_mb;
  j["point_out"] = ScoreJson(r.point_out);
  j["frame_out"] = ScoreJson(r.frame_out);
  j["tests_fired"] = {
      {"test1", r.stats.fired1}, {"test2", r.stats.fired2}, {"test3", r.stats.fired3}, {"test4", r.stats.fired4}};
  j["clusters"] = {{"kept", r.stats.clusters_kept}, {"dropped", r.stats.clusters_dropped}};
  j["points_skipped_non_finite"] = r.stats.skipped_points;
  j["points_out_of_range"] = r.stats.out_of_range;
  j["points_not_stored"] = r.stats.dropped_points;
  return j;
}

void RunEvalDetect(const EvalDetectArgs& args) {
  const bench::DetectEvalResult r = bench::EvaluateDetection(args.sequence, args.options);
  std::printf("eval-detect %s (preset %s, mode %s)\n", args.sequence.c_str(), r.preset.c_str(), r.mode.c_str());
  std::printf("  frames %zu, points %zu (%.2f %% truly moving), objects seen %zu, detected %zu\n", r.frames, r.points,
              r.points > 0 ? 100.0 * static_cast<double>(r.moving_points) / static_cast<double>(r.points) : 0.0,
              r.objects, r.objects_detected);
  std::printf("  moving class      iou   precision  recall\n");
  std::printf("    %-12s %7.3f %9.3f %8.3f   <- selected\n", (r.mode + "-out").c_str(), r.score.iou, r.score.precision,
              r.score.recall);
  std::printf("    %-12s %7.3f %9.3f %8.3f\n", "point-out", r.point_out.iou, r.point_out.precision, r.point_out.recall);
  std::printf("    %-12s %7.3f %9.3f %8.3f\n", "frame-out", r.frame_out.iou, r.frame_out.precision, r.frame_out.recall);
  std::printf("  false positives   %.4f %% of static points\n", 100.0 * r.false_positive_rate);
  if (r.objects_detected == 0) {
    std::printf("  detection delay   none: no object was detected\n");
  } else {
    std::printf(
        "  detection delay   mean %.3f s (%.2f frames), max %.3f s from its first return in motion (%zu detected "
        "objects)\n",
        r.detection_delay_s, r.detection_delay_frames, r.detection_delay_max_s, r.objects_detected);
    std::printf("                    mean %.3f s (%.2f frames) from the first frame with %d returns\n",
                r.detection_delay_visible_s, r.detection_delay_visible_frames, args.options.visible_points);
  }
  std::printf("  time              median %.3f ms/frame, p99 %.3f ms/frame, %.3f us/point\n", r.ms_per_frame_median,
              r.ms_per_frame_p99, r.us_per_point);
  std::printf("  memory            %.1f MB\n", r.memory_mb);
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
  cmd->add_option("--detector-preset", args->options.detector_preset,
                  "With --labels detector: depth_camera, mid360, spinning_lidar, or auto (the sensor in sequence.json)")
      ->capture_default_str()
      ->check(CLI::IsMember({"auto", "depth_camera", "mid360", "spinning_lidar"}));
  cmd->add_option("--json", args->json_path, "Also write the scores as JSON to this file");
  cmd->callback([args] { RunEvalTrack(*args); });

  auto dargs = std::make_shared<EvalDetectArgs>();
  CLI::App* dcmd =
      app.add_subcommand("eval-detect", "Run the moving-point detector over a recorded sequence and score its labels");
  dcmd->add_option("sequence", dargs->sequence, "Sequence folder (from dynfly record, or real data in the same layout)")
      ->required();
  dcmd->add_option("--preset", dargs->options.preset,
                   "Detector preset: depth_camera, mid360, spinning_lidar, or auto (the sensor in sequence.json)")
      ->capture_default_str()
      ->check(CLI::IsMember({"auto", "depth_camera", "mid360", "spinning_lidar"}));
  dcmd->add_option("--mode", dargs->options.mode, "Labels scored and written: frame (frame-out) or point (point-out)")
      ->capture_default_str()
      ->check(CLI::IsMember({"frame", "point"}));
  dcmd->add_option("--set", dargs->options.overrides,
                   "KEY=VALUE: change one detector option of the preset (docs/detect.md lists them); repeatable");
  dcmd->add_option("--out", dargs->options.out_dir, "Write the predicted labels (NNNNNN.label) to this folder");
  dcmd->add_option("--json", dargs->json_path, "Also write the scores as JSON to this file");
  dcmd->callback([dargs] { RunEvalDetect(*dargs); });

  auto preset = std::make_shared<std::string>("mid360");
  CLI::App* ocmd = app.add_subcommand("detector-options", "Print every detector option of a preset: key, value, unit, meaning");
  ocmd->add_option("preset", *preset, "depth_camera, mid360 or spinning_lidar")
      ->capture_default_str()
      ->check(CLI::IsMember({"depth_camera", "mid360", "spinning_lidar"}));
  ocmd->callback([preset] {
    const detect::DetectorOptions o = detect::DetectorOptions::Preset(*preset);
    std::printf("detector preset %s: depth images %d x %d px, %d of them\n", preset->c_str(), o.ImageWidth(),
                o.ImageHeight(), o.max_depth_images);
    for (const FieldDoc& f : DocumentFields(o)) {
      std::printf("  %-26s %-10s %-7s %s\n", f.key.c_str(), f.default_value.c_str(), f.unit.c_str(), f.description.c_str());
    }
  });
}

}  // namespace dynfly::apps

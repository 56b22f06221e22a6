#include "dynfly/bench/detect_eval.hpp"

#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>

#include "dynfly/bench/trial.hpp"
#include "dynfly/core/stats.hpp"
#include "dynfly/core/time.hpp"
#include "dynfly/io/sequence.hpp"

namespace dynfly::bench {

MovingScore Score(std::uint64_t tp, std::uint64_t fp, std::uint64_t fn) {
  MovingScore s;
  s.tp = tp;
  s.fp = fp;
  s.fn = fn;
  const auto ratio = [](double a, double b) { return b > 0.0 ? a / b : 0.0; };
  s.iou = ratio(static_cast<double>(tp), static_cast<double>(tp + fp + fn));
  s.precision = ratio(static_cast<double>(tp), static_cast<double>(tp + fp));
  s.recall = ratio(static_cast<double>(tp), static_cast<double>(tp + fn));
  return s;
}

namespace {

// The sequence's sequence.json and its path; throws naming the file.
nlohmann::json ReadSequenceJson(const std::string& sequence_dir, std::string& path) {
  path = (std::filesystem::path(sequence_dir) / "sequence.json").string();
  std::ifstream in(path);
  if (!in) throw Error(path + ": not found; give the detector preset with --preset");
  nlohmann::json j;
  try {
    in >> j;
  } catch (const std::exception& e) {
    throw Error(path + ": not valid JSON (" + e.what() + ")");
  }
  if (!j.contains("sensor") || !j["sensor"].is_string()) throw Error(path + ": no \"sensor\" string; give --preset");
  return j;
}

// j[key] as two numbers, or throws naming the file and the key.
void ReadPair(const nlohmann::json& j, const char* key, const std::string& path, double& a, double& b) {
  const nlohmann::json& v = j[key];
  if (!v.is_array() || v.size() != 2 || !v[0].is_number() || !v[1].is_number()) {
    throw Error(path + ": \"" + key + "\" must be an array of two numbers");
  }
  a = v[0].get<double>();
  b = v[1].get<double>();
}

}  // namespace

std::string PresetOfSequence(const std::string& sequence_dir) {
  std::string path;
  return ReadSequenceJson(sequence_dir, path)["sensor"].get<std::string>();
}

detect::DetectorOptions DetectorOptionsOfSequence(const std::string& sequence_dir, const std::string& preset) {
  if (preset != "auto") return detect::DetectorOptions::Preset(preset);
  std::string path;
  const nlohmann::json j = ReadSequenceJson(sequence_dir, path);
  const std::string type = j["sensor"].get<std::string>();
  detect::DetectorOptions::Preset(type);  // throws naming an unknown sensor
  sim::SensorOptions sensor = sim::SensorOptions::Preset(type);
  if (j.contains("sensor_range_m")) ReadPair(j, "sensor_range_m", path, sensor.min_range_m, sensor.max_range_m);
  if (j.contains("sensor_fov_deg")) ReadPair(j, "sensor_fov_deg", path, sensor.hfov_deg, sensor.vfov_deg);
  if (j.contains("sensor_elevation_deg")) {
    ReadPair(j, "sensor_elevation_deg", path, sensor.elevation_min_deg, sensor.elevation_max_deg);
  }
  const Status s = sensor.Validate();
  if (!s.ok()) throw Error(path + ": sensor: " + s.message());
  return DetectorOptionsFor(sensor);
}

DetectEvalResult EvaluateDetection(const std::string& sequence_dir, const DetectEvalOptions& options) {
  if (options.mode != "frame" && options.mode != "point") {
    throw Error("mode must be frame or point, got '" + options.mode + "'");
  }
  const io::SequenceReader seq(sequence_dir);
  if (!seq.has_labels()) throw Error("sequence " + sequence_dir + ": no labels/ folder to score against");
  DetectEvalResult res;
  res.preset = options.preset == "auto" ? PresetOfSequence(sequence_dir) : options.preset;
  res.mode = options.mode;
  detect::DetectorOptions detector_options = DetectorOptionsOfSequence(sequence_dir, options.preset);
  for (const std::string& o : options.overrides) SetField(detector_options, o);
  detect::MovingPointDetector detector(detector_options);
  const bool frame_mode = options.mode == "frame";
  if (!options.out_dir.empty()) std::filesystem::create_directories(options.out_dir);

  std::uint64_t tp[2] = {0, 0}, fp[2] = {0, 0}, fn[2] = {0, 0};
  std::uint64_t true_static = 0;
  std::vector<double> frame_ms;
  double total_s = 0.0;
  std::map<std::uint32_t, double> first_seen, first_detected, first_visible;
  std::map<std::uint32_t, int> returns;
  detect::FrameLabels labels;
  std::vector<std::uint32_t> words;
  for (std::size_t f = 0; f < seq.size(); ++f) {
    const io::SequenceFrame frame = seq.Read(f);
    const SteadyTimer timer;
    const Status st = detector.Detect(frame.stamp_s, frame.T_WS, frame.points, labels);
    const double s = timer.ElapsedS();
    st.ThrowIfError("detector at frame " + std::to_string(f) + " of " + sequence_dir);
    frame_ms.push_back(1e3 * s);
    total_s += s;
    res.points += frame.points.size();
    const std::vector<PointLabel>* sets[2] = {&labels.point_out, &labels.frame_out};
    returns.clear();
    for (std::size_t k = 0; k < frame.points.size(); ++k) {
      const bool truth = io::IsMovingLabel(frame.labels[k]);
      res.moving_points += truth ? 1 : 0;
      true_static += truth ? 0 : 1;
      for (int m = 0; m < 2; ++m) {
        const bool pred = (*sets[m])[k] == PointLabel::kDynamic;
        tp[m] += (truth && pred) ? 1 : 0;
        fp[m] += (!truth && pred) ? 1 : 0;
        fn[m] += (truth && !pred) ? 1 : 0;
      }
      if (truth) {
        const std::uint32_t id = io::LabelInstance(frame.labels[k]);
        first_seen.emplace(id, frame.stamp_s);
        if (++returns[id] >= options.visible_points) first_visible.emplace(id, frame.stamp_s);
        if ((*sets[frame_mode ? 1 : 0])[k] == PointLabel::kDynamic) first_detected.emplace(id, frame.stamp_s);
      }
    }
    if (!options.out_dir.empty()) {
      const std::vector<PointLabel>& chosen = *sets[frame_mode ? 1 : 0];
      words.resize(chosen.size());
      for (std::size_t k = 0; k < chosen.size(); ++k) {
        words[k] = chosen[k] == PointLabel::kDynamic ? kKittiMoving : kKittiStatic;
      }
      io::WriteLabels((std::filesystem::path(options.out_dir) / io::FrameFileName(f, ".label")).string(), words);
    }
  }
  res.frames = seq.size();
  res.point_out = Score(tp[0], fp[0], fn[0]);
  res.frame_out = Score(tp[1], fp[1], fn[1]);
  res.score = frame_mode ? res.frame_out : res.point_out;
  res.false_positive_rate = true_static > 0 ? static_cast<double>(res.score.fp) / static_cast<double>(true_static) : 0.0;
  res.ms_per_frame_median = Quantile(frame_ms, 0.5);
  res.ms_per_frame_p99 = Quantile(frame_ms, 0.99);
  res.us_per_point = res.points > 0 ? 1e6 * total_s / static_cast<double>(res.points) : 0.0;
  res.objects = first_seen.size();
  double sum = 0.0;
  for (const auto& [id, t] : first_detected) {
    const double d = t - first_seen.at(id);
    sum += d;
    res.detection_delay_max_s = std::max(res.detection_delay_max_s, d);
  }
  res.objects_detected = first_detected.size();
  double sum_visible = 0.0;
  std::size_t n_visible = 0;
  for (const auto& [id, t] : first_detected) {
    const auto v = first_visible.find(id);
    if (v == first_visible.end()) continue;
    sum_visible += std::max(0.0, t - v->second);  // detected before it was fully visible: no delay
    ++n_visible;
  }
  if (n_visible > 0) res.detection_delay_visible_s = sum_visible / static_cast<double>(n_visible);
  if (!first_detected.empty()) res.detection_delay_s = sum / static_cast<double>(first_detected.size());
  if (seq.size() > 1) {
    const double frame_dt = (seq.stamp_s(seq.size() - 1) - seq.stamp_s(0)) / static_cast<double>(seq.size() - 1);
    res.detection_delay_frames = frame_dt > 0.0 ? res.detection_delay_s / frame_dt : 0.0;
    res.detection_delay_visible_frames = frame_dt > 0.0 ? res.detection_delay_visible_s / frame_dt : 0.0;
  }
  res.memory_mb = static_cast<double>(detector.MemoryBytes()) / 1e6;
  res.stats = detector.stats();
  return res;
}

}  // namespace dynfly::bench

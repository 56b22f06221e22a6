// Scoring the moving-point detector on a recorded sequence (spec 20 section 1).
//
// Every frame of the sequence goes through the detector in order (points in S, the pose of
// poses.txt, the stamp of times.txt); its labels are scored against the ground-truth labels:
// the moving class's IoU = TP / (TP + FP + FN), precision TP / (TP + FP) and recall
// TP / (TP + FN), summed over the sequence, for both the point-out and the frame-out labels.
// Detection delay: per object (instance of the moving truth labels), the time from the first
// frame with one of its points labelled moving in the truth (since 2026-12-25 the truth says
// moving only while the object moves: a ball held in view counts from its throw) to the first
// frame where one of those points is labelled moving
// (by the selected labels); averaged over the objects that were detected, with the objects
// never detected counted separately; a second delay starts when the object first shows
// visible_points returns.
#pragma once

#include <string>
#include <vector>

#include "dynfly/detect/detector.hpp"

namespace dynfly::bench {

struct DetectEvalOptions {
  std::string preset = "auto";  // a DetectorOptions preset; auto: from sequence.json's sensor
  std::string mode = "frame";   // frame | point: the labels written and scored as the headline
  std::string out_dir;          // write predicted labels here (NNNNNN.label) if not empty
  std::vector<std::string> overrides;  // "key=value" changes to the preset's fields
  int visible_points = 20;             // the second delay starts at the first frame with this many returns
};

struct MovingScore {
  std::uint64_t tp = 0, fp = 0, fn = 0;
  double iou = 0.0, precision = 0.0, recall = 0.0;
};

struct DetectEvalResult {
  std::string preset;
  std::string mode;
  std::size_t frames = 0;
  std::size_t points = 0;
  std::size_t moving_points = 0;       // true moving points
  MovingScore score;                   // the selected mode's labels
  MovingScore point_out;
  MovingScore frame_out;
  double false_positive_rate = 0.0;    // FP / true static points (selected mode)
  double ms_per_frame_median = 0.0;
  double ms_per_frame_p99 = 0.0;
  double us_per_point = 0.0;           // total detector time / points
  double detection_delay_s = 0.0;      // mean over detected objects
  double detection_delay_frames = 0.0;
  double detection_delay_max_s = 0.0;
  // The same from the first frame where the object has at least visible_points returns (an
  // object entering the view edge-on, or at the range limit, shows a handful of points first).
  double detection_delay_visible_s = 0.0;
  double detection_delay_visible_frames = 0.0;
  std::size_t objects = 0;             // objects with at least one returned point
  std::size_t objects_detected = 0;
  double memory_mb = 0.0;              // detector's MemoryBytes at the end
  detect::DetectorStats stats;
};

// Throws dynfly::Error for an unreadable sequence, one without labels, an unknown preset or a
// frame the detector refuses.
DetectEvalResult EvaluateDetection(const std::string& sequence_dir, const DetectEvalOptions& options);

// The preset named in the sequence's sequence.json ("sensor"), or throws naming the file.
std::string PresetOfSequence(const std::string& sequence_dir);

// The detector options for a sequence: with preset "auto", DetectorOptionsFor (trial.hpp) its
// sensor as sequence.json describes it (the type, and the range and view where the recording
// wrote them: "sensor_range_m", "sensor_fov_deg" or "sensor_elevation_deg"; recordings from
// before 2026-12-25 have the type's defaults); else the named preset as it is.
detect::DetectorOptions DetectorOptionsOfSequence(const std::string& sequence_dir, const std::string& preset);

MovingScore Score(std::uint64_t tp, std::uint64_t fp, std::uint64_t fn);

}  // namespace dynfly::bench

// Scoring the tracker on a recorded sequence against its objects.csv (spec 20 section 2).
//
// Each frame's moving points (from the ground-truth labels, or from a detector's labels) go
// to the tracker in the world frame. Confirmed tracks are matched to the visible true objects
// (at least min_visible_points returns labelled moving in the truth: an object at rest is not
// visible to the score, since 2026-12-25) by optimal assignment on center distance within
// match_gate_m. Scored:
// - id_switches: a true object matched to a different track than the last time it was
//   matched; those while another object is within crossing_distance_m are crossings;
// - missed_objects: objects visible in at least min_visible_frames frames never matched;
// - false_tracks: confirmed tracks never matched to any object;
// - prediction error at each horizon: |track prediction(t + h) - true position(t + h)| over
//   matched pairs, by the true motion: constant_velocity (the true velocity is the same over
//   [t - settle_s, t + h]), free_fall (vertical acceleration -g and level velocity unchanged
//   over [t - settle_s, t + h]), recovering (one of the two over [t, t + h], but the motion
//   changed within settle_s before t: the fit is still forgetting a reversal or a release),
//   maneuver (the motion changes within [t, t + h], e.g. a reversal or a landing: not
//   predictable, reported separately).
#pragma once

#include <map>
#include <string>
#include <vector>

#include "dynfly/track/tracker.hpp"

namespace dynfly::bench {

struct TrackEvalOptions {
  std::string labels = "truth";          // truth | detector
  std::string detector_preset = "auto";  // the sensor's DetectorOptions preset (detector, field of view), auto from sequence.json
  bool sensor_view = true;               // give the tracker the sensor's field of view (from the preset)
  track::TrackerOptions tracker;
  int min_visible_points = 8;            // an object with fewer returns is not visible this frame
  int min_visible_frames = 5;            // an object visible fewer frames cannot be missed
  double match_gate_m = 1.0;             // track-to-object matching gate on center distance
  double crossing_distance_m = 1.5;      // objects closer than this are crossing
  double settle_s = 0.3;                 // time after a change of true velocity counted as recovering
  std::vector<double> horizons_s{0.5, 1.0, 1.5};
};

struct ErrorStats {
  std::size_t count = 0;
  double mean_m = 0.0;
  double p95_m = 0.0;
  double max_m = 0.0;
};

struct TrackEvalResult {
  std::size_t frames = 0;
  std::size_t objects = 0;             // objects visible at least min_visible_frames frames
  std::size_t tracks_confirmed = 0;
  std::size_t id_switches = 0;
  std::size_t id_switches_outside_crossings = 0;
  std::size_t missed_objects = 0;
  std::size_t false_tracks = 0;
  double matched_fraction = 0.0;       // visible object-frames with a matched confirmed track
  // class -> horizon (as "0.5") -> error statistics
  std::map<std::string, std::map<std::string, ErrorStats>> prediction_error;
  double ms_per_frame_median = 0.0;
  double ms_per_frame_p99 = 0.0;
};

// Throws dynfly::Error for an unreadable sequence or one without objects.csv (or, with truth
// labels, without labels/). With detector labels the detector's frame-out labels select the
// moving points; its time is not counted in ms_per_frame.
TrackEvalResult EvaluateTracking(const std::string& sequence_dir, const TrackEvalOptions& options);

}  // namespace dynfly::bench

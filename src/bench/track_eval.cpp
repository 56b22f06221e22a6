#include "dynfly/bench/track_eval.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <set>

#include <memory>
#include "dynfly/bench/detect_eval.hpp"
#include "dynfly/core/stats.hpp"
#include "dynfly/core/time.hpp"
#include "dynfly/io/sequence.hpp"

namespace dynfly::bench {
namespace {

// True states of one object over the sequence, frame-indexed.
struct ObjectTrack {
  std::uint32_t id = 0;
  std::vector<const io::ObjectRecord*> by_frame;  // null where absent
};

// Free fall from `prev` to `r`: vertical acceleration -g (within 0.5 m/s^2), level velocity unchanged.
bool Falling(const io::ObjectRecord& prev, const io::ObjectRecord& r) {
  const double dt = r.t_s - prev.t_s;
  const double az = dt > 0.0 ? (r.v_W.z() - prev.v_W.z()) / dt : 0.0;
  return std::abs(az + kGravityMps2) <= 0.5 && (r.v_W.head<2>() - prev.v_W.head<2>()).norm() <= 0.05;
}

std::string HorizonKey(double h) {
  char buf[16];
  std::snprintf(buf, sizeof(buf), "%.1f", h);
  return buf;
}

ErrorStats Summarize(std::vector<double> e) {
  ErrorStats s;
  s.count = e.size();
  if (e.empty()) return s;
  double sum = 0.0;
  for (double x : e) sum += x;
  s.mean_m = sum / static_cast<double>(e.size());
  s.max_m = *std::max_element(e.begin(), e.end());
  s.p95_m = Quantile(std::move(e), 0.95);
  return s;
}

}  // namespace

TrackEvalResult EvaluateTracking(const std::string& sequence_dir, const TrackEvalOptions& options) {
  if (options.labels != "truth" && options.labels != "detector") {
    throw Error("eval-track: labels must be truth or detector, got '" + options.labels + "'");
  }
  const bool use_detector = options.labels == "detector";
  const io::SequenceReader seq(sequence_dir);
  if (!seq.has_labels()) throw Error("sequence " + sequence_dir + ": no labels/ folder to take the moving points from");
  std::unique_ptr<detect::MovingPointDetector> detector;
  detect::FrameLabels detected;
  // The sensor's preset gives the detector (with detector labels) and the field of view that
  // tells the tracker which clusters the border of the view cuts.
  const detect::DetectorOptions sensor_options = DetectorOptionsOfSequence(sequence_dir, options.detector_preset);
  if (use_detector) detector = std::make_unique<detect::MovingPointDetector>(sensor_options);
  track::SensorView view;
  view.fov = options.sensor_view ? detect::SensorFieldOfView(sensor_options) : FieldOfView{};
  if (seq.objects().empty()) throw Error("sequence " + sequence_dir + ": no objects.csv to score against");
  const std::size_t frames = seq.size();

  std::map<std::uint32_t, ObjectTrack> truth;
  for (const io::ObjectRecord& r : seq.objects()) {
    if (r.frame >= frames) continue;
    ObjectTrack& o = truth[r.id];
    o.id = r.id;
    o.by_frame.resize(frames, nullptr);
    if (r.exists) o.by_frame[r.frame] = &r;
  }
  const auto state_at = [&](const ObjectTrack& o, std::size_t f) { return f < frames ? o.by_frame[f] : nullptr; };

  track::Tracker tracker(options.tracker);
  TrackEvalResult res;
  res.frames = frames;
  std::vector<double> frame_ms;
  std::map<std::uint32_t, std::uint32_t> last_track_of;   // object -> track
  std::map<std::uint32_t, int> visible_frames, matched_frames;
  std::set<std::uint32_t> confirmed_ids, matched_track_ids;
  std::map<std::string, std::map<std::string, std::vector<double>>> errors;
  std::size_t visible_object_frames = 0;
  std::size_t matched_object_frames = 0;
  track::HungarianSolver matcher;
  std::vector<Eigen::Vector3f> points;
  std::vector<Eigen::Vector3f> static_points;  // the frame's other points: occluders for the tracker

  for (std::size_t f = 0; f < frames; ++f) {
    const io::SequenceFrame frame = seq.Read(f);
    points.clear();
    static_points.clear();
    std::map<std::uint32_t, int> returns;
    if (use_detector) {
      detector->Detect(frame.stamp_s, frame.T_WS, frame.points, detected)
          .ThrowIfError("eval-track: detector at frame " + std::to_string(f));
    }
    for (std::size_t k = 0; k < frame.points.size(); ++k) {
      const bool truth_moving = io::IsMovingLabel(frame.labels[k]);
      if (truth_moving) ++returns[io::LabelInstance(frame.labels[k])];
      const bool moving = use_detector ? detected.frame_out[k] == PointLabel::kDynamic : truth_moving;
      const Eigen::Vector3d p_W = frame.T_WS * frame.points[k].xyz().cast<double>();
      (moving ? points : static_points).push_back(p_W.cast<float>());
    }
    view.static_points_W = options.sensor_view ? &static_points : nullptr;
    const SteadyTimer timer;
    view.T_WS = frame.T_WS;
    tracker.Update(frame.stamp_s, points, &frame.T_WS.p, &view).ThrowIfError("eval-track frame " + std::to_string(f));
    frame_ms.push_back(timer.ElapsedMs());

    // Visible objects this frame and confirmed tracks.
    std::vector<const io::ObjectRecord*> visible;
    for (auto& [id, o] : truth) {
      const io::ObjectRecord* r = state_at(o, f);
      if (r != nullptr && returns[id] >= options.min_visible_points) {
        visible.push_back(r);
        ++visible_frames[id];
      }
    }
    std::vector<const TrackedObstacle*> confirmed;
    for (const TrackedObstacle& t : tracker.tracks()) {
      if (tracker.IsConfirmed(t)) {
        confirmed.push_back(&t);
        confirmed_ids.insert(t.id);
      }
    }
    visible_object_frames += visible.size();
    Eigen::MatrixXd cost(static_cast<Eigen::Index>(visible.size()), static_cast<Eigen::Index>(confirmed.size()));
    for (std::size_t i = 0; i < visible.size(); ++i)
      for (std::size_t j = 0; j < confirmed.size(); ++j) cost(i, j) = (visible[i]->p_W - confirmed[j]->box.center_W).norm();
    const track::Assignment& a = matcher.Solve(cost, options.match_gate_m);
    for (std::size_t i = 0; i < visible.size(); ++i) {
      const int j = a.row_to_col[i];
      if (j < 0) continue;
      const io::ObjectRecord& obj = *visible[i];
      const TrackedObstacle& tr = *confirmed[static_cast<std::size_t>(j)];
      ++matched_object_frames;
      ++matched_frames[obj.id];
      matched_track_ids.insert(tr.id);
      const auto last = last_track_of.find(obj.id);
      if (last != last_track_of.end() && last->second != tr.id) {
        ++res.id_switches;
        bool crossing = false;
        for (auto& [other_id, other] : truth) {
          const io::ObjectRecord* r = state_at(other, f);
          if (other_id != obj.id && r != nullptr && (r->p_W - obj.p_W).norm() < options.crossing_distance_m) crossing = true;
        }
        if (!crossing) ++res.id_switches_outside_crossings;
      }
      last_track_of[obj.id] = tr.id;

      // Prediction errors, classified by the true motion over [t, t + h].
      const ObjectTrack& ot = truth.at(obj.id);
      for (double h : options.horizons_s) {
        const double t_target = frame.stamp_s + h;
        std::size_t g = f;
        while (g + 1 < frames && seq.stamp_s(g + 1) <= t_target + 1e-9) ++g;
        if (g + 1 >= frames && seq.stamp_s(g) < t_target - 1e-6) break;  // beyond the sequence
        const io::ObjectRecord* future = state_at(ot, g);
        if (future == nullptr) continue;
        bool constant = true;
        bool falling = true;
        for (std::size_t k = f; k <= g; ++k) {
          const io::ObjectRecord* r = state_at(ot, k);
          if (r == nullptr) {
            constant = falling = false;
            break;
          }
          if ((r->v_W - obj.v_W).norm() > 0.05) constant = false;
          if (k > f && !Falling(*state_at(ot, k - 1), *r)) falling = false;
        }
        falling = falling && g > f;
        // Settled: the same motion held over [t - settle_s, t] too, so the fit has had the
        // time to forget what came before (a reversal, a release).
        bool settled = constant || falling;
        for (std::size_t k = f; settled && k > 0 && seq.stamp_s(k - 1) >= frame.stamp_s - options.settle_s - 1e-9; --k) {
          const io::ObjectRecord* r = state_at(ot, k - 1);
          const io::ObjectRecord* next = state_at(ot, k);
          settled = r != nullptr && (constant ? (r->v_W - obj.v_W).norm() <= 0.05 : Falling(*r, *next));
        }
        const char* cls = !(constant || falling) ? "maneuver"
                          : !settled             ? "recovering"
                          : constant             ? "constant_velocity"
                                                 : "free_fall";
        // The true position at exactly t + h: extrapolated from frame g (the last at or before
        // t + h) with its velocity; frames are 1/30 or 1/10 s apart.
        Eigen::Vector3d p_true = future->p_W + future->v_W * (t_target - future->t_s);
        errors[cls][HorizonKey(h)].push_back((tr.prediction.Position(t_target) - p_true).norm());
      }
    }
  }
  for (const auto& [id, n] : visible_frames) {
    if (n < options.min_visible_frames) continue;
    ++res.objects;
    if (matched_frames[id] == 0) ++res.missed_objects;
  }
  res.tracks_confirmed = confirmed_ids.size();
  for (std::uint32_t id : confirmed_ids) res.false_tracks += matched_track_ids.count(id) == 0 ? 1 : 0;
  res.matched_fraction = visible_object_frames > 0 ? static_cast<double>(matched_object_frames) / visible_object_frames : 0.0;
  for (auto& [cls, by_h] : errors)
    for (auto& [h, e] : by_h) res.prediction_error[cls][h] = Summarize(std::move(e));
  res.ms_per_frame_median = Quantile(frame_ms, 0.5);
  res.ms_per_frame_p99 = Quantile(frame_ms, 0.99);
  return res;
}

}  // namespace dynfly::bench

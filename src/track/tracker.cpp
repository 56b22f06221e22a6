#include "dynfly/track/tracker.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include <Eigen/Dense>

#include "dynfly/core/geometry.hpp"

namespace dynfly::track {

Status TrackerOptions::Validate() const {
  Status s = check::First({check::Positive("voxel_m", voxel_m), check::Positive("cluster_eps_m", cluster_eps_m), check::Positive("gate_m", gate_m),
                           check::NonNegative("size_weight", size_weight), check::Positive("max_coast_s", max_coast_s),
                           check::Positive("fit_window_s", fit_window_s), check::NonNegative("fit_time_constant_s", fit_time_constant_s),
                           check::Positive("free_fall_tolerance_mps2", free_fall_tolerance_mps2),
                           check::NonNegative("min_free_fall_span_s", min_free_fall_span_s),
                           check::Positive("maneuver_threshold_m", maneuver_threshold_m),
                           check::InRange("size_smoothing", size_smoothing, 0.0, 1.0),
                           check::NonNegative("max_depth_completion_m", max_depth_completion_m)});
  if (!s.ok()) return s;
  if (cluster_min_points < 1) return Status::Invalid("cluster_min_points must be >= 1, got " + std::to_string(cluster_min_points));
  if (min_cluster_points < 1) return Status::Invalid("min_cluster_points must be >= 1, got " + std::to_string(min_cluster_points));
  if (confirm_detections < 1) return Status::Invalid("confirm_detections must be >= 1, got " + std::to_string(confirm_detections));
  if (maneuver_keep < 0) return Status::Invalid("maneuver_keep must be >= 0, got " + std::to_string(maneuver_keep));
  return Status::Ok();
}

Tracker::Tracker(const TrackerOptions& options) : options_(options) { options_.Validate().ThrowIfError("tracker"); }

void Tracker::Fit(const std::deque<std::pair<double, Eigen::Vector3d>>& history, const TrackerOptions& options,
                  PolynomialTrajectory& prediction, MotionClass& motion, const std::deque<int>* support) {
  const int n = static_cast<int>(history.size());
  prediction = PolynomialTrajectory{};
  motion = MotionClass::kUnknown;
  if (n == 0) return;
  const double t_ref = history.back().first;
  prediction.t0_s = t_ref;
  const double span = t_ref - history.front().first;
  if (n == 1 || span <= 1e-9) {
    prediction.coeffs[0] = history.back().second;
    return;
  }
  // Weighted least squares in tau = t - t_ref (well conditioned around the newest sample);
  // weights exp(tau / fit_time_constant_s) favour recent samples, so a biased start of the
  // window (an object entering the view) fades instead of lasting the whole window.
  Eigen::MatrixXd A(n, 3);
  Eigen::MatrixXd Y(n, 3);
  const bool weigh_support = support != nullptr && static_cast<int>(support->size()) == n;
  const int max_support = weigh_support ? std::max(1, *std::max_element(support->begin(), support->end())) : 1;
  for (int k = 0; k < n; ++k) {
    const double tau = history[k].first - t_ref;
    double w2 = options.fit_time_constant_s > 0.0 ? std::exp(tau / options.fit_time_constant_s) : 1.0;
    if (weigh_support) w2 *= std::sqrt(static_cast<double>((*support)[k]) / max_support);
    const double w = std::sqrt(w2);
    A(k, 0) = w;
    A(k, 1) = w * tau;
    A(k, 2) = w * tau * tau;
    Y.row(k) = w * history[k].second.transpose();
  }
  const double half_g = 0.5 * kGravityMps2;
  bool free_fall = false;
  if (n >= 4 && span >= options.min_free_fall_span_s) {
    const Eigen::Vector3d cz = A.colPivHouseholderQr().solve(Y.col(2));
    free_fall = std::abs(2.0 * cz[2] + kGravityMps2) < options.free_fall_tolerance_mps2;
  }
  const Eigen::MatrixXd L = A.leftCols<2>();
  const auto qr = L.colPivHouseholderQr();
  Eigen::MatrixXd rhs = Y;
  if (free_fall) {
    // z = a + b tau - g/2 tau^2: fit a, b to z + g/2 tau^2.
    rhs.col(2) += half_g * A.col(2);
  }
  const Eigen::MatrixXd C = qr.solve(rhs);  // 2 x 3: rows a (position at t_ref) and b (velocity)
  prediction.coeffs[0] = C.row(0).transpose();
  prediction.coeffs[1] = C.row(1).transpose();
  prediction.coeffs[2] = free_fall ? Eigen::Vector3d(0.0, 0.0, -half_g) : Eigen::Vector3d::Zero();
  motion = free_fall ? MotionClass::kFreeFall : MotionClass::kConstantVelocity;
}

void Tracker::Cluster(const std::vector<Eigen::Vector3f>& points, const Eigen::Vector3d* sensor_origin_W) {
  detections_.clear();
  // Thin to one representative per voxel: sort the points by voxel key.
  const double inv = 1.0 / options_.voxel_m;
  voxel_cell_.resize(points.size());
  for (std::size_t i = 0; i < points.size(); ++i) voxel_cell_[i] = CellOfPoint(points[i], inv);
  CellPacker packer;
  const bool packed = packer.Fit(voxel_cell_);  // false only for a frame wider than 2^21 voxels
  keyed_.resize(points.size());
  for (std::size_t i = 0; i < points.size(); ++i) {
    const CellIndex& c = voxel_cell_[i];
    keyed_[i] = {packed ? packer.Key(c.x, c.y, c.z) : 0, static_cast<int>(i)};
  }
  if (packed) {
    std::sort(keyed_.begin(), keyed_.end());
  } else {
    std::sort(keyed_.begin(), keyed_.end(), [&](const auto& a, const auto& b) {
      return voxel_cell_[a.second] < voxel_cell_[b.second] || (voxel_cell_[a.second] == voxel_cell_[b.second] && a.second < b.second);
    });
  }
  voxel_of_.resize(points.size());
  voxel_mean_.clear();
  std::vector<int> voxel_count;
  for (std::size_t k = 0; k < keyed_.size(); ++k) {
    if (k == 0 || (packed ? keyed_[k].first != keyed_[k - 1].first : voxel_cell_[keyed_[k].second] != voxel_cell_[keyed_[k - 1].second])) {
      voxel_mean_.push_back(Eigen::Vector3f::Zero());
      voxel_count.push_back(0);
    }
    const int i = keyed_[k].second;
    voxel_of_[static_cast<std::size_t>(i)] = static_cast<int>(voxel_mean_.size() - 1);
    voxel_mean_.back() += points[static_cast<std::size_t>(i)];
    ++voxel_count.back();
  }
  for (std::size_t v = 0; v < voxel_mean_.size(); ++v) voxel_mean_[v] /= static_cast<float>(voxel_count[v]);

  const int clusters = dbscan_.Run(voxel_mean_, options_.cluster_eps_m, options_.cluster_min_points, labels_);
  stats_.clusters = static_cast<std::size_t>(clusters);
  std::vector<Eigen::Vector3d> sum(clusters, Eigen::Vector3d::Zero());
  std::vector<int> count(clusters, 0);
  for (std::size_t i = 0; i < points.size(); ++i) {
    const int c = labels_[static_cast<std::size_t>(voxel_of_[i])];
    if (c < 0) continue;
    sum[c] += points[i].cast<double>();
    ++count[c];
  }
  std::vector<Eigen::Vector3d> center(clusters);
  for (int c = 0; c < clusters; ++c) center[c] = count[c] > 0 ? Eigen::Vector3d(sum[c] / count[c]) : Eigen::Vector3d::Zero();
  if (sensor_origin_W != nullptr && options_.complete_depth) {
    // Nearest depth along the view direction, and the lateral spread about the mean.
    const Eigen::Vector3d& o = *sensor_origin_W;
    std::vector<Eigen::Vector3d> dir(clusters);
    std::vector<double> front(clusters, std::numeric_limits<double>::infinity());
    std::vector<double> lateral(clusters, 0.0);
    for (int c = 0; c < clusters; ++c) {
      const Eigen::Vector3d ray = center[c] - o;
      dir[c] = ray.norm() > 1e-9 ? Eigen::Vector3d(ray.normalized()) : Eigen::Vector3d::UnitX();
    }
    for (std::size_t i = 0; i < points.size(); ++i) {
      const int c = labels_[static_cast<std::size_t>(voxel_of_[i])];
      if (c < 0) continue;
      const Eigen::Vector3d r = points[i].cast<double>() - o;
      const double depth = r.dot(dir[c]);
      front[c] = std::min(front[c], depth);
      const Eigen::Vector3d off = (r - depth * dir[c]) - (center[c] - o - (center[c] - o).dot(dir[c]) * dir[c]);
      lateral[c] = std::max(lateral[c], off.norm());
    }
    for (int c = 0; c < clusters; ++c) {
      if (count[c] == 0) continue;
      const Eigen::Vector3d rc = center[c] - o;
      const Eigen::Vector3d lateral_mean = rc - rc.dot(dir[c]) * dir[c];
      const double depth = front[c] + std::min(lateral[c], options_.max_depth_completion_m);
      center[c] = o + lateral_mean + depth * dir[c];
    }
  }
  std::vector<Eigen::Vector3d> half(clusters, Eigen::Vector3d::Zero());
  for (std::size_t i = 0; i < points.size(); ++i) {
    const int c = labels_[static_cast<std::size_t>(voxel_of_[i])];
    if (c < 0) continue;
    half[c] = half[c].cwiseMax((points[i].cast<double>() - center[c]).cwiseAbs());
  }
  for (int c = 0; c < clusters; ++c) {
    if (count[c] < options_.min_cluster_points) continue;
    detections_.push_back(Detection{Cuboid{center[c], half[c]}, count[c]});
  }
}

Status Tracker::Update(double t_s, const std::vector<Eigen::Vector3f>& dynamic_points_W,
                       const Eigen::Vector3d* sensor_origin_W) {
  if (!std::isfinite(t_s)) return Status::Invalid("tracker: time is not finite");
  if (t_s < last_t_s_) {
    return Status::Invalid("tracker: time goes backwards (" + FormatFieldValue(t_s) + " after " + FormatFieldValue(last_t_s_) + ")");
  }
  // Cell indices are ints: coordinates must stay within 1e9 cells of the origin.
  const double reach = 1e9 * std::min(options_.voxel_m, options_.cluster_eps_m / std::sqrt(3.0));
  for (std::size_t i = 0; i < dynamic_points_W.size(); ++i) {
    if (!dynamic_points_W[i].allFinite()) return Status::Invalid("tracker: point " + std::to_string(i) + " is not finite");
    if (dynamic_points_W[i].cwiseAbs().maxCoeff() > reach) {
      return Status::Invalid("tracker: point " + std::to_string(i) + " is farther than " + FormatFieldValue(reach) +
                             " m from the world origin on an axis");
    }
  }
  if (sensor_origin_W != nullptr && !sensor_origin_W->allFinite()) return Status::Invalid("tracker: sensor origin is not finite");
  // The clustering grid packs 2^21 cells per axis: refuse a frame wider than that up front.
  if (!dynamic_points_W.empty()) {
    Eigen::Vector3f lo = dynamic_points_W.front();
    Eigen::Vector3f hi = lo;
    for (const Eigen::Vector3f& p : dynamic_points_W) {
      lo = lo.cwiseMin(p);
      hi = hi.cwiseMax(p);
    }
    const double span = (hi - lo).cast<double>().maxCoeff();
    const double max_span = ((1 << 21) - 16) * (options_.cluster_eps_m / std::sqrt(3.0));
    if (span > max_span) {
      return Status::Invalid("tracker: the frame's dynamic points span " + FormatFieldValue(span) + " m, more than " +
                             FormatFieldValue(max_span) + " m");
    }
  }
  last_t_s_ = t_s;
  stats_ = TrackerStats{};
  stats_.points = dynamic_points_W.size();
  try {
    Cluster(dynamic_points_W, sensor_origin_W);
  } catch (const Error& e) {
    return Status::Invalid(std::string("tracker: ") + e.what());  // a frame too wide to cluster
  }
  stats_.detections = detections_.size();

  // Tracks unseen for too long expire before matching, so a gap without frames cannot bring
  // an expired track back.
  RemoveTracks([&](const TrackedObstacle& tr) { return t_s - tr.last_seen_s > options_.max_coast_s; });
  const std::size_t T = tracks_.size();
  const std::size_t D = detections_.size();
  cost_.resize(static_cast<Eigen::Index>(T), static_cast<Eigen::Index>(D));
  std::vector<Eigen::Vector3d> predicted(T);
  for (std::size_t i = 0; i < T; ++i) {
    predicted[i] = tracks_[i].prediction.Position(t_s);
    for (std::size_t j = 0; j < D; ++j) {
      cost_(i, j) = (predicted[i] - detections_[j].box.center_W).norm() +
                    options_.size_weight * (tracks_[i].box.half_size - detections_[j].box.half_size).norm();
    }
  }
  const Assignment& a = hungarian_.Solve(cost_, options_.gate_m);
  stats_.matched = static_cast<std::size_t>(a.matched);

  for (std::size_t i = 0; i < T; ++i) {
    TrackedObstacle& tr = tracks_[i];
    auto& hist = histories_[i];
    auto& sup = supports_[i];
    const int j = a.row_to_col[i];
    if (j < 0) {
      // Coasting: carried by its prediction; removed once unseen for too long.
      tr.box.center_W = predicted[i];
      continue;
    }
    const Detection& d = detections_[static_cast<std::size_t>(j)];
    // A restart needs a velocity to deviate from: with one sample the prediction is just the
    // last position, and a fast object would otherwise be restarted every frame.
    if (hist.size() >= 2 && (d.box.center_W - predicted[i]).norm() > options_.maneuver_threshold_m &&
        static_cast<int>(hist.size()) > options_.maneuver_keep) {
      hist.erase(hist.begin(), hist.end() - options_.maneuver_keep);
      sup.erase(sup.begin(), sup.end() - options_.maneuver_keep);
    }
    hist.emplace_back(t_s, d.box.center_W);
    sup.push_back(d.points);
    while (!hist.empty() && t_s - hist.front().first > options_.fit_window_s) {
      hist.pop_front();
      sup.pop_front();
    }
    Fit(hist, options_, tr.prediction, tr.motion, &sup);
    tr.box.center_W = d.box.center_W;
    tr.box.half_size = (1.0 - options_.size_smoothing) * tr.box.half_size + options_.size_smoothing * d.box.half_size;
    tr.v_W = tr.prediction.Velocity(t_s);
    tr.last_seen_s = t_s;
    ++tr.detections;
  }
  for (std::size_t j = 0; j < D; ++j) {
    if (a.col_to_row[j] >= 0) continue;
    TrackedObstacle tr;
    tr.id = next_id_++;
    tr.box = detections_[j].box;
    tr.last_seen_s = t_s;
    tr.detections = 1;
    tr.prediction.t0_s = t_s;
    tr.prediction.coeffs[0] = tr.box.center_W;
    tracks_.push_back(tr);
    histories_.push_back({{t_s, tr.box.center_W}});
    supports_.push_back({detections_[j].points});
    ++stats_.born;
  }
  return Status::Ok();
}

template <class Pred>
void Tracker::RemoveTracks(Pred&& remove) {
  std::size_t w = 0;
  for (std::size_t i = 0; i < tracks_.size(); ++i) {
    if (remove(tracks_[i])) {
      ++stats_.removed;
      continue;
    }
    if (w != i) {
      tracks_[w] = std::move(tracks_[i]);
      histories_[w] = std::move(histories_[i]);
      supports_[w] = std::move(supports_[i]);
    }
    ++w;
  }
  tracks_.resize(w);
  histories_.resize(w);
  supports_.resize(w);
}

std::vector<TrackedObstacle> Tracker::ConfirmedTracks() const {
  std::vector<TrackedObstacle> out;
  for (const TrackedObstacle& t : tracks_) {
    if (IsConfirmed(t)) out.push_back(t);
  }
  return out;
}

}  // namespace dynfly::track

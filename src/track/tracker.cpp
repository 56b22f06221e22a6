#include "dynfly/track/tracker.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <numbers>

#include <Eigen/Dense>

#include "dynfly/core/geometry.hpp"

namespace dynfly::track {

Status TrackerOptions::Validate() const {
  Status s = check::First({check::Positive("voxel_m", voxel_m), check::Positive("cluster_eps_m", cluster_eps_m),
                           check::Positive("gate_m", gate_m), check::NonNegative("reacquire_gate_m", reacquire_gate_m),
                           check::NonNegative("reacquire_speed_mps", reacquire_speed_mps),
                           check::NonNegative("size_weight", size_weight), check::Positive("max_coast_s", max_coast_s),
                           check::Positive("fit_window_s", fit_window_s),
                           check::NonNegative("fit_time_constant_s", fit_time_constant_s),
                           check::Positive("free_fall_tolerance_mps2", free_fall_tolerance_mps2),
                           check::NonNegative("min_free_fall_span_s", min_free_fall_span_s),
                           check::NonNegative("free_fall_prior_vz_mps", free_fall_prior_vz_mps),
                           check::InRange("free_fall_prior_step_fraction", free_fall_prior_step_fraction, 0.0, 1.0),
                           check::NonNegative("level_prior_s2", level_prior_s2),
                           check::Positive("maneuver_threshold_m", maneuver_threshold_m),
                           check::InRange("size_smoothing", size_smoothing, 0.0, 1.0),
                           check::NonNegative("max_depth_completion_m", max_depth_completion_m),
                           check::InRange("truncation_margin_deg", truncation_margin_deg, 0.0, 45.0),
                           check::InRange("truncated_weight", truncated_weight, 1e-6, 1.0),
                           check::InRange("occlusion_margin_deg", occlusion_margin_deg, 0.0, 10.0),
                           check::NonNegative("occlusion_depth_m", occlusion_depth_m)});
  if (!s.ok()) return s;
  if (cluster_min_points < 1) return Status::Invalid("cluster_min_points must be >= 1, got " + std::to_string(cluster_min_points));
  if (min_cluster_points < 1) return Status::Invalid("min_cluster_points must be >= 1, got " + std::to_string(min_cluster_points));
  if (confirm_detections < 1) return Status::Invalid("confirm_detections must be >= 1, got " + std::to_string(confirm_detections));
  if (min_full_views < 0) return Status::Invalid("min_full_views must be >= 0, got " + std::to_string(min_full_views));
  if (free_fall_prior_samples < 2) {
    return Status::Invalid("free_fall_prior_samples must be >= 2, got " + std::to_string(free_fall_prior_samples));
  }
  if (maneuver_keep < 0) return Status::Invalid("maneuver_keep must be >= 0, got " + std::to_string(maneuver_keep));
  return Status::Ok();
}

// A cluster as the view saw it: its frame V, its extent in V and in V's image plane (y/x and
// z/x: lo, hi, lo, hi), its nearest range and the sides it is cut on.
struct Tracker::ClusterView {
  static constexpr double kBig = std::numeric_limits<double>::infinity();
  Eigen::Matrix3d R_SV = Eigen::Matrix3d::Identity();
  Eigen::Vector3d lo_V = Eigen::Vector3d::Constant(kBig);
  Eigen::Vector3d hi_V = Eigen::Vector3d::Constant(-kBig);
  Eigen::Vector4d uv = Eigen::Vector4d(kBig, -kBig, kBig, -kBig);
  double range_min_m = kBig;
  unsigned borders = 0;
};

Tracker::Tracker(const TrackerOptions& options) : options_(options) { options_.Validate().ThrowIfError("tracker"); }

void Tracker::Fit(const std::deque<std::pair<double, Eigen::Vector3d>>& history, const TrackerOptions& options,
                  PolynomialTrajectory& prediction, MotionClass& motion, const std::deque<int>* support,
                  const std::deque<Eigen::Matrix3d>* axis_weights) {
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
  // window (an object entering the view) fades instead of lasting the whole window; times
  // sqrt(points / max points), and the sample's weight matrix.
  const bool weigh_support = support != nullptr && static_cast<int>(support->size()) == n;
  const bool weigh_axes = axis_weights != nullptr && static_cast<int>(axis_weights->size()) == n;
  const int max_support = weigh_support ? std::max(1, *std::max_element(support->begin(), support->end())) : 1;
  // Unknowns theta = (a, b): position at t_ref and velocity, 6 in all; a sample's weight is a
  // 3 x 3 information matrix W_k in W (the identity times its scalar weight unless the view
  // cut it: then less along the directions it could not measure). Normal equations:
  // sum w_k [W_k, tau W_k; tau W_k, tau^2 W_k] theta = sum w_k [W_k y_k; tau W_k y_k].
  Eigen::Matrix<double, 6, 6> M = Eigen::Matrix<double, 6, 6>::Zero();
  Eigen::Matrix<double, 6, 1> rhs = Eigen::Matrix<double, 6, 1>::Zero();
  Eigen::Matrix<double, 6, 1> rhs_fall = Eigen::Matrix<double, 6, 1>::Zero();  // z + g/2 tau^2, for the free-fall fit
  Eigen::Matrix3d Nz = Eigen::Matrix3d::Zero();  // the quadratic fit of z alone (the free-fall test)
  Eigen::Vector3d rz = Eigen::Vector3d::Zero();
  const double half_g = 0.5 * kGravityMps2;
  for (int k = 0; k < n; ++k) {
    const double tau = history[k].first - t_ref;
    double w = options.fit_time_constant_s > 0.0 ? std::exp(tau / options.fit_time_constant_s) : 1.0;
    if (weigh_support) w *= std::sqrt(static_cast<double>((*support)[k]) / max_support);
    const Eigen::Matrix3d Wk = weigh_axes ? Eigen::Matrix3d(w * (*axis_weights)[k]) : Eigen::Matrix3d(w * Eigen::Matrix3d::Identity());
    const Eigen::Vector3d& y = history[k].second;
    M.topLeftCorner<3, 3>() += Wk;
    M.topRightCorner<3, 3>() += tau * Wk;
    M.bottomRightCorner<3, 3>() += tau * tau * Wk;
    const Eigen::Vector3d Wy = Wk * y;
    rhs.head<3>() += Wy;
    rhs.tail<3>() += tau * Wy;
    const Eigen::Vector3d Wy_fall = Wk * (y + Eigen::Vector3d(0.0, 0.0, half_g * tau * tau));
    rhs_fall.head<3>() += Wy_fall;
    rhs_fall.tail<3>() += tau * Wy_fall;
    const Eigen::Vector3d q(1.0, tau, tau * tau);
    Nz += Wk(2, 2) * q * q.transpose();
    rz += Wk(2, 2) * y[2] * q;
  }
  M.bottomLeftCorner<3, 3>() = M.topRightCorner<3, 3>().transpose();
  const auto ldlt = M.ldlt();
  const Eigen::Matrix<double, 6, 1> theta = ldlt.solve(rhs);
  // The quadratic test needs 4 samples over min_free_fall_span_s (1 us of slack, so that
  // 3 frame intervals of 1/15 s count as 0.2 s); where it cannot run, the vertical speed decides.
  bool free_fall = false;
  if (n >= 4 && span >= options.min_free_fall_span_s - 1e-6) {
    const Eigen::Vector3d cz = Nz.ldlt().solve(rz);
    free_fall = std::abs(2.0 * cz[2] + kGravityMps2) < options.free_fall_tolerance_mps2;
  } else if (n >= options.free_fall_prior_samples && options.free_fall_prior_vz_mps > 0.0) {
    free_fall = std::abs(theta[5]) >= options.free_fall_prior_vz_mps;
    // A rise or fall in every step, not one displaced center (a first center placed 0.17 m
    // too high, an object half in view, then two level ones fit -2.5 m/s): every step k needs
    // sign(b_z) (z_k - z_{k-1}) >= fraction * free_fall_prior_vz_mps * (t_k - t_{k-1}).
    const double min_step_mps = options.free_fall_prior_step_fraction * options.free_fall_prior_vz_mps;
    for (int k = 1; free_fall && min_step_mps > 0.0 && k < n; ++k) {
      const double dt_s = history[k].first - history[k - 1].first;
      if (dt_s <= 0.0) continue;  // the tracker's times increase; a caller's equal times say nothing
      const double step_m = std::copysign(1.0, theta[5]) * (history[k].second.z() - history[k - 1].second.z());
      free_fall = step_m >= min_step_mps * dt_s;
    }
  }
  // In free fall z = a + b tau - g/2 tau^2: (a, b) fit y + (0, 0, g/2 tau^2). At constant
  // velocity the vertical speed has the level-motion ridge (the free-fall decision above used
  // the fit without it, so a thrown ball is still told from its speed).
  Eigen::Matrix<double, 6, 1> sol = theta;
  if (free_fall) {
    sol = ldlt.solve(rhs_fall);
  } else if (options.level_prior_s2 > 0.0) {
    M(5, 5) += options.level_prior_s2;
    sol = M.ldlt().solve(rhs);
  }
  prediction.coeffs[0] = sol.head<3>();
  prediction.coeffs[1] = sol.tail<3>();
  prediction.coeffs[2] = free_fall ? Eigen::Vector3d(0.0, 0.0, -half_g) : Eigen::Vector3d::Zero();
  motion = free_fall ? MotionClass::kFreeFall : MotionClass::kConstantVelocity;
}

void Tracker::Cluster(const std::vector<Eigen::Vector3f>& points, const Eigen::Vector3d* sensor_origin_W, const SensorView* view) {
  detections_.clear();
  // Thin to one representative (the mean) per voxel: voxels found by open addressing on their
  // index, numbered in the order of their first point; O(n), no sorting.
  const float inv = static_cast<float>(1.0 / options_.voxel_m);
  int bits = 4;
  while ((std::size_t{1} << bits) < 2 * points.size()) ++bits;
  if (slot_voxel_.size() < (std::size_t{1} << bits)) slot_voxel_.assign(std::size_t{1} << bits, -1);
  while ((std::size_t{1} << bits) < slot_voxel_.size()) ++bits;  // a table kept from a larger frame
  const std::size_t mask = slot_voxel_.size() - 1;
  voxel_of_.resize(points.size());
  voxel_mean_.clear();
  voxel_cell_.clear();
  voxel_slot_.clear();
  std::vector<int> voxel_count;
  for (std::size_t i = 0; i < points.size(); ++i) {
    // In float: the voxels only thin the input, nothing depends on a point's exact voxel.
    const Eigen::Vector3f& q = points[i];
    const CellIndex c{FloorToInt(q.x() * inv), FloorToInt(q.y() * inv), FloorToInt(q.z() * inv)};
    std::size_t h = CellHash(c.x, c.y, c.z, bits);
    int v = slot_voxel_[h];
    while (v >= 0 && voxel_cell_[static_cast<std::size_t>(v)] != c) {
      h = (h + 1) & mask;
      v = slot_voxel_[h];
    }
    if (v < 0) {
      v = static_cast<int>(voxel_mean_.size());
      slot_voxel_[h] = v;
      voxel_slot_.push_back(h);
      voxel_cell_.push_back(c);
      voxel_mean_.push_back(Eigen::Vector3f::Zero());
      voxel_count.push_back(0);
    }
    voxel_of_[i] = v;
    voxel_mean_[static_cast<std::size_t>(v)] += points[i];
    ++voxel_count[static_cast<std::size_t>(v)];
  }
  for (std::size_t h : voxel_slot_) slot_voxel_[h] = -1;  // the table is empty again
  for (std::size_t v = 0; v < voxel_mean_.size(); ++v) voxel_mean_[v] /= static_cast<float>(voxel_count[v]);

  const int clusters = dbscan_.Run(voxel_mean_, options_.cluster_eps_m, options_.cluster_min_points, labels_);
  stats_.clusters = static_cast<std::size_t>(clusters);
  // Each point's cluster (-1: noise), gathered once for the passes below.
  point_label_.resize(points.size());
  for (std::size_t i = 0; i < points.size(); ++i) point_label_[i] = labels_[static_cast<std::size_t>(voxel_of_[i])];
  std::vector<Eigen::Vector3d> sum(clusters, Eigen::Vector3d::Zero());
  std::vector<int> count(clusters, 0);
  for (std::size_t i = 0; i < points.size(); ++i) {
    const int c = point_label_[i];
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
    std::vector<double> lateral2(clusters, 0.0);                 // squared
    std::vector<Eigen::Vector3d> lateral_mean(clusters);  // the mean's offset across its ray (zero by construction)
    for (int c = 0; c < clusters; ++c) {
      const Eigen::Vector3d ray = center[c] - o;
      dir[c] = ray.norm() > 1e-9 ? Eigen::Vector3d(ray.normalized()) : Eigen::Vector3d::UnitX();
      lateral_mean[c] = ray - ray.dot(dir[c]) * dir[c];
    }
    for (std::size_t i = 0; i < points.size(); ++i) {
      const int c = point_label_[i];
      if (c < 0) continue;
      const Eigen::Vector3d r = points[i].cast<double>() - o;
      const double depth = r.dot(dir[c]);
      front[c] = std::min(front[c], depth);
      lateral2[c] = std::max(lateral2[c], ((r - depth * dir[c]) - lateral_mean[c]).squaredNorm());
    }
    for (int c = 0; c < clusters; ++c) {
      if (count[c] == 0) continue;
      const double depth = front[c] + std::min(std::sqrt(lateral2[c]), options_.max_depth_completion_m);
      center[c] = o + lateral_mean[c] + depth * dir[c];
    }
  }
  // Half sizes about the centers and extents in W; with a view, each cluster's own view frame
  // V (x along the ray to its center, z the sensor's up made square to it), its extent there,
  // and the borders that cut it: the view's (a point within the margin of it) and, given the
  // frame's static points, a nearer static surface beside it.
  std::vector<Eigen::Vector3d> half(clusters, Eigen::Vector3d::Zero());
  const double big = std::numeric_limits<double>::infinity();
  std::vector<Eigen::Vector3d> lo_W(clusters, Eigen::Vector3d::Constant(big)),
      hi_W(clusters, Eigen::Vector3d::Constant(-big));
  for (std::size_t i = 0; i < points.size(); ++i) {
    const int c = point_label_[i];
    if (c < 0) continue;
    const Eigen::Vector3d p = points[i].cast<double>();
    half[c] = half[c].cwiseMax((p - center[c]).cwiseAbs());
    lo_W[c] = lo_W[c].cwiseMin(p);
    hi_W[c] = hi_W[c].cwiseMax(p);
  }
  const bool with_view = view != nullptr && view->fov.kind != FieldOfView::Kind::kUnbounded;
  std::vector<ClusterView> cv(with_view ? clusters : 0);
  if (with_view) ViewClusters(points, center, count, *view, cv);
  for (int c = 0; c < clusters; ++c) {
    if (count[c] < options_.min_cluster_points) continue;
    Detection d{Cuboid{center[c], half[c]}, count[c]};
    d.lo_W = lo_W[c];
    d.hi_W = hi_W[c];
    if (with_view) {
      d.borders = cv[c].borders;
      d.R_WV = view->T_WS.R() * cv[c].R_SV;
      d.lo_V = cv[c].lo_V;
      d.hi_V = cv[c].hi_V;
    }
    detections_.push_back(d);
  }
}

void Tracker::ViewClusters(const std::vector<Eigen::Vector3f>& points, const std::vector<Eigen::Vector3d>& center,
                           const std::vector<int>& count, const SensorView& view, std::vector<ClusterView>& cv) {
  const auto clusters = static_cast<int>(cv.size());
  const Eigen::Matrix3d R_SW = view.T_WS.R().transpose();
  const Eigen::Vector3d& o = view.T_WS.p;
  const bool pinhole = view.fov.kind == FieldOfView::Kind::kPinhole;
  for (int c = 0; c < clusters; ++c) {
    const Eigen::Vector3d ray = R_SW * (center[c] - o);
    const Eigen::Vector3d x = ray.norm() > 1e-9 ? Eigen::Vector3d(ray.normalized()) : Eigen::Vector3d::UnitX();
    // Up made square to x (the sensor's x when looking exactly straight up or down).
    const Eigen::Vector3d up = std::abs(x.z()) < 1.0 - 1e-9 ? Eigen::Vector3d::UnitZ() : Eigen::Vector3d::UnitX();
    const Eigen::Vector3d z = (up - up.dot(x) * x).normalized();
    cv[c].R_SV.col(0) = x;
    cv[c].R_SV.col(1) = z.cross(x);
    cv[c].R_SV.col(2) = z;
  }
  const ViewBorderTest border(view.fov, options_.truncation_margin_deg * (std::numbers::pi / 180.0));
  for (std::size_t i = 0; i < points.size(); ++i) {
    const int c = point_label_[i];
    if (c < 0) continue;
    ClusterView& v = cv[c];
    const Eigen::Vector3d d_S = R_SW * (points[i].cast<double>() - o);
    // The view's borders in V: a pinhole's sides of the image are its own axes' (V turns with
    // the ray, so they stay about the same); a spherical view's elevation limits are below and above.
    const unsigned b = border.Borders(d_S);
    v.borders |= pinhole ? b
                         : ((b & ViewBorderTest::kBelow) != 0 ? unsigned{ViewBorderTest::kMinusZ} : 0U) |
                               ((b & ViewBorderTest::kAbove) != 0 ? unsigned{ViewBorderTest::kPlusZ} : 0U);
    const Eigen::Vector3d d_V = v.R_SV.transpose() * d_S;
    v.lo_V = v.lo_V.cwiseMin(d_V);
    v.hi_V = v.hi_V.cwiseMax(d_V);
    if (d_V.x() > 1e-3) {
      const double u = d_V.y() / d_V.x();
      const double w = d_V.z() / d_V.x();
      v.uv = Eigen::Vector4d(std::min(v.uv[0], u), std::max(v.uv[1], u), std::min(v.uv[2], w), std::max(v.uv[3], w));
      v.range_min_m = std::min(v.range_min_m, d_S.norm());
    }
  }
  if (view.static_points_W == nullptr || options_.occlusion_margin_deg <= 0.0 || clusters == 0) return;
  // Occlusion: a static point nearer than a cluster by occlusion_depth_m, within
  // occlusion_margin_deg beside its extent (in V's image plane), cuts it on that side. The
  // ground in front of an object standing on it cuts it below: its center is then placed from
  // its top (keeping that cut scored better on the forest recordings than leaving out the
  // points below the object's lowest one, docs/track.md). O(static points x clusters), most
  // rejected by range or by a cone test.
  const double margin = std::tan(options_.occlusion_margin_deg * (std::numbers::pi / 180.0));
  // The clusters to test, in W and in float: V's axes, the squared range a point must be
  // nearer than, and the squared cosine of the cone around x of V holding the cluster's extent
  // plus the margin.
  struct Probe {
    int c;
    Eigen::Vector3f x, y, z;
    float range2_lim, cos2;  // [m^2], [-]
  };
  std::vector<Probe> probes;
  const Eigen::Matrix3d R_WS = view.T_WS.R();
  for (int c = 0; c < clusters; ++c) {
    const ClusterView& v = cv[c];
    const double range_lim_m = v.range_min_m - options_.occlusion_depth_m;
    if (count[c] < options_.min_cluster_points || !(range_lim_m > 0.0) ||
        !(v.range_min_m < std::numeric_limits<double>::infinity()))
      continue;
    const double tu = std::max(std::abs(v.uv[0]), std::abs(v.uv[1])) + margin;
    const double tw = std::max(std::abs(v.uv[2]), std::abs(v.uv[3])) + margin;
    const Eigen::Matrix3d R_WV = R_WS * v.R_SV;
    probes.push_back({c, R_WV.col(0).cast<float>(), R_WV.col(1).cast<float>(), R_WV.col(2).cast<float>(),
                      static_cast<float>(range_lim_m * range_lim_m),
                      static_cast<float>(1.0 / (1.0 + tu * tu + tw * tw))});
  }
  if (probes.empty()) return;
  // The points relative to the sensor, as arrays, then one pass per cluster that the compiler
  // vectorizes (range and cone tests into a mask); only the few points in the cone are looked at.
  const std::vector<Eigen::Vector3f>& statics = *view.static_points_W;
  const std::size_t n = statics.size();
  occ_.dx.resize(n);
  occ_.dy.resize(n);
  occ_.dz.resize(n);
  occ_.r2.resize(n);
  occ_.mask.resize(n);
  const float ox = static_cast<float>(o.x()), oy = static_cast<float>(o.y()), oz = static_cast<float>(o.z());
  float* dx = occ_.dx.data();
  float* dy = occ_.dy.data();
  float* dz = occ_.dz.data();
  float* r2 = occ_.r2.data();
  std::uint8_t* mask = occ_.mask.data();
  for (std::size_t i = 0; i < n; ++i) {
    dx[i] = statics[i].x() - ox;
    dy[i] = statics[i].y() - oy;
    dz[i] = statics[i].z() - oz;
    r2[i] = dx[i] * dx[i] + dy[i] * dy[i] + dz[i] * dz[i];
  }
  for (const Probe& p : probes) {
    const float ax = p.x.x(), ay = p.x.y(), az = p.x.z(), range2_lim = p.range2_lim, cos2 = p.cos2;
    for (std::size_t i = 0; i < n; ++i) {
      const float x = ax * dx[i] + ay * dy[i] + az * dz[i];
      // Not finite points fail every comparison.
      mask[i] = static_cast<std::uint8_t>((r2[i] < range2_lim) & (x > 0.0F) & (x * x >= cos2 * r2[i]));
    }
    ClusterView& v = cv[p.c];
    for (std::size_t i = 0; i < n; ++i) {
      if (i + 8 <= n && i % 8 == 0) {  // eight at a time where none is set (most)
        std::uint64_t word = 0;
        std::memcpy(&word, mask + i, 8);
        if (word == 0) {
          i += 7;
          continue;
        }
      }
      if (mask[i] == 0) continue;
      const Eigen::Vector3f d(dx[i], dy[i], dz[i]);
      const double x = p.x.dot(d);
      const double u = p.y.dot(d) / x;
      const double w = p.z.dot(d) / x;
      const bool in_u = u >= v.uv[0] && u <= v.uv[1];
      const bool in_w = w >= v.uv[2] && w <= v.uv[3];
      if (in_w && u > v.uv[1] && u <= v.uv[1] + margin) v.borders |= ViewBorderTest::kPlusY;
      if (in_w && u < v.uv[0] && u >= v.uv[0] - margin) v.borders |= ViewBorderTest::kMinusY;
      if (in_u && w > v.uv[3] && w <= v.uv[3] + margin) v.borders |= ViewBorderTest::kPlusZ;
      if (in_u && w < v.uv[2] && w >= v.uv[2] - margin) v.borders |= ViewBorderTest::kMinusZ;
    }
  }
}

namespace {

// The sides of V's axis (1: y, 2: z) a cut detection is cut on.
struct CutSides {
  bool plus = false, minus = false;
  bool OneSided() const { return plus != minus; }
};
CutSides CutAlong(unsigned borders, int axis) {
  return {(borders & (axis == 1 ? ViewBorderTest::kPlusY : ViewBorderTest::kPlusZ)) != 0,
          (borders & (axis == 1 ? ViewBorderTest::kMinusY : ViewBorderTest::kMinusZ)) != 0};
}

}  // namespace

Eigen::Vector3d Tracker::AnchoredCenter(const Anchor& a, const Eigen::Vector3d& half_size_W) {
  // The track's half size along V's axes: the support of the ellipsoid inscribed in its box
  // (exact for a round object at any yaw; the box's own support would grow to 1.41 r for a
  // sphere seen at 45 degrees to W's axes).
  const Eigen::Vector3d H_V = (a.R_WV.transpose().cwiseAbs2() * half_size_W.cwiseAbs2()).cwiseSqrt();
  Eigen::Vector3d c_V = a.c_V;
  for (int axis = 1; axis <= 2; ++axis) {
    const CutSides cut = CutAlong(a.borders, axis);
    if (cut.OneSided()) c_V[axis] = cut.plus ? a.lo_V[axis] + H_V[axis] : a.hi_V[axis] - H_V[axis];
  }
  return a.R_WV * c_V + a.o_W;
}

Tracker::Sample Tracker::TakeSample(const Detection& d, const SensorView* view, const Eigen::Vector3d& half_size_W,
                                    bool complete) const {
  // A detection cut by the border of the view or by a nearer static surface beside it: the
  // hidden side of the object is beyond the cut, so its center lies the track's half size
  // inside the visible edge opposite the cut (along V's axes). The sample keeps that edge, and
  // every fit places its center from the track's size then: with the size still growing (an
  // object coming out from behind a box), all the samples agree and the edge's motion alone
  // gives the velocity.
  Sample out;
  out.center = d.box.center_W;
  out.weight = BaseWeight(d);
  if (!d.truncated() || view == nullptr || !complete || (d.borders & ViewBorderTest::kBehind) != 0) return out;
  Anchor& a = out.anchor;
  a.R_WV = d.R_WV;
  a.o_W = view->T_WS.p;
  a.c_V = a.R_WV.transpose() * (d.box.center_W - a.o_W);
  a.lo_V = d.lo_V;
  a.hi_V = d.hi_V;
  a.borders = d.borders;
  Eigen::Vector3d weight_V =
      Eigen::Vector3d::Constant(options_.truncated_weight);  // the depth stays as biased as it was
  for (int axis = 1; axis <= 2; ++axis) {
    const CutSides cut = CutAlong(d.borders, axis);
    if (cut.OneSided() || !cut.plus)
      weight_V[axis] = 1.0;  // completed, or not cut along it (both sides: nothing to anchor on)
  }
  out.center = AnchoredCenter(a, half_size_W);
  // The information of the sample, per axis of V, turned into W.
  out.weight = a.R_WV * weight_V.asDiagonal() * a.R_WV.transpose();
  return out;
}

void Tracker::History::Push(double t_s, const Sample& s, int points) {
  centers.emplace_back(t_s, s.center);
  support.push_back(points);
  weights.push_back(s.weight);
  anchors.push_back(s.anchor);
}

void Tracker::History::KeepLast(std::size_t n) {
  const auto drop = static_cast<std::ptrdiff_t>(size() - n);
  centers.erase(centers.begin(), centers.begin() + drop);
  support.erase(support.begin(), support.begin() + drop);
  weights.erase(weights.begin(), weights.begin() + drop);
  anchors.erase(anchors.begin(), anchors.begin() + drop);
}

void Tracker::History::DropOlderThan(double t_s, double window_s) {
  while (!centers.empty() && t_s - centers.front().first > window_s) {
    centers.pop_front();
    support.pop_front();
    weights.pop_front();
    anchors.pop_front();
  }
}

Eigen::Matrix3d Tracker::BaseWeight(const Detection& d) const {
  return (d.truncated() ? options_.truncated_weight : 1.0) * Eigen::Matrix3d::Identity();
}

Status Tracker::Update(double t_s, const std::vector<Eigen::Vector3f>& dynamic_points_W, const Eigen::Vector3d* sensor_origin_W,
                       const SensorView* view) {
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
  if (view != nullptr) {
    if (!view->T_WS.AllFinite()) return Status::Invalid("tracker: the sensor view's pose is not finite");
    if (Status s = CheckUnitRotation(view->T_WS, "tracker: the sensor view's pose"); !s.ok()) return s;
    const Status fov = view->fov.Validate();
    if (!fov.ok()) return Status::Invalid("tracker: the sensor view's " + fov.message());
  }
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
    Cluster(dynamic_points_W, sensor_origin_W, view);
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
  std::vector<int> row_to_col = a.row_to_col;
  std::vector<int> col_to_row = a.col_to_row;
  // Reacquisition: a confirmed track left without a detection and a detection left without a
  // track, near where the track was last measured, are the same object back after a turn out
  // of view or behind something (its prediction went the wrong way, beyond gate_m). The track
  // keeps its identity and size and restarts its fit.
  std::vector<char> reacquired(T, 0);
  if (options_.reacquire_gate_m > 0.0) {
    std::vector<int> rows, cols;
    for (std::size_t i = 0; i < T; ++i) {
      if (row_to_col[i] < 0 && IsConfirmed(tracks_[i])) rows.push_back(static_cast<int>(i));
    }
    for (std::size_t j = 0; j < D; ++j) {
      if (col_to_row[j] < 0) cols.push_back(static_cast<int>(j));
    }
    if (!rows.empty() && !cols.empty()) {
      Eigen::MatrixXd c2(static_cast<Eigen::Index>(rows.size()), static_cast<Eigen::Index>(cols.size()));
      // The gate grows with the time unseen: distance / (reacquire_gate_m + reacquire_speed_mps *
      // unseen time) at most 1.
      for (std::size_t r = 0; r < rows.size(); ++r) {
        const std::size_t i = static_cast<std::size_t>(rows[r]);
        const Eigen::Vector3d& last = histories_[i].centers.back().second;
        const double gate = options_.reacquire_gate_m + options_.reacquire_speed_mps * (t_s - tracks_[i].last_seen_s);
        for (std::size_t c = 0; c < cols.size(); ++c) {
          c2(static_cast<Eigen::Index>(r), static_cast<Eigen::Index>(c)) =
              (detections_[static_cast<std::size_t>(cols[c])].box.center_W - last).norm() / gate;
        }
      }
      const Assignment& b = hungarian_.Solve(c2, 1.0);
      for (std::size_t r = 0; r < rows.size(); ++r) {
        const int c = b.row_to_col[r];
        if (c < 0) continue;
        row_to_col[static_cast<std::size_t>(rows[r])] = cols[static_cast<std::size_t>(c)];
        col_to_row[static_cast<std::size_t>(cols[static_cast<std::size_t>(c)])] = rows[r];
        reacquired[static_cast<std::size_t>(rows[r])] = 1;
        ++stats_.reacquired;
      }
    }
  }

  for (std::size_t i = 0; i < T; ++i) {
    TrackedObstacle& tr = tracks_[i];
    History& hist = histories_[i];
    const int j = row_to_col[i];
    if (j < 0) {
      // Coasting: carried by its prediction; removed once unseen for too long.
      tr.box.center_W = predicted[i];
      continue;
    }
    const Detection& d = detections_[static_cast<std::size_t>(j)];
    if (!d.truncated()) {
      tr.box.half_size = (1.0 - options_.size_smoothing) * tr.box.half_size + options_.size_smoothing * d.box.half_size;
      ++full_views_[i];
    }
    // Whole or cut, the extent of what was seen is a lower bound of the object's (unless the
    // cluster took in something else: a second object, flying pixels at a depth edge).
    tr.box.half_size = tr.box.half_size.cwiseMax(0.5 * (d.hi_W - d.lo_W));
    const Sample sample = TakeSample(d, view, tr.box.half_size, full_views_[i] >= options_.min_full_views);
    const Eigen::Vector3d& center = sample.center;
    const Eigen::Matrix3d& weight = sample.weight;
    // A restart needs a velocity to deviate from: with one sample the prediction is just the
    // last position, and a fast object would otherwise be restarted every frame. The innovation
    // is measured in the sample's information metric, so the center of a cluster cut by the
    // view's border, which moves with what is visible, does not restart the fit along the axes
    // it cannot tell (an object leaving the view would otherwise lose its velocity just then).
    const Eigen::Vector3d innovation = center - predicted[i];
    if (reacquired[i] != 0) {
      hist.KeepLast(0);
      // It stays published, at its measured position without a velocity until the new fit has
      // as many samples as a new track needs to be confirmed (a velocity from one or two
      // samples 33 ms apart is mostly noise).
      still_samples_[i] = options_.confirm_detections - 1;
    } else if (hist.size() >= 2 && std::sqrt(innovation.dot(weight * innovation)) > options_.maneuver_threshold_m &&
               static_cast<int>(hist.size()) > options_.maneuver_keep) {
      hist.KeepLast(static_cast<std::size_t>(options_.maneuver_keep));
    }
    hist.Push(t_s, sample, d.points);
    hist.DropOlderThan(t_s, options_.fit_window_s);
    // Cut samples placed from the size as it is now: all agree with one another.
    for (std::size_t k = 0; k + 1 < hist.size(); ++k) {
      if (hist.anchors[k].active()) hist.centers[k].second = AnchoredCenter(hist.anchors[k], tr.box.half_size);
    }
    Fit(hist.centers, options_, tr.prediction, tr.motion, &hist.support, &hist.weights);
    if (still_samples_[i] > 0) {
      --still_samples_[i];
      tr.prediction = PolynomialTrajectory{};
      tr.prediction.t0_s = t_s;
      tr.prediction.coeffs[0] = center;
      tr.motion = MotionClass::kUnknown;
    }
    tr.box.center_W = center;
    tr.v_W = tr.prediction.Velocity(t_s);
    tr.last_seen_s = t_s;
    ++tr.detections;
  }
  for (std::size_t j = 0; j < D; ++j) {
    if (col_to_row[j] >= 0) continue;
    const Detection& d = detections_[j];
    TrackedObstacle tr;
    tr.id = next_id_++;
    tr.box = d.box;  // its half size is at least the half extent already
    tr.last_seen_s = t_s;
    tr.detections = 1;
    tr.prediction.t0_s = t_s;
    tr.prediction.coeffs[0] = tr.box.center_W;
    tracks_.push_back(tr);
    // The first sample of a cut object has no size to complete it from: only weighted down
    // (completing it from its own extent measured worse on the flown recordings).
    histories_.emplace_back().Push(t_s, Sample{tr.box.center_W, BaseWeight(d), Anchor{}}, d.points);
    full_views_.push_back(d.truncated() ? 0 : 1);
    still_samples_.push_back(0);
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
      full_views_[w] = full_views_[i];
      still_samples_[w] = still_samples_[i];
    }
    ++w;
  }
  tracks_.resize(w);
  histories_.resize(w);
  full_views_.resize(w);
  still_samples_.resize(w);
}

std::vector<TrackedObstacle> Tracker::ConfirmedTracks() const {
  std::vector<TrackedObstacle> out;
  for (const TrackedObstacle& t : tracks_) {
    if (IsConfirmed(t)) out.push_back(t);
  }
  return out;
}

}  // namespace dynfly::track

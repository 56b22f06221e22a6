// Tracker: cuboids, prediction (exact recovery, bounded error with noise, free-fall
// classification), Fit on synthetic histories, track life cycle, identities through a crossing,
// the maneuver restart, and the refusal of bad input (style.md items 9 and 10; spec 20 section 2).
// Every object is a rigid blob of points whose centroid is its true center, so the tracker's
// detections have a known truth; all randomness comes from local, fixed-seed generators.
#include "dynfly/track/tracker.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <deque>
#include <functional>
#include <limits>
#include <random>
#include <set>
#include <string>
#include <vector>

#include "dynfly/core/geometry.hpp"
#include "dynfly/core/status.hpp"

namespace dynfly::track {
namespace {

using Points = std::vector<Eigen::Vector3f>;
using History = std::deque<std::pair<double, Eigen::Vector3d>>;
using Motion = std::function<Eigen::Vector3d(double)>;

constexpr double kDt = 1.0 / 30.0;  // 30 Hz frames
const Eigen::Vector3d kG(0.0, 0.0, -kGravityMps2);

// Offsets of a rigid blob: `count` points uniform in a ball, shifted to zero mean and scaled so
// that every offset lies within `radius`. The blob's centroid is then its center.
std::vector<Eigen::Vector3d> BlobOffsets(std::uint64_t seed, int count = 30, double radius = 0.2) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::vector<Eigen::Vector3d> offsets;
  while (static_cast<int>(offsets.size()) < count) {
    const double x = u(rng);
    const double y = u(rng);
    const double z = u(rng);
    const Eigen::Vector3d p(x, y, z);
    if (p.norm() <= 1.0) offsets.push_back(p);
  }
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const Eigen::Vector3d& p : offsets) mean += p;
  mean /= count;
  double max_norm = 0.0;
  for (Eigen::Vector3d& p : offsets) {
    p -= mean;
    max_norm = std::max(max_norm, p.norm());
  }
  for (Eigen::Vector3d& p : offsets) p *= radius / max_norm;
  return offsets;
}

// Appends the blob at `center`, optionally with Gaussian noise of sigma_m on every coordinate.
void AddBlob(Points& out, const Eigen::Vector3d& center, const std::vector<Eigen::Vector3d>& offsets,
             std::mt19937_64* noise = nullptr, double sigma_m = 0.0) {
  std::normal_distribution<double> g(0.0, sigma_m > 0.0 ? sigma_m : 1.0);
  for (const Eigen::Vector3d& o : offsets) {
    Eigen::Vector3d p = center + o;
    if (noise != nullptr) {
      const double x = g(*noise);
      const double y = g(*noise);
      const double z = g(*noise);
      p += Eigen::Vector3d(x, y, z);
    }
    out.push_back(p.cast<float>());
  }
}

Motion Ballistic(const Eigen::Vector3d& p0, const Eigen::Vector3d& v0, const Eigen::Vector3d& a) {
  return [=](double t) -> Eigen::Vector3d { return p0 + v0 * t + 0.5 * a * t * t; };
}

// The confirmed tracks after each frame of one object followed at 30 Hz.
struct FrameResult {
  double t_s = 0.0;
  std::vector<TrackedObstacle> confirmed;
  std::size_t tracks = 0;
};

// Without the level-motion prior: for the tests of the fit's exactness on motion with a
// vertical component (the prior deliberately shrinks a short history's vertical speed).
TrackerOptions Unbiased() {
  TrackerOptions o;
  o.level_prior_s2 = 0.0;
  return o;
}

std::vector<FrameResult> RunSingle(const Motion& truth, int frames, std::uint64_t seed, double sigma_m = 0.0,
                                   const TrackerOptions& options = {}) {
  Tracker tracker(options);
  const std::vector<Eigen::Vector3d> offsets = BlobOffsets(seed);
  std::mt19937_64 noise(seed + 1000);
  std::vector<FrameResult> out;
  for (int k = 0; k < frames; ++k) {
    const double t = k * kDt;
    Points points;
    AddBlob(points, truth(t), offsets, sigma_m > 0.0 ? &noise : nullptr, sigma_m);
    const Status s = tracker.Update(t, points);
    EXPECT_TRUE(s.ok()) << s.message();
    EXPECT_EQ(tracker.detections().size(), 1u) << "frame " << k << ": the blob must form exactly one detection";
    out.push_back({t, tracker.ConfirmedTracks(), tracker.tracks().size()});
  }
  return out;
}

void ExpectSameTrack(const TrackedObstacle& a, const TrackedObstacle& b) {
  EXPECT_EQ(a.id, b.id);
  EXPECT_EQ(a.box.center_W, b.box.center_W);
  EXPECT_EQ(a.box.half_size, b.box.half_size);
  EXPECT_EQ(a.v_W, b.v_W);
  EXPECT_EQ(a.motion, b.motion);
  EXPECT_EQ(a.prediction.t0_s, b.prediction.t0_s);
  for (int k = 0; k <= PolynomialTrajectory::kMaxDegree; ++k) EXPECT_EQ(a.prediction.coeffs[k], b.prediction.coeffs[k]);
  EXPECT_EQ(a.last_seen_s, b.last_seen_s);
  EXPECT_EQ(a.detections, b.detections);
}

void ExpectSameTracks(const std::vector<TrackedObstacle>& a, const std::vector<TrackedObstacle>& b) {
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i) ExpectSameTrack(a[i], b[i]);
}

// ---------------------------------------------------------------------------------------------
// Cuboids (spec 20 section 2.2)

// The hand-made point sets below place points in chosen voxels, so they fix the voxel size
// rather than depend on the (tunable) default.
TrackerOptions Voxel10cm() {
  TrackerOptions o;
  o.voxel_m = 0.1;
  return o;
}

TEST(TrackerCuboid, BoxCornersAndCenterGiveCenterAndHalfSizes) {
  // The 8 corners of a box plus its center replicated 10 times: one cluster of 18 points whose
  // mean is the center and whose farthest deviation per axis is the half size. Values are exact
  // in float.
  const Eigen::Vector3d center(1.5, -2.25, 0.75);
  const Eigen::Vector3d half(0.125, 0.15625, 0.0625);
  Points points;
  for (int c = 0; c < 8; ++c) {
    const Eigen::Vector3d s((c & 1) ? 1.0 : -1.0, (c & 2) ? 1.0 : -1.0, (c & 4) ? 1.0 : -1.0);
    points.push_back((center + s.cwiseProduct(half)).cast<float>());
  }
  for (int i = 0; i < 10; ++i) points.push_back(center.cast<float>());
  Tracker tracker(Voxel10cm());
  ASSERT_TRUE(tracker.Update(0.0, points).ok());
  ASSERT_EQ(tracker.detections().size(), 1u);
  const Detection& d = tracker.detections()[0];
  EXPECT_EQ(d.points, 18);
  EXPECT_LT((d.box.center_W - center).norm(), 1e-6);
  EXPECT_LT((d.box.half_size - half).norm(), 1e-6);
  // The new track starts from that box.
  ASSERT_EQ(tracker.tracks().size(), 1u);
  EXPECT_LT((tracker.tracks()[0].box.center_W - center).norm(), 1e-6);
  EXPECT_LT((tracker.tracks()[0].box.half_size - half).norm(), 1e-6);
}

TEST(TrackerCuboid, HalfSizeIsTheFarthestDeviationFromTheMeanNotHalfTheExtent) {
  // Three points at each of x = 0.05, 0.15, 0.25 (three voxels, all core) and one border point
  // at (0.55, 0, -0.1), 0.32 m from the last group. Mean offset (0.19, 0, -0.01); the farthest
  // deviation is (0.36, 0, 0.09), while half the extent would be (0.25, 0, 0.05).
  const Eigen::Vector3d p(1.0, 2.0, 3.0);
  Points points;
  for (const double x : {0.05, 0.15, 0.25}) {
    for (int k = 0; k < 3; ++k) points.push_back((p + Eigen::Vector3d(x, 0.0, 0.0)).cast<float>());
  }
  points.push_back((p + Eigen::Vector3d(0.55, 0.0, -0.1)).cast<float>());
  Tracker tracker(Voxel10cm());
  ASSERT_TRUE(tracker.Update(0.0, points).ok());
  ASSERT_EQ(tracker.detections().size(), 1u);
  const Detection& d = tracker.detections()[0];
  EXPECT_EQ(d.points, 10) << "the border point belongs to the cuboid";
  EXPECT_LT((d.box.center_W - (p + Eigen::Vector3d(0.19, 0.0, -0.01))).norm(), 1e-6);
  EXPECT_LT((d.box.half_size - Eigen::Vector3d(0.36, 0.0, 0.09)).norm(), 1e-6);
  for (const Eigen::Vector3f& q : points) EXPECT_TRUE(d.box.Contains(q.cast<double>()));
}

TEST(TrackerCuboid, CuboidUsesAllPointsNotTheVoxelRepresentatives) {
  // Eight voxels along x with one point each, plus 19 more points in the first voxel: the
  // center is the mean of the 27 points (x = 4.15 / 27), not of the 8 voxel means (x = 0.4).
  Points points;
  for (int i = 0; i < 8; ++i) points.emplace_back(0.05F + 0.1F * static_cast<float>(i), 0.0F, 1.0F);
  for (int k = 0; k < 19; ++k) points.emplace_back(0.05F, 0.0F, 1.0F);
  Tracker tracker(Voxel10cm());
  ASSERT_TRUE(tracker.Update(0.0, points).ok());
  ASSERT_EQ(tracker.detections().size(), 1u);
  const Detection& d = tracker.detections()[0];
  EXPECT_EQ(d.points, 27);
  const double mean_x = (20 * 0.05 + 0.15 + 0.25 + 0.35 + 0.45 + 0.55 + 0.65 + 0.75) / 27.0;
  EXPECT_LT((d.box.center_W - Eigen::Vector3d(mean_x, 0.0, 1.0)).norm(), 1e-6);
  EXPECT_NEAR(d.box.half_size.x(), 0.75 - mean_x, 1e-6);
}

TEST(TrackerCuboid, ClustersBelowMinClusterPointsAreNotDetections) {
  // 7 points in 7 voxels 0.1 m apart: a DBSCAN cluster (cluster_min_points 3 voxels) but below
  // min_cluster_points 8.
  Points points;
  for (int i = 0; i < 7; ++i) points.emplace_back(0.05F + 0.1F * static_cast<float>(i), 0.0F, 1.0F);
  Tracker tracker(Voxel10cm());
  ASSERT_TRUE(tracker.Update(0.0, points).ok());
  EXPECT_EQ(tracker.stats().clusters, 1u);
  EXPECT_TRUE(tracker.detections().empty());
  EXPECT_TRUE(tracker.tracks().empty());
  points.emplace_back(0.75F, 0.0F, 1.0F);
  ASSERT_TRUE(tracker.Update(0.1, points).ok());
  EXPECT_EQ(tracker.detections().size(), 1u);
  EXPECT_EQ(tracker.tracks().size(), 1u);
}

TEST(TrackerCuboid, CoreCountIsInVoxels) {
  // Documented in TrackerOptions: cluster_min_points counts voxels. 50 points inside one voxel
  // (or two) are one or two representatives, below the 3 needed for a core: no cluster.
  Points points;
  for (int k = 0; k < 50; ++k) points.emplace_back(0.02F + 0.001F * static_cast<float>(k), 0.05F, 1.05F);
  Tracker tracker(Voxel10cm());
  ASSERT_TRUE(tracker.Update(0.0, points).ok());
  EXPECT_EQ(tracker.stats().clusters, 0u);
  EXPECT_TRUE(tracker.detections().empty());
}

TEST(TrackerCuboid, EmptyFrameAndSparseNoiseGiveNoDetection) {
  Tracker tracker;
  ASSERT_TRUE(tracker.Update(0.0, {}).ok());
  EXPECT_TRUE(tracker.detections().empty());
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(-20.0, 20.0);
  Points noise;
  for (int i = 0; i < 50; ++i) {
    const double x = u(rng);
    const double y = u(rng);
    const double z = u(rng);
    noise.push_back(Eigen::Vector3d(x, y, z).cast<float>());
  }
  ASSERT_TRUE(tracker.Update(0.1, noise).ok());
  EXPECT_TRUE(tracker.detections().empty());
  EXPECT_TRUE(tracker.tracks().empty());
  EXPECT_EQ(tracker.stats().points, 50u);
}

// ---------------------------------------------------------------------------------------------
// Prediction through the tracker (spec 20 section 2.5)

TEST(TrackerPrediction, NoiselessConstantVelocityIsRecoveredExactly) {
  const Eigen::Vector3d p0(-1.0, 0.5, 1.2), v(1.5, -0.75, 0.3);
  const Motion truth = Ballistic(p0, v, Eigen::Vector3d::Zero());
  const std::vector<FrameResult> run = RunSingle(truth, 20, 1, 0.0, Unbiased());
  for (std::size_t k = 0; k < run.size(); ++k) {
    SCOPED_TRACE("frame " + std::to_string(k));
    ASSERT_EQ(run[k].confirmed.size(), k >= 2 ? 1u : 0u);
    if (k < 2) continue;
    const TrackedObstacle& tr = run[k].confirmed[0];
    const double t = run[k].t_s;
    EXPECT_EQ(tr.motion, MotionClass::kConstantVelocity);
    EXPECT_LT((tr.prediction.Position(t + 1.0) - truth(t + 1.0)).norm(), 1e-6);
    EXPECT_LT((tr.prediction.Velocity(t + 1.0) - v).norm(), 1e-6);
    EXPECT_LT((tr.v_W - v).norm(), 1e-6);
    EXPECT_LT((tr.box.center_W - truth(t)).norm(), 1e-6);
  }
}

TEST(TrackerPrediction, NoiselessFreeFallIsRecoveredExactly) {
  const Eigen::Vector3d p0(0.5, -1.0, 3.0), v0(2.0, 1.0, 4.0);
  const Motion truth = Ballistic(p0, v0, kG);
  const std::vector<FrameResult> run = RunSingle(truth, 24, 2);
  for (std::size_t k = 9; k < run.size(); ++k) {
    SCOPED_TRACE("frame " + std::to_string(k));
    ASSERT_EQ(run[k].confirmed.size(), 1u);
    const TrackedObstacle& tr = run[k].confirmed[0];
    const double t = run[k].t_s;
    EXPECT_EQ(tr.motion, MotionClass::kFreeFall);
    EXPECT_LT((tr.prediction.Position(t + 1.0) - truth(t + 1.0)).norm(), 1e-6);
    EXPECT_LT((tr.prediction.Velocity(t + 1.0) - (v0 + kG * (t + 1.0))).norm(), 1e-6);
    EXPECT_LT((tr.prediction.Acceleration(t) - kG).norm(), 1e-9);
    EXPECT_LT((tr.v_W - (v0 + kG * t)).norm(), 1e-6);
  }
}

// Bound for the noisy runs. Each point gets N(0, 0.02 m) per axis, so the center of 30 points
// has sigma_c = 0.02 / sqrt(30) = 3.7 mm per axis. Both models fit two coefficients per axis by
// weighted least squares (free fall fixes the quadratic one; weights exp(-age / 0.5 s)). From
// frame 15 on (16 centers), the prediction tau = 0.5 s past the newest center has a per-axis
// standard deviation of at most 1.28 sigma_c = 4.7 mm (computed from the weighted normal
// equations; 1.7 mm once the 2 s window is full), so about 8 mm for the 3D error. 0.05 m is
// more than 6 times that: an honest margin that still fails on any bias (a wrong model is off
// by decimetres: 0.5 g tau^2 = 1.2 m for a missed free fall). The free-fall test itself is safe
// from frame 15: the fitted 2 c2 has a standard deviation of a few 0.1 m/s^2 against a
// tolerance of 3 m/s^2.
constexpr double kNoisyBound05sM = 0.05;

TEST(TrackerPrediction, NoisyPredictionErrorIsBounded) {
  struct Case {
    const char* name;
    Motion truth;
    MotionClass motion;
    int frames;
  };
  const std::vector<Case> cases{
      {"constant velocity", Ballistic({-2.0, 1.0, 1.5}, {2.0, -0.5, 0.4}, Eigen::Vector3d::Zero()),
       MotionClass::kConstantVelocity, 75},
      {"free fall", Ballistic({0.0, 0.0, 3.0}, {1.5, -1.0, 4.0}, kG), MotionClass::kFreeFall, 36},
  };
  for (const Case& c : cases) {
    for (std::uint64_t seed = 10; seed < 14; ++seed) {
      SCOPED_TRACE(std::string(c.name) + " seed " + std::to_string(seed));
      const std::vector<FrameResult> run = RunSingle(c.truth, c.frames, seed, 0.02, Unbiased());
      double worst = 0.0;
      for (std::size_t k = 15; k < run.size(); ++k) {
        ASSERT_EQ(run[k].confirmed.size(), 1u) << "frame " << k;
        const TrackedObstacle& tr = run[k].confirmed[0];
        EXPECT_EQ(tr.motion, c.motion) << "frame " << k;
        worst = std::max(worst, (tr.prediction.Position(run[k].t_s + 0.5) - c.truth(run[k].t_s + 0.5)).norm());
      }
      EXPECT_LT(worst, kNoisyBound05sM);
    }
  }
}

TEST(TrackerPrediction, FreeFallClassificationBothWays) {
  struct Case {
    const char* name;
    Motion truth;
    bool free_fall;
  };
  const std::vector<Case> cases{
      {"ball under gravity", Ballistic({0.0, 0.0, 2.0}, {1.0, 0.5, 3.0}, kG), true},
      {"dropped ball", Ballistic({0.0, 0.0, 6.0}, Eigen::Vector3d::Zero(), kG), true},
      {"constant velocity, horizontal", Ballistic({0.0, 0.0, 1.0}, {2.0, 1.0, 0.0}, Eigen::Vector3d::Zero()), false},
      {"constant velocity, descending", Ballistic({0.0, 0.0, 4.0}, {0.5, 0.0, -2.0}, Eigen::Vector3d::Zero()), false},
      {"constant velocity, climbing", Ballistic({0.0, 0.0, 1.0}, {0.0, 0.0, 3.0}, Eigen::Vector3d::Zero()), false},
      {"vertical acceleration -3", Ballistic({0.0, 0.0, 4.0}, {1.0, 0.0, 1.0}, {0.0, 0.0, -3.0}), false},
      {"horizontal acceleration -g", Ballistic({3.0, 0.0, 1.0}, {2.0, 0.0, 0.0}, {-kGravityMps2, 0.0, 0.0}), false},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    // Free fall is told with the level prior on; constant vertical speeds are fitted without it
    // (with it, a climber's lagging prediction can restart the fit into the vertical-speed
    // free-fall prior in its first frames).
    const std::vector<FrameResult> run = RunSingle(c.truth, 30, 3, 0.0, c.free_fall ? TrackerOptions{} : Unbiased());
    for (std::size_t k = 9; k < run.size(); ++k) {
      ASSERT_EQ(run[k].confirmed.size(), 1u) << "frame " << k;
      // Not free fall is constant velocity, or unknown on the frame a maneuver restart leaves a
      // single center (maneuver_keep 0).
      if (c.free_fall) {
        EXPECT_EQ(run[k].confirmed[0].motion, MotionClass::kFreeFall) << "frame " << k;
      } else {
        EXPECT_NE(run[k].confirmed[0].motion, MotionClass::kFreeFall) << "frame " << k;
      }
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Tracker::Fit on synthetic histories

History Sample(const Motion& truth, int n, double t0, double dt) {
  History h;
  for (int k = 0; k < n; ++k) h.emplace_back(t0 + k * dt, truth(t0 + k * dt));
  return h;
}

TEST(TrackerFit, EmptyAndSingleSampleHistories) {
  PolynomialTrajectory p;
  MotionClass m = MotionClass::kFreeFall;
  Tracker::Fit({}, TrackerOptions{}, p, m);
  EXPECT_EQ(m, MotionClass::kUnknown);
  EXPECT_EQ(p.Position(3.0), Eigen::Vector3d::Zero());
  const Eigen::Vector3d x(1.0, -2.0, 3.0);
  Tracker::Fit({{2.0, x}}, TrackerOptions{}, p, m);
  EXPECT_EQ(m, MotionClass::kUnknown);
  EXPECT_EQ(p.Position(2.0), x);
  EXPECT_EQ(p.Position(5.0), x);
  EXPECT_EQ(p.Velocity(5.0), Eigen::Vector3d::Zero());
  // Several samples at one time: no span to fit a velocity from.
  Tracker::Fit({{2.0, x}, {2.0, x}, {2.0, x}}, TrackerOptions{}, p, m);
  EXPECT_EQ(m, MotionClass::kUnknown);
  EXPECT_EQ(p.Position(4.0), x);
}

TEST(TrackerFit, LinesAreRecoveredExactlyFromIrregularSamples) {
  const Eigen::Vector3d p0(0.3, -0.2, 1.0), v(-1.0, 2.0, 0.5);
  const Motion truth = Ballistic(p0, v, Eigen::Vector3d::Zero());
  for (const int n : {2, 3, 4, 10, 40}) {
    History h;
    std::mt19937_64 rng(static_cast<std::uint64_t>(n));
    std::uniform_real_distribution<double> gap(0.01, 0.08);
    double t = 5.0;
    for (int k = 0; k < n; ++k) {
      h.emplace_back(t, truth(t));
      t += gap(rng);
    }
    PolynomialTrajectory p;
    MotionClass m;
    Tracker::Fit(h, Unbiased(), p, m);
    SCOPED_TRACE("n " + std::to_string(n));
    EXPECT_EQ(m, MotionClass::kConstantVelocity);
    EXPECT_DOUBLE_EQ(p.t0_s, h.back().first);
    EXPECT_LT((p.Position(h.back().first + 1.5) - truth(h.back().first + 1.5)).norm(), 1e-9);
    EXPECT_LT((p.Velocity(0.0) - v).norm(), 1e-9);
    EXPECT_EQ(p.coeffs[2], Eigen::Vector3d::Zero());
  }
}

// Independent oracle for the fits: the weighted least-squares line y = a + b tau minimizing
// sum_k w_k (y_k - a - b tau_k)^2 + ridge b^2, in closed form (weighted means, then slope =
// Sxy / (Sxx + ridge)).
std::pair<double, double> WeightedLine(const std::vector<double>& tau, const std::vector<double>& y,
                                       const std::vector<double>& w, double ridge = 0.0) {
  double sw = 0.0, tm = 0.0, ym = 0.0;
  for (std::size_t k = 0; k < tau.size(); ++k) {
    sw += w[k];
    tm += w[k] * tau[k];
    ym += w[k] * y[k];
  }
  tm /= sw;
  ym /= sw;
  double sxx = 0.0, sxy = 0.0;
  for (std::size_t k = 0; k < tau.size(); ++k) {
    sxx += w[k] * (tau[k] - tm) * (tau[k] - tm);
    sxy += w[k] * (tau[k] - tm) * (y[k] - ym);
  }
  const double slope = sxy / (sxx + ridge);
  return {ym - slope * tm, slope};  // value at tau = 0 and slope
}

// The documented weights: exp(-age / fit_time_constant_s) (1 if the constant is 0), times
// sqrt(count / max count) when point counts are given.
std::vector<double> FitWeights(const History& h, const TrackerOptions& o, const std::deque<int>* support) {
  std::vector<double> w;
  int max_count = 1;
  if (support != nullptr) {
    for (const int c : *support) max_count = std::max(max_count, c);
  }
  for (std::size_t k = 0; k < h.size(); ++k) {
    const double age = h.back().first - h[k].first;
    double wk = o.fit_time_constant_s > 0.0 ? std::exp(-age / o.fit_time_constant_s) : 1.0;
    if (support != nullptr) wk *= std::sqrt(static_cast<double>((*support)[k]) / max_count);
    w.push_back(wk);
  }
  return w;
}

// Compares Fit's linear axes (and the free-fall vertical axis) with the oracle.
void ExpectFitMatchesOracle(const History& h, const TrackerOptions& o, const std::deque<int>* support,
                            bool free_fall) {
  PolynomialTrajectory p;
  MotionClass m;
  Tracker::Fit(h, o, p, m, support);
  ASSERT_EQ(m, free_fall ? MotionClass::kFreeFall : MotionClass::kConstantVelocity);
  const double t_ref = h.back().first;
  EXPECT_EQ(p.t0_s, t_ref);
  const std::vector<double> w = FitWeights(h, o, support);
  std::vector<double> tau;
  for (const auto& s : h) tau.push_back(s.first - t_ref);
  for (int axis = 0; axis < 3; ++axis) {
    const bool quadratic = free_fall && axis == 2;
    std::vector<double> y;
    for (std::size_t k = 0; k < h.size(); ++k) {
      y.push_back(h[k].second[axis] + (quadratic ? 0.5 * kGravityMps2 * tau[k] * tau[k] : 0.0));
    }
    // At constant velocity the vertical slope has the level-motion ridge.
    const auto [a, b] = WeightedLine(tau, y, w, !free_fall && axis == 2 ? o.level_prior_s2 : 0.0);
    EXPECT_NEAR(p.coeffs[0][axis], a, 1e-9) << "axis " << axis;
    EXPECT_NEAR(p.coeffs[1][axis], b, 1e-9) << "axis " << axis;
    EXPECT_EQ(p.coeffs[2][axis], quadratic ? -0.5 * kGravityMps2 : 0.0) << "axis " << axis;
  }
}

TEST(TrackerFit, ConstantVelocityIsTheWeightedLeastSquaresLine) {
  std::mt19937_64 rng(21);
  std::normal_distribution<double> noise(0.0, 0.01);
  std::uniform_int_distribution<int> count(8, 40);
  const Motion truth = Ballistic({1.0, 2.0, 3.0}, {0.5, -0.3, 0.2}, Eigen::Vector3d::Zero());
  History h;
  std::deque<int> support;
  for (int k = 0; k < 45; ++k) {
    const double t = 2.0 + k * kDt;
    const double x = noise(rng);
    const double y = noise(rng);
    const double z = noise(rng);
    h.emplace_back(t, truth(t) + Eigen::Vector3d(x, y, z));
    support.push_back(count(rng));
  }
  TrackerOptions equal;
  equal.fit_time_constant_s = 0.0;
  TrackerOptions slow;
  slow.fit_time_constant_s = 2.0;
  TrackerOptions strong;
  strong.level_prior_s2 = 3.0;
  for (const TrackerOptions& o : {TrackerOptions{}, equal, slow, Unbiased(), strong}) {
    SCOPED_TRACE("fit_time_constant_s " + std::to_string(o.fit_time_constant_s) + ", level_prior_s2 " +
                 std::to_string(o.level_prior_s2));
    ExpectFitMatchesOracle(h, o, nullptr, false);
    ExpectFitMatchesOracle(h, o, &support, false);
  }
  // A support list of the wrong length is ignored (documented: one count per sample).
  std::deque<int> short_support(support.begin(), support.begin() + 3);
  PolynomialTrajectory with, without;
  MotionClass m;
  Tracker::Fit(h, TrackerOptions{}, with, m, &short_support);
  Tracker::Fit(h, TrackerOptions{}, without, m, nullptr);
  EXPECT_LT((with.coeffs[1] - without.coeffs[1]).norm(), 1e-12);
}

// Right after a restart, two centers 1/30 s apart, the first 0.17 m too high (a partly seen
// sphere): without the prior the track would sink at 5 m/s; with it, it stays level, and its
// horizontal speed is untouched.
TEST(TrackerFit, TheLevelPriorKeepsTwoSamplesFromGivingAVerticalSpeed) {
  const History h{{1.0, Eigen::Vector3d(15.0, 3.3, 2.17)}, {1.0 + kDt, Eigen::Vector3d(15.0, 3.1, 2.0)}};
  PolynomialTrajectory raw, level;
  MotionClass m;
  Tracker::Fit(h, Unbiased(), raw, m);
  ASSERT_EQ(m, MotionClass::kConstantVelocity);
  EXPECT_NEAR(raw.coeffs[1].z(), -0.17 / kDt, 1e-6);
  Tracker::Fit(h, TrackerOptions{}, level, m);
  ASSERT_EQ(m, MotionClass::kConstantVelocity);
  EXPECT_LT(std::abs(level.coeffs[1].z()), 0.01 * std::abs(raw.coeffs[1].z()));
  EXPECT_NEAR(level.coeffs[1].y(), -0.2 / kDt, 1e-6);
  EXPECT_NEAR(level.coeffs[1].x(), 0.0, 1e-9);
}

TEST(TrackerFit, RecencyWeightsFavourRecentSamples) {
  // The first half of the history is offset by 0.2 m (an object entering the view): with the
  // default recency weighting the fit at the newest sample is closer to the truth than with
  // equal weights (0.030 m against 0.048 m; the exact values are checked by the oracle above).
  const Motion truth = Ballistic({0.0, 0.0, 1.0}, {1.0, 0.0, 0.0}, Eigen::Vector3d::Zero());
  History h;
  for (int k = 0; k < 60; ++k) {
    const double t = k * kDt;
    h.emplace_back(t, truth(t) + (k < 30 ? Eigen::Vector3d(0.0, 0.2, 0.0) : Eigen::Vector3d::Zero()));
  }
  TrackerOptions equal;
  equal.fit_time_constant_s = 0.0;
  PolynomialTrajectory weighted, unweighted;
  MotionClass m;
  Tracker::Fit(h, TrackerOptions{}, weighted, m);
  Tracker::Fit(h, equal, unweighted, m);
  const double t = h.back().first;
  EXPECT_LT((weighted.Position(t) - truth(t)).norm(), 0.8 * (unweighted.Position(t) - truth(t)).norm());
}

TEST(TrackerFit, FreeFallFixesTheVerticalCoefficientAndFitsTheRestLinearly) {
  // Vertical motion in free fall, horizontal motion with an acceleration: the contract keeps the
  // horizontal axes linear (weighted least squares) and the vertical coefficient at exactly -g/2.
  std::mt19937_64 rng(22);
  std::normal_distribution<double> noise(0.0, 0.005);
  const Motion truth = Ballistic({0.0, 0.0, 5.0}, {1.0, 0.0, 2.0}, {0.4, 0.0, -kGravityMps2});
  History h;
  std::deque<int> support;
  for (int k = 0; k < 20; ++k) {
    const double t = k * kDt;
    const double z = noise(rng);
    h.emplace_back(t, truth(t) + Eigen::Vector3d(0.0, 0.0, z));
    support.push_back(10 + 3 * k);
  }
  ExpectFitMatchesOracle(h, TrackerOptions{}, nullptr, true);
  ExpectFitMatchesOracle(h, TrackerOptions{}, &support, true);
  TrackerOptions equal;
  equal.fit_time_constant_s = 0.0;
  ExpectFitMatchesOracle(h, equal, nullptr, true);
}

TEST(TrackerFit, FreeFallToleranceBoundary) {
  // Free fall when |a_z + g| < free_fall_tolerance_mps2 (3 by default), on exact parabolas.
  const TrackerOptions options;
  for (const auto& [a_z, free_fall] : std::vector<std::pair<double, bool>>{{-kGravityMps2, true},
                                                                          {-kGravityMps2 + 2.9, true},
                                                                          {-kGravityMps2 - 2.9, true},
                                                                          {-kGravityMps2 + 3.1, false},
                                                                          {-kGravityMps2 - 3.1, false},
                                                                          {-3.0, false},
                                                                          {0.0, false},
                                                                          {kGravityMps2, false}}) {
    SCOPED_TRACE("a_z " + std::to_string(a_z));
    const History h = Sample(Ballistic({0.0, 0.0, 2.0}, {1.0, 0.0, 3.0}, {0.0, 0.0, a_z}), 15, 1.0, kDt);
    PolynomialTrajectory p;
    MotionClass m;
    Tracker::Fit(h, options, p, m);
    EXPECT_EQ(m, free_fall ? MotionClass::kFreeFall : MotionClass::kConstantVelocity);
  }
  // A tighter tolerance from the options.
  TrackerOptions tight;
  tight.free_fall_tolerance_mps2 = 1.0;
  PolynomialTrajectory p;
  MotionClass m;
  Tracker::Fit(Sample(Ballistic({0, 0, 2}, {0, 0, 3}, {0.0, 0.0, -8.0}), 15, 0.0, kDt), tight, p, m);
  EXPECT_EQ(m, MotionClass::kConstantVelocity);
  Tracker::Fit(Sample(Ballistic({0, 0, 2}, {0, 0, 3}, {0.0, 0.0, -9.3}), 15, 0.0, kDt), tight, p, m);
  EXPECT_EQ(m, MotionClass::kFreeFall);
}

TEST(TrackerFit, FreeFallNeedsFourSamplesAndTheMinimumSpan) {
  const Motion ball = Ballistic({0.0, 0.0, 2.0}, {0.0, 0.0, 3.0}, kG);
  PolynomialTrajectory p;
  MotionClass m;
  TrackerOptions no_prior;  // the quadratic test alone
  no_prior.free_fall_prior_vz_mps = 0.0;
  // Three samples over 0.4 s: too few for the quadratic test.
  Tracker::Fit(Sample(ball, 3, 0.0, 0.2), no_prior, p, m);
  EXPECT_EQ(m, MotionClass::kConstantVelocity);
  // Ten samples over 0.15 s: shorter than min_free_fall_span_s = 0.2 s.
  Tracker::Fit(Sample(ball, 10, 0.0, 0.15 / 9), no_prior, p, m);
  EXPECT_EQ(m, MotionClass::kConstantVelocity);
  // The same history passes with a shorter required span, and four samples are enough.
  TrackerOptions short_span = no_prior;
  short_span.min_free_fall_span_s = 0.1;
  Tracker::Fit(Sample(ball, 10, 0.0, 0.15 / 9), short_span, p, m);
  EXPECT_EQ(m, MotionClass::kFreeFall);
  Tracker::Fit(Sample(ball, 4, 0.0, 0.1), TrackerOptions{}, p, m);
  EXPECT_EQ(m, MotionClass::kFreeFall);
  EXPECT_LT((p.Position(1.3) - ball(1.3)).norm(), 1e-9);
}

TEST(TrackerFit, WeightMatricesDiscountTheDirectionsTheyMark) {
  // A line sampled 12 times at 30 Hz; the 6 oldest samples are off by 0.3 m along a direction
  // e (the depth of a cut view). Weight matrices that discount e on those samples recover the
  // line's velocity; without them the offset tilts it. e along x, then along a diagonal.
  const Motion line = Ballistic({4.0, -1.0, 1.5}, {0.5, 3.0, 0.0}, Eigen::Vector3d::Zero());
  for (const Eigen::Vector3d& e : {Eigen::Vector3d(1.0, 0.0, 0.0), Eigen::Vector3d(1.0, 1.0, 0.0).normalized()}) {
    History h = Sample(line, 12, 0.0, kDt);
    std::deque<Eigen::Matrix3d> w;
    for (std::size_t k = 0; k < h.size(); ++k) {
      const bool cut = k < 6;
      if (cut) h[k].second += 0.3 * e;
      w.push_back(cut ? Eigen::Matrix3d(Eigen::Matrix3d::Identity() - (1.0 - 1e-4) * e * e.transpose()) : Eigen::Matrix3d::Identity());
    }
    TrackerOptions o;
    o.fit_time_constant_s = 0.0;
    PolynomialTrajectory p;
    MotionClass m;
    Tracker::Fit(h, o, p, m, nullptr, &w);
    EXPECT_EQ(m, MotionClass::kConstantVelocity);
    EXPECT_LT((p.Velocity(0.2) - Eigen::Vector3d(0.5, 3.0, 0.0)).norm(), 0.01);
    EXPECT_LT((p.Position(1.0) - line(1.0)).norm(), 0.01);
    Tracker::Fit(h, o, p, m);
    EXPECT_GT((p.Velocity(0.2) - Eigen::Vector3d(0.5, 3.0, 0.0)).norm(), 0.5);
  }
}

TEST(TrackerFit, ShortHistoryOfAFastVerticalMoverIsFreeFall) {
  // Shorter than min_free_fall_span_s (0.2 s), the vertical speed decides: a ball thrown up at
  // 4.5 m/s seen for 0.1 s (4 samples at 30 Hz) is in free fall, and predicted exactly.
  const Motion thrown = Ballistic({8.0, -3.0, 1.0}, {0.0, 4.0, 4.5}, kG);
  PolynomialTrajectory p;
  MotionClass m;
  Tracker::Fit(Sample(thrown, 4, 0.0, 1.0 / 30), TrackerOptions{}, p, m);
  EXPECT_EQ(m, MotionClass::kFreeFall);
  EXPECT_LT((p.Position(0.6) - thrown(0.6)).norm(), 1e-9);
  // Falling fast counts too (a dropped object 0.3 s into its fall moves down at 2.9 m/s).
  const Motion dropped = Ballistic({0.0, 0.0, 3.0}, {0.0, 0.0, -2.9}, kG);
  Tracker::Fit(Sample(dropped, 3, 0.0, 1.0 / 30), TrackerOptions{}, p, m);
  EXPECT_EQ(m, MotionClass::kFreeFall);
  // Two samples are not enough (free_fall_prior_samples = 3), nor is a slow rise (a person on
  // a ramp, a lift), nor a fast level motion (a reciprocating sphere at 6 m/s).
  Tracker::Fit(Sample(thrown, 2, 0.0, 1.0 / 30), TrackerOptions{}, p, m);
  EXPECT_EQ(m, MotionClass::kConstantVelocity);
  const Motion ramp = Ballistic({0.0, 0.0, 1.0}, {1.5, 0.0, 1.0}, Eigen::Vector3d::Zero());
  Tracker::Fit(Sample(ramp, 5, 0.0, 1.0 / 30), TrackerOptions{}, p, m);
  EXPECT_EQ(m, MotionClass::kConstantVelocity);
  const Motion level = Ballistic({8.0, 4.0, 2.0}, {0.0, -6.0, 0.0}, Eigen::Vector3d::Zero());
  Tracker::Fit(Sample(level, 5, 0.0, 1.0 / 30), TrackerOptions{}, p, m);
  EXPECT_EQ(m, MotionClass::kConstantVelocity);
  // Once the history spans min_free_fall_span_s, the quadratic test decides, whatever the speed:
  // a drone climbing steadily at 3 m/s for 0.3 s is not falling.
  const Motion climb = Ballistic({0.0, 0.0, 1.0}, {0.0, 0.0, 3.0}, Eigen::Vector3d::Zero());
  Tracker::Fit(Sample(climb, 10, 0.0, 1.0 / 30), TrackerOptions{}, p, m);
  EXPECT_EQ(m, MotionClass::kConstantVelocity);
  // ... and before that the prior takes it for free fall (the price of the prior), unless off.
  Tracker::Fit(Sample(climb, 4, 0.0, 1.0 / 30), TrackerOptions{}, p, m);
  EXPECT_EQ(m, MotionClass::kFreeFall);
  TrackerOptions off;
  off.free_fall_prior_vz_mps = 0.0;
  Tracker::Fit(Sample(climb, 4, 0.0, 1.0 / 30), off, p, m);
  EXPECT_EQ(m, MotionClass::kConstantVelocity);
}

// The prior wants a fall (or a rise) in every step: one displaced center is not one. Three
// centers 1/30 s apart, the first 0.17 m too high (a sphere half in view) and two level ones,
// fit -2.49 m/s, beyond the 2 m/s of the prior; without the step check (fraction 0) that was
// free fall. A ball dropped at -2.9 m/s with +-0.02 m of alternating noise on its centers
// (steps of 0.073-0.164 m against the 0.033 m needed) stays in free fall.
TEST(TrackerFit, TheFreeFallPriorNeedsEveryStepToRiseOrFall) {
  TrackerOptions steps_off;
  steps_off.free_fall_prior_step_fraction = 0.0;
  // Free fall on the fit's speed alone, constant velocity with the default step check.
  const auto only_without_steps = [&](const History& h) {
    PolynomialTrajectory p;
    MotionClass m;
    Tracker::Fit(h, steps_off, p, m);
    EXPECT_EQ(m, MotionClass::kFreeFall);
    Tracker::Fit(h, TrackerOptions{}, p, m);
    EXPECT_EQ(m, MotionClass::kConstantVelocity);
    return p;
  };
  const History glitch{{1.0, Eigen::Vector3d(15.0, 3.3, 2.17)},
                       {1.0 + kDt, Eigen::Vector3d(15.0, 3.1, 2.0)},
                       {1.0 + 2 * kDt, Eigen::Vector3d(15.0, 2.9, 2.0)}};
  EXPECT_NEAR(only_without_steps(glitch).coeffs[1].y(), -0.2 / kDt, 1e-9);
  // Displaced the other way (the first center low: a rise of 2.49 m/s), the same.
  History low = glitch;
  low[0].second.z() = 1.83;
  only_without_steps(low);
  // Fraction 0 is the fit's speed alone: a step against the fit does not veto it either.
  History against = glitch;
  against[2].second.z() = 2.01;
  only_without_steps(against);

  const Motion dropped = Ballistic({0.0, 0.0, 3.0}, {0.0, 0.0, -2.9}, kG);
  for (int n : {3, 4, 5}) {
    History h = Sample(dropped, n, 0.0, kDt);
    for (std::size_t k = 0; k < h.size(); ++k) h[k].second.z() += (k % 2 == 0 ? 0.02 : -0.02);
    PolynomialTrajectory p;
    MotionClass m;
    Tracker::Fit(h, TrackerOptions{}, p, m);
    EXPECT_EQ(m, MotionClass::kFreeFall) << n << " samples";
  }
  // A step that is a fall but slower than the fraction asks is not enough: 0.03 m in 1/30 s
  // (0.9 m/s) against 0.5 x 2 m/s.
  History slow_step = Sample(dropped, 3, 0.0, kDt);
  slow_step[2].second.z() = slow_step[1].second.z() - 0.03;
  slow_step[0].second.z() = slow_step[1].second.z() + 0.2;
  only_without_steps(slow_step);
}

// ---------------------------------------------------------------------------------------------
// Track life cycle (spec 20 section 2.4). Frames every 1/32 s so that every time, and every
// difference of times, is exact: "more than max_coast_s after last seen" is then unambiguous.

constexpr double kLifeDt = 1.0 / 32.0;

TEST(TrackerLife, ConfirmedAfterThreeDetectionsCoastsThenRemoved) {
  const Motion truth = Ballistic({0.0, 0.0, 1.0}, {0.5, 0.25, 0.0}, Eigen::Vector3d::Zero());
  const std::vector<Eigen::Vector3d> offsets = BlobOffsets(4);
  Tracker tracker;
  std::uint32_t id = 0;
  for (int k = 0; k < 10; ++k) {
    const double t = k * kLifeDt;
    Points points;
    AddBlob(points, truth(t), offsets);
    ASSERT_TRUE(tracker.Update(t, points).ok());
    ASSERT_EQ(tracker.tracks().size(), 1u) << "frame " << k;
    const TrackedObstacle& tr = tracker.tracks()[0];
    if (k == 0) id = tr.id;
    EXPECT_EQ(tr.id, id) << "frame " << k;
    EXPECT_EQ(tr.detections, k + 1);
    EXPECT_EQ(tracker.IsConfirmed(tr), k >= 2) << "frame " << k;
    EXPECT_EQ(tracker.ConfirmedTracks().size(), k >= 2 ? 1u : 0u) << "frame " << k;
  }
  const double t_last = 9 * kLifeDt;
  const TrackedObstacle seen = tracker.tracks()[0];
  // No detections: the track coasts on its prediction up to and including 1.0 s after last seen.
  for (int k = 1; k <= 32; ++k) {
    const double t = t_last + k * kLifeDt;
    ASSERT_TRUE(tracker.Update(t, {}).ok());
    SCOPED_TRACE("coasting " + std::to_string(t - t_last) + " s");
    ASSERT_EQ(tracker.tracks().size(), 1u);
    ASSERT_EQ(tracker.ConfirmedTracks().size(), 1u);
    const TrackedObstacle& tr = tracker.tracks()[0];
    EXPECT_EQ(tr.id, id);
    EXPECT_EQ(tr.last_seen_s, t_last);
    EXPECT_EQ(tr.detections, 10);
    EXPECT_LT((tr.box.center_W - seen.prediction.Position(t)).norm(), 1e-12) << "the box moves with the prediction";
    EXPECT_LT((tr.box.center_W - truth(t)).norm(), 1e-6);
    EXPECT_EQ(tr.box.half_size, seen.box.half_size);
    EXPECT_EQ(tracker.stats().removed, 0u);
  }
  // The first update more than 1.0 s after last seen removes it.
  ASSERT_TRUE(tracker.Update(t_last + 33 * kLifeDt, {}).ok());
  EXPECT_TRUE(tracker.tracks().empty());
  EXPECT_TRUE(tracker.ConfirmedTracks().empty());
  EXPECT_EQ(tracker.stats().removed, 1u);
  // The object comes back: a new track with a new id, unconfirmed again.
  Points points;
  AddBlob(points, truth(2.0), offsets);
  ASSERT_TRUE(tracker.Update(2.0, points).ok());
  ASSERT_EQ(tracker.tracks().size(), 1u);
  EXPECT_NE(tracker.tracks()[0].id, id);
  EXPECT_EQ(tracker.tracks()[0].detections, 1);
  EXPECT_TRUE(tracker.ConfirmedTracks().empty());
  EXPECT_EQ(tracker.stats().born, 1u);
}

TEST(TrackerLife, UnconfirmedTrackAlsoExpires) {
  const std::vector<Eigen::Vector3d> offsets = BlobOffsets(5);
  Tracker tracker;
  Points points;
  AddBlob(points, {1.0, 1.0, 1.0}, offsets);
  ASSERT_TRUE(tracker.Update(0.0, points).ok());
  ASSERT_TRUE(tracker.Update(1.0, {}).ok());
  ASSERT_EQ(tracker.tracks().size(), 1u);
  EXPECT_TRUE(tracker.ConfirmedTracks().empty());
  EXPECT_LT((tracker.tracks()[0].box.center_W - Eigen::Vector3d(1.0, 1.0, 1.0)).norm(), 1e-6);
  ASSERT_TRUE(tracker.Update(1.0 + kLifeDt, {}).ok());
  EXPECT_TRUE(tracker.tracks().empty());
}

TEST(TrackerLife, ShortGapKeepsTheIdentity) {
  // Unseen for 0.5 s (< max_coast_s), the object reappears where the prediction says.
  const Motion truth = Ballistic({0.0, 0.0, 1.0}, {1.0, 0.0, 0.0}, Eigen::Vector3d::Zero());
  const std::vector<Eigen::Vector3d> offsets = BlobOffsets(6);
  Tracker tracker;
  std::uint32_t id = 0;
  for (int k = 0; k < 40; ++k) {
    const double t = k * kLifeDt;
    Points points;
    if (k < 8 || k >= 24) AddBlob(points, truth(t), offsets);
    ASSERT_TRUE(tracker.Update(t, points).ok());
    ASSERT_EQ(tracker.tracks().size(), 1u) << "frame " << k;
    if (k == 0) id = tracker.tracks()[0].id;
    EXPECT_EQ(tracker.tracks()[0].id, id) << "frame " << k;
  }
  EXPECT_EQ(tracker.tracks()[0].detections, 8 + 16);
  EXPECT_LT((tracker.tracks()[0].v_W - Eigen::Vector3d(1.0, 0.0, 0.0)).norm(), 1e-6);
}

TEST(TrackerLife, ExpiredTrackIsNotRevivedWhenNoFrameArrivedMeanwhile) {
  // Seen 3 times, then the next frame comes 1.5 s later with the object at the same place. The
  // track has been without detection for more than max_coast_s: it is dead, and the detection
  // must start a new track. The outcome must not depend on whether empty frames were delivered
  // in the gap (the twin below receives them and removes the track on time).
  // Fixed bug, kept as a regression test: Tracker::Update associates detections with every live track before it applies the
  // max_coast_s removal, and removes only unmatched tracks, so a track unseen for longer than
  // max_coast_s is revived (old id, old detection count, confirmed at once) whenever no update
  // happened during the gap. The expiry check should run before association.
  const std::vector<Eigen::Vector3d> offsets = BlobOffsets(7);
  Points blob;
  AddBlob(blob, {2.0, 0.0, 1.0}, offsets);
  Tracker tracker, twin;
  for (int k = 0; k < 3; ++k) {
    ASSERT_TRUE(tracker.Update(k * kLifeDt, blob).ok());
    ASSERT_TRUE(twin.Update(k * kLifeDt, blob).ok());
  }
  const std::uint32_t old_id = tracker.tracks()[0].id;
  const double t_back = 2 * kLifeDt + 1.5;
  for (double t = 3 * kLifeDt; t < t_back; t += kLifeDt) ASSERT_TRUE(twin.Update(t, {}).ok());
  ASSERT_TRUE(twin.Update(t_back, blob).ok());
  ASSERT_TRUE(tracker.Update(t_back, blob).ok());
  ASSERT_EQ(twin.tracks().size(), 1u);
  EXPECT_NE(twin.tracks()[0].id, old_id);
  ASSERT_EQ(tracker.tracks().size(), 1u);
  EXPECT_NE(tracker.tracks()[0].id, old_id) << "a track unseen for 1.5 s was revived";
  EXPECT_EQ(tracker.tracks()[0].detections, 1);
  EXPECT_TRUE(tracker.ConfirmedTracks().empty());
}

TEST(TrackerLife, NewTracksGetNewIds) {
  const std::vector<Eigen::Vector3d> offsets = BlobOffsets(8);
  Tracker tracker;
  std::set<std::uint32_t> ids;
  // Three objects at once, then repeatedly one that appears for one frame and expires.
  Points three;
  AddBlob(three, {0.0, 0.0, 1.0}, offsets);
  AddBlob(three, {3.0, 0.0, 1.0}, offsets);
  AddBlob(three, {0.0, 3.0, 1.0}, offsets);
  ASSERT_TRUE(tracker.Update(0.0, three).ok());
  ASSERT_EQ(tracker.tracks().size(), 3u);
  for (const TrackedObstacle& tr : tracker.tracks()) ids.insert(tr.id);
  EXPECT_EQ(ids.size(), 3u);
  double t = 0.0;
  for (int round = 0; round < 5; ++round) {
    t += 1.5;
    Points one;
    AddBlob(one, {10.0 + 5.0 * round, 0.0, 1.0}, offsets);
    ASSERT_TRUE(tracker.Update(t, one).ok());
    ASSERT_EQ(tracker.tracks().size(), 1u) << "round " << round;
    EXPECT_TRUE(ids.insert(tracker.tracks()[0].id).second) << "id " << tracker.tracks()[0].id << " reused";
  }
}

// ---------------------------------------------------------------------------------------------
// Association (spec 20 section 2.3)

TEST(TrackerAssociation, CrossingObjectsKeepTheirIdentities) {
  // A moves along (3, 7/6) m/s and passes the origin at t = 1.0 s; B moves along (-3, 7/6) m/s
  // and passes it at t = 1.6 s. The paths cross at an angle of 42 degrees; the objects pass each
  // other at t = 1.3 s (frame 39), 0.7 m apart. Blobs of radius 0.15 m leave a gap of at least
  // 0.4 m > eps, so the clusters stay separate.
  constexpr double kVy = 7.0 / 6.0;
  const Motion a = [](double t) { return Eigen::Vector3d(3.0 * (t - 1.0), kVy * (t - 1.0), 1.2); };
  const Motion b = [](double t) { return Eigen::Vector3d(-3.0 * (t - 1.6), kVy * (t - 1.6), 1.2); };
  const std::vector<Eigen::Vector3d> offsets_a = BlobOffsets(9, 30, 0.15);
  const std::vector<Eigen::Vector3d> offsets_b = BlobOffsets(10, 30, 0.15);
  Tracker tracker;
  std::uint32_t id_a = 0, id_b = 0;
  double closest = 1e9;
  for (int k = 0; k <= 78; ++k) {
    const double t = k * kDt;
    closest = std::min(closest, (a(t) - b(t)).norm());
    Points points;
    AddBlob(points, a(t), offsets_a);
    AddBlob(points, b(t), offsets_b);
    ASSERT_TRUE(tracker.Update(t, points).ok());
    SCOPED_TRACE("frame " + std::to_string(k));
    ASSERT_EQ(tracker.detections().size(), 2u) << "the clusters merged: the test geometry is wrong";
    ASSERT_EQ(tracker.tracks().size(), 2u);
    if (k == 0) {
      const auto& tr = tracker.tracks();
      const bool first_is_a = (tr[0].box.center_W - a(t)).norm() < (tr[1].box.center_W - a(t)).norm();
      id_a = first_is_a ? tr[0].id : tr[1].id;
      id_b = first_is_a ? tr[1].id : tr[0].id;
      ASSERT_NE(id_a, id_b);
    }
    for (const TrackedObstacle& tr : tracker.tracks()) {
      ASSERT_TRUE(tr.id == id_a || tr.id == id_b) << "a new track appeared";
      const Eigen::Vector3d truth = tr.id == id_a ? a(t) : b(t);
      EXPECT_LT((tr.box.center_W - truth).norm(), 1e-5) << "track " << tr.id << " left its object";
      if (k >= 2) {
        EXPECT_LT((tr.prediction.Position(t + 0.5) - (tr.id == id_a ? a(t + 0.5) : b(t + 0.5))).norm(), 1e-5);
      }
    }
  }
  EXPECT_NEAR(closest, 0.7, 1e-9);
}

TEST(TrackerAssociation, ReversalRestartsTheFitWithinFiveFrames) {
  // A blob reciprocating along x at 3 m/s, reversing instantly every 30 frames (1 s). Without
  // the restart, the 2 s line fit would still point the old way for many frames.
  constexpr double kSpeed = 3.0;
  constexpr int kLeg = 30;
  const std::vector<Eigen::Vector3d> offsets = BlobOffsets(11);
  for (const int keep : {0, 1, 2}) {
    TrackerOptions options;
    options.maneuver_keep = keep;
    Tracker tracker(options);
    Eigen::Vector3d center(0.0, 1.0, 1.5);
    std::uint32_t id = 0;
    for (int k = 0; k <= 4 * kLeg; ++k) {
      const double t = k * kDt;
      const double dir_in = ((k - 1) / kLeg) % 2 == 0 ? 1.0 : -1.0;  // direction of the step into frame k
      if (k > 0) center.x() += dir_in * kSpeed * kDt;
      Points points;
      AddBlob(points, center, offsets);
      ASSERT_TRUE(tracker.Update(t, points).ok());
      SCOPED_TRACE("maneuver_keep " + std::to_string(keep) + " frame " + std::to_string(k));
      ASSERT_EQ(tracker.tracks().size(), 1u);
      const TrackedObstacle& tr = tracker.tracks()[0];
      if (k == 0) id = tr.id;
      EXPECT_EQ(tr.id, id) << "the reversal started a new track";
      const int since = k % kLeg;  // frames since the last reversal
      if (k >= 3 && since == 0) {
        // At a turning point: the velocity still points the old way (dir_in).
        EXPECT_NEAR(tr.v_W.x(), dir_in * kSpeed, 0.05);
      }
      if (k > kLeg && since == 5) {
        // Five frames after a reversal: the fit has restarted on the new leg (dir_in again).
        EXPECT_GT(dir_in * tr.v_W.x(), 0.0);
        EXPECT_GT(dir_in * tr.prediction.Velocity(t + 0.5).x(), 0.0);
        EXPECT_NEAR(tr.v_W.x(), dir_in * kSpeed, 0.05);
      }
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Bad input (spec 20 "validate inputs", style.md items 5 and 10)

TEST(TrackerInput, BadFramesAreRefusedAndLeaveTheStateUnchanged) {
  const Motion truth = Ballistic({0.0, 0.0, 1.0}, {1.0, 0.5, 0.0}, Eigen::Vector3d::Zero());
  const std::vector<Eigen::Vector3d> offsets = BlobOffsets(12);
  const auto frame = [&](double t) {
    Points p;
    AddBlob(p, truth(t), offsets);
    return p;
  };
  Tracker tracker, reference;  // the reference never sees the bad frames
  for (int k = 0; k < 5; ++k) {
    ASSERT_TRUE(tracker.Update(k * kDt, frame(k * kDt)).ok());
    ASSERT_TRUE(reference.Update(k * kDt, frame(k * kDt)).ok());
  }
  const std::vector<TrackedObstacle> before = tracker.tracks();
  const TrackerStats stats = tracker.stats();
  const std::size_t detections = tracker.detections().size();
  const auto expect_unchanged = [&](const char* what) {
    SCOPED_TRACE(what);
    ExpectSameTracks(before, tracker.tracks());
    EXPECT_EQ(tracker.stats().points, stats.points);
    EXPECT_EQ(tracker.stats().detections, stats.detections);
    EXPECT_EQ(tracker.stats().matched, stats.matched);
    EXPECT_EQ(tracker.detections().size(), detections);
  };
  const double t_now = 4 * kDt;

  Status s = tracker.Update(t_now - 0.01, frame(t_now));
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("backwards"), std::string::npos) << s.message();
  expect_unchanged("time backwards");

  Points nan_point = frame(t_now + kDt);
  nan_point[5].y() = std::numeric_limits<float>::quiet_NaN();
  s = tracker.Update(t_now + kDt, nan_point);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("point 5"), std::string::npos) << s.message();
  EXPECT_NE(s.message().find("finite"), std::string::npos) << s.message();
  expect_unchanged("NaN point");

  // A refused frame far in the future must not move the clock either.
  Points inf_point = frame(t_now + kDt);
  inf_point[0].z() = -std::numeric_limits<float>::infinity();
  s = tracker.Update(100.0, inf_point);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("point 0"), std::string::npos) << s.message();
  expect_unchanged("infinite point");

  s = tracker.Update(std::numeric_limits<double>::quiet_NaN(), frame(t_now));
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("time"), std::string::npos) << s.message();
  expect_unchanged("NaN time");

  // Afterwards the tracker continues exactly like one that never saw the bad frames.
  for (int k = 5; k < 12; ++k) {
    const Status ok = tracker.Update(k * kDt, frame(k * kDt));
    ASSERT_TRUE(ok.ok()) << ok.message();
    ASSERT_TRUE(reference.Update(k * kDt, frame(k * kDt)).ok());
    ExpectSameTracks(reference.tracks(), tracker.tracks());
  }
}

TEST(TrackerInput, EqualTimesAreAccepted) {
  Tracker tracker;
  Points points;
  AddBlob(points, {0.0, 0.0, 1.0}, BlobOffsets(13));
  ASSERT_TRUE(tracker.Update(1.0, points).ok());
  EXPECT_TRUE(tracker.Update(1.0, points).ok());
}

TEST(TrackerOptionsTest, DefaultsAreValidAndMatchTheSpec) {
  const TrackerOptions o;
  EXPECT_TRUE(o.Validate().ok()) << o.Validate().message();
  EXPECT_EQ(o.confirm_detections, 3);    // spec 20 section 2.4
  EXPECT_EQ(o.max_coast_s, 1.0);         // spec 20 section 2.4
  EXPECT_EQ(o.fit_window_s, 2.0);        // spec 20 section 2.5
  EXPECT_NO_THROW(Tracker{o});
}

TEST(TrackerOptionsTest, InvalidOptionsNameTheFieldAndThrowFromTheConstructor) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  struct Case {
    const char* field;
    std::function<void(TrackerOptions&)> set;
  };
  const std::vector<Case> cases{
      {"cluster_eps_m", [](TrackerOptions& o) { o.cluster_eps_m = 0.0; }},
      {"cluster_eps_m", [&](TrackerOptions& o) { o.cluster_eps_m = nan; }},
      {"cluster_min_points", [](TrackerOptions& o) { o.cluster_min_points = 0; }},
      {"min_cluster_points", [](TrackerOptions& o) { o.min_cluster_points = 0; }},
      {"gate_m", [](TrackerOptions& o) { o.gate_m = 0.0; }},
      {"gate_m", [](TrackerOptions& o) { o.gate_m = -1.5; }},
      {"gate_m", [&](TrackerOptions& o) { o.gate_m = nan; }},
      {"gate_m", [&](TrackerOptions& o) { o.gate_m = inf; }},
      {"size_weight", [](TrackerOptions& o) { o.size_weight = -0.1; }},
      {"confirm_detections", [](TrackerOptions& o) { o.confirm_detections = 0; }},
      {"max_coast_s", [](TrackerOptions& o) { o.max_coast_s = 0.0; }},
      {"fit_window_s", [](TrackerOptions& o) { o.fit_window_s = -2.0; }},
      {"free_fall_tolerance_mps2", [](TrackerOptions& o) { o.free_fall_tolerance_mps2 = 0.0; }},
      {"min_free_fall_span_s", [](TrackerOptions& o) { o.min_free_fall_span_s = -0.2; }},
      {"free_fall_prior_vz_mps", [](TrackerOptions& o) { o.free_fall_prior_vz_mps = -2.0; }},
      {"free_fall_prior_vz_mps", [&](TrackerOptions& o) { o.free_fall_prior_vz_mps = nan; }},
      {"free_fall_prior_samples", [](TrackerOptions& o) { o.free_fall_prior_samples = 1; }},
      {"free_fall_prior_step_fraction", [](TrackerOptions& o) { o.free_fall_prior_step_fraction = 1.5; }},
      {"free_fall_prior_step_fraction", [&](TrackerOptions& o) { o.free_fall_prior_step_fraction = nan; }},
      {"reacquire_gate_m", [](TrackerOptions& o) { o.reacquire_gate_m = -1.0; }},
      {"reacquire_speed_mps", [](TrackerOptions& o) { o.reacquire_speed_mps = -3.0; }},
      {"truncation_margin_deg", [](TrackerOptions& o) { o.truncation_margin_deg = 50.0; }},
      {"truncation_margin_deg", [&](TrackerOptions& o) { o.truncation_margin_deg = nan; }},
      {"truncated_weight", [](TrackerOptions& o) { o.truncated_weight = 0.0; }},
      {"truncated_weight", [](TrackerOptions& o) { o.truncated_weight = 1.5; }},
      {"min_full_views", [](TrackerOptions& o) { o.min_full_views = -1; }},
      {"occlusion_margin_deg", [](TrackerOptions& o) { o.occlusion_margin_deg = -1.0; }},
      {"occlusion_margin_deg", [&](TrackerOptions& o) { o.occlusion_margin_deg = nan; }},
      {"occlusion_depth_m", [](TrackerOptions& o) { o.occlusion_depth_m = -0.1; }},
      {"maneuver_threshold_m", [](TrackerOptions& o) { o.maneuver_threshold_m = 0.0; }},
      {"maneuver_keep", [](TrackerOptions& o) { o.maneuver_keep = -1; }},
      {"voxel_m", [](TrackerOptions& o) { o.voxel_m = 0.0; }},
      {"voxel_m", [&](TrackerOptions& o) { o.voxel_m = nan; }},
      {"fit_time_constant_s", [](TrackerOptions& o) { o.fit_time_constant_s = -0.5; }},
      {"size_smoothing", [](TrackerOptions& o) { o.size_smoothing = 1.5; }},
      {"size_smoothing", [](TrackerOptions& o) { o.size_smoothing = -0.1; }},
  };
  for (const Case& c : cases) {
    TrackerOptions o;
    c.set(o);
    const Status s = o.Validate();
    ASSERT_FALSE(s.ok()) << c.field;
    EXPECT_NE(s.message().find(c.field), std::string::npos) << "message '" << s.message() << "' for " << c.field;
    try {
      Tracker tracker(o);
      ADD_FAILURE() << "constructor accepted invalid " << c.field;
    } catch (const dynfly::Error& e) {
      EXPECT_NE(std::string(e.what()).find(c.field), std::string::npos) << e.what();
    }
  }
}

TEST(TrackerOptionsTest, MaxDepthCompletionIsValidated) {
  // Fixed bug, kept as a regression test: TrackerOptions::Validate does not check max_depth_completion_m. A negative cap places
  // every completed center in front of the visible surface, and NaN silently disables the cap
  // (std::min(lateral, NaN) returns lateral); style.md item 3 asks Validate to name the field.
  for (const double bad : {-0.5, std::numeric_limits<double>::quiet_NaN()}) {
    TrackerOptions o;
    o.max_depth_completion_m = bad;
    const Status s = o.Validate();
    EXPECT_FALSE(s.ok()) << "max_depth_completion_m = " << bad << " accepted";
    if (!s.ok()) {
      EXPECT_NE(s.message().find("max_depth_completion_m"), std::string::npos) << s.message();
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Depth completion (tracker.hpp): with the sensor origin, the center goes to the nearest depth
// plus the lateral half width (capped) along the view direction, at the mean lateral position.

// The half of a sphere that faces a sensor at o: rings at polar angles 0 to 90 degrees from the
// direction towards o, each with equally spaced azimuths, so the points' mean lies on the axis
// o-c, the nearest point is at depth |c - o| - r and the widest ring has lateral radius r.
Points VisibleHemisphere(const Eigen::Vector3d& o, const Eigen::Vector3d& c, double r, double spacing_m = 0.04) {
  const Eigen::Vector3d d = (c - o).normalized();
  const Eigen::Vector3d e1 = d.unitOrthogonal();
  const Eigen::Vector3d e2 = d.cross(e1);
  const int rings = static_cast<int>(std::ceil(0.5 * M_PI * r / spacing_m));
  Points points;
  for (int k = 0; k <= rings; ++k) {
    const double theta = 0.5 * M_PI * k / rings;
    const int n = k == 0 ? 1 : std::max(3, static_cast<int>(std::ceil(2.0 * M_PI * r * std::sin(theta) / spacing_m)));
    for (int j = 0; j < n; ++j) {
      const double phi = 2.0 * M_PI * j / n;
      const Eigen::Vector3d q =
          c + r * (-std::cos(theta) * d + std::sin(theta) * (std::cos(phi) * e1 + std::sin(phi) * e2));
      points.push_back(q.cast<float>());
    }
  }
  return points;
}

Eigen::Vector3d Mean(const Points& points) {
  Eigen::Vector3d m = Eigen::Vector3d::Zero();
  for (const Eigen::Vector3f& p : points) m += p.cast<double>();
  return m / static_cast<double>(points.size());
}

Eigen::Vector3d HalfSizeAbout(const Points& points, const Eigen::Vector3d& center) {
  Eigen::Vector3d h = Eigen::Vector3d::Zero();
  for (const Eigen::Vector3f& p : points) h = h.cwiseMax((p.cast<double>() - center).cwiseAbs());
  return h;
}

TEST(TrackerDepthCompletion, RecoversTheCenterOfASphereSeenFromOneSide) {
  const Eigen::Vector3d o(0.0, 0.0, 1.0);
  for (const Eigen::Vector3d& c : {Eigen::Vector3d(5.0, 1.0, 1.5), Eigen::Vector3d(-3.0, -2.0, 0.2),
                                   Eigen::Vector3d(0.5, 4.0, 3.0)}) {
    SCOPED_TRACE("center " + FormatFieldValue(c));
    const double r = 0.25;
    const Points points = VisibleHemisphere(o, c, r);
    Tracker tracker;
    ASSERT_TRUE(tracker.Update(0.0, points, &o).ok());
    ASSERT_EQ(tracker.detections().size(), 1u);
    const Cuboid& box = tracker.detections()[0].box;
    EXPECT_LT((box.center_W - c).norm(), 1e-5);
    EXPECT_LT((box.half_size - HalfSizeAbout(points, c)).norm(), 1e-5) << "half sizes measured from the completed center";
    // Without the origin, or with completion off, the center is the plain mean (in front of c).
    Tracker plain;
    ASSERT_TRUE(plain.Update(0.0, points).ok());
    ASSERT_EQ(plain.detections().size(), 1u);
    EXPECT_LT((plain.detections()[0].box.center_W - Mean(points)).norm(), 1e-6);
    EXPECT_GT((plain.detections()[0].box.center_W - c).norm(), 0.05);
    TrackerOptions off;
    off.complete_depth = false;
    Tracker disabled(off);
    ASSERT_TRUE(disabled.Update(0.0, points, &o).ok());
    ASSERT_EQ(disabled.detections().size(), 1u);
    EXPECT_LT((disabled.detections()[0].box.center_W - Mean(points)).norm(), 1e-6);
  }
}

TEST(TrackerDepthCompletion, HiddenDepthIsCapped) {
  // A sphere of radius 0.8 m: lateral half width 0.8 m, capped at max_depth_completion_m 0.5 m,
  // so the center lands 0.3 m in front of the true one along the view direction.
  const Eigen::Vector3d o(0.0, 0.0, 1.0), c(6.0, 0.0, 1.0);
  const Points points = VisibleHemisphere(o, c, 0.8, 0.08);
  Tracker tracker;
  ASSERT_TRUE(tracker.Update(0.0, points, &o).ok());
  ASSERT_EQ(tracker.detections().size(), 1u);
  EXPECT_LT((tracker.detections()[0].box.center_W - (c - 0.3 * (c - o).normalized())).norm(), 1e-5);
  TrackerOptions wide;
  wide.max_depth_completion_m = 1.0;
  Tracker uncapped(wide);
  ASSERT_TRUE(uncapped.Update(0.0, points, &o).ok());
  ASSERT_EQ(uncapped.detections().size(), 1u);
  EXPECT_LT((uncapped.detections()[0].box.center_W - c).norm(), 1e-5);
}

TEST(TrackerDepthCompletion, MovingSphereIsPredictedFromItsCompletedCenters) {
  // The visible half turns as the sphere passes the sensor; the completed centers stay on the
  // true path, so the constant-velocity prediction is exact.
  const Eigen::Vector3d o(0.0, 0.0, 1.0);
  const Motion truth = Ballistic({4.0, -2.0, 1.5}, {0.0, 1.5, 0.2}, Eigen::Vector3d::Zero());
  Tracker tracker(Unbiased());
  for (int k = 0; k < 40; ++k) {
    const double t = k * kDt;
    ASSERT_TRUE(tracker.Update(t, VisibleHemisphere(o, truth(t), 0.25), &o).ok());
    if (k < 2) continue;
    ASSERT_EQ(tracker.ConfirmedTracks().size(), 1u) << "frame " << k;
    const TrackedObstacle tr = tracker.ConfirmedTracks()[0];
    EXPECT_EQ(tr.motion, MotionClass::kConstantVelocity) << "frame " << k;
    EXPECT_LT((tr.prediction.Position(t + 1.0) - truth(t + 1.0)).norm(), 1e-4) << "frame " << k;
  }
}

TEST(TrackerInput, NonFiniteSensorOriginIsRefusedAndLeavesTheStateUnchanged) {
  // Fixed bug, kept as a regression test: Tracker::Update checks the sensor origin only after it has set last_t_s_ = t_s and
  // reset stats_, so a refused frame still moves the clock forward (a later valid frame with an
  // earlier time is then refused as "time goes backwards") and stats() no longer describe the
  // last accepted frame. The header promises "the state is left as it was".
  const std::vector<Eigen::Vector3d> offsets = BlobOffsets(14);
  const Motion truth = Ballistic({0.0, 0.0, 1.0}, {1.0, 0.0, 0.0}, Eigen::Vector3d::Zero());
  const auto frame = [&](double t) {
    Points p;
    AddBlob(p, truth(t), offsets);
    return p;
  };
  const Eigen::Vector3d o(0.0, -3.0, 1.0);
  Tracker tracker;
  for (int k = 0; k < 5; ++k) ASSERT_TRUE(tracker.Update(k * kDt, frame(k * kDt), &o).ok());
  const std::vector<TrackedObstacle> before = tracker.tracks();
  const TrackerStats stats = tracker.stats();
  const Eigen::Vector3d bad(std::numeric_limits<double>::quiet_NaN(), 0.0, 1.0);
  const Status s = tracker.Update(10.0, frame(10.0), &bad);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("origin"), std::string::npos) << s.message();
  ExpectSameTracks(before, tracker.tracks());
  EXPECT_EQ(tracker.stats().points, stats.points);
  EXPECT_EQ(tracker.stats().detections, stats.detections);
  EXPECT_EQ(tracker.stats().matched, stats.matched);
  const Status next = tracker.Update(5 * kDt, frame(5 * kDt), &o);
  EXPECT_TRUE(next.ok()) << "the refused frame moved the clock: " << next.message();
}

TEST(TrackerCuboid, DistantVoxelsAreNotMerged) {
  // Two objects exactly 2^21 voxels apart along x (voxel_m 0.01: 20971.52 m, a long but
  // possible flight with a fine voxel). Each must give its own detection at its own center.
  // Fixed bug, kept as a regression test: the thinning step identified voxels by a packed key of 21 bits per axis
  // (documented range: cells -2^20..2^20-1, i.e. +-10.5 km at voxel_m 0.01, +-157 km at the
  // 0.15 m default) and wraps outside it. The tracker neither refuses points beyond that range
  // nor handles them: the two objects' voxels get equal keys and are averaged into
  // representatives about 10.5 km from either, and the frame yields one detection mixing both.
  // (In Dbscan the same key range only costs extra distance tests.) Low severity at the default
  // voxel size; keying on the full cell indices fixes it.
  TrackerOptions o;
  o.voxel_m = 0.01;
  const Eigen::Vector3d a(1.0, 2.0, 1.0);
  const Eigen::Vector3d b = a + Eigen::Vector3d(0.01 * (1 << 21), 0.0, 0.0);
  const std::vector<Eigen::Vector3d> offsets = BlobOffsets(15);
  Points points;
  AddBlob(points, a, offsets);
  AddBlob(points, b, offsets);
  Tracker tracker(o);
  ASSERT_TRUE(tracker.Update(0.0, points).ok());
  ASSERT_EQ(tracker.detections().size(), 2u);
  for (const Eigen::Vector3d& c : {a, b}) {
    double nearest = 1e300;
    for (const Detection& d : tracker.detections()) nearest = std::min(nearest, (d.box.center_W - c).norm());
    EXPECT_LT(nearest, 0.01) << "no detection at " << FormatFieldValue(c);
  }
}


// Review finding: a fast object at a low frame rate (a car at 6 m/s seen at 10 Hz moves 0.6 m
// a frame, above the maneuver threshold) was restarted every frame from a single sample and
// never got a velocity.
TEST(TrackerPrediction, FastObjectAtLowFrameRateGetsItsVelocity) {
  Tracker tracker;
  const std::vector<Eigen::Vector3d> offsets = BlobOffsets(11);
  const Eigen::Vector3d v(0.0, 6.0, 0.0);
  for (int f = 0; f < 6; ++f) {
    Points points;
    AddBlob(points, Eigen::Vector3d(20.0, -10.0, 1.0) + v * (0.1 * f), offsets);
    ASSERT_TRUE(tracker.Update(0.1 * f, points).ok());
  }
  ASSERT_EQ(tracker.tracks().size(), 1u);
  EXPECT_EQ(tracker.tracks()[0].motion, MotionClass::kConstantVelocity);
  EXPECT_LT((tracker.tracks()[0].v_W - v).norm(), 1e-6);
}

// Review finding: a frame too wide for the clustering grid threw after the clock had moved.
TEST(TrackerInput, FrameWiderThanTheGridIsRefusedAndLeavesTheStateUnchanged) {
  Tracker tracker;
  const std::vector<Eigen::Vector3d> offsets = BlobOffsets(12);
  Points near;
  AddBlob(near, Eigen::Vector3d(1.0, 1.0, 1.0), offsets);
  ASSERT_TRUE(tracker.Update(1.0, near).ok());
  Points wide = near;
  AddBlob(wide, Eigen::Vector3d(5e5, 1.0, 1.0), offsets);
  const Status s = tracker.Update(5.0, wide);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("span"), std::string::npos) << s.message();
  EXPECT_TRUE(tracker.Update(1.1, near).ok()) << "the refused frame moved the clock";
}

}  // namespace
}  // namespace dynfly::track

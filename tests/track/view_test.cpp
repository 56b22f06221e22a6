// Tracker with the sensor's view (tracker.hpp): clusters cut by the border of a pinhole view
// are told, their centers completed from the track's size, and a lost track is reacquired
// near where it was last measured. The objects are spheres whose visible half (towards the
// camera) is sampled and clipped to the camera's field of view, so the truth is known exactly.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "dynfly/core/field_of_view.hpp"
#include "dynfly/core/geometry.hpp"
#include "dynfly/track/tracker.hpp"

namespace dynfly::track {
namespace {

using Points = std::vector<Eigen::Vector3f>;
constexpr double kDt = 1.0 / 30.0;
constexpr double kDeg = M_PI / 180.0;

// A camera at the origin looking along +x (the simulator's depth camera: 87 x 58 degrees).
SensorView Camera() {
  SensorView v;
  v.T_WS = Pose::Identity();
  v.fov = FieldOfView::Pinhole(87.0 * kDeg, 58.0 * kDeg);
  return v;
}

// The half of a sphere of radius r at c (in W) that faces the camera, sampled every ~3 cm,
// keeping the points inside the view only (a pinhole's image, a spherical view's elevations).
Points SeenSphere(const Eigen::Vector3d& c, double r, const SensorView& view) {
  const Eigen::Vector3d d = (c - view.T_WS.p).normalized();
  const Eigen::Vector3d e1 = d.unitOrthogonal();
  const Eigen::Vector3d e2 = d.cross(e1);
  const double th = std::tan(0.5 * view.fov.hfov_rad);
  const double tv = std::tan(0.5 * view.fov.vfov_rad);
  const Eigen::Matrix3d R_SW = view.T_WS.R().transpose();
  Points out;
  const int rings = 16;
  for (int k = 0; k <= rings; ++k) {
    const double theta = 0.5 * M_PI * k / rings;
    const int n = k == 0 ? 1 : std::max(3, static_cast<int>(std::ceil(2.0 * M_PI * r * std::sin(theta) / 0.03)));
    for (int j = 0; j < n; ++j) {
      const double phi = 2.0 * M_PI * j / n;
      const Eigen::Vector3d q = c + r * (-std::cos(theta) * d + std::sin(theta) * (std::cos(phi) * e1 + std::sin(phi) * e2));
      const Eigen::Vector3d s = R_SW * (q - view.T_WS.p);
      const bool pinhole = view.fov.kind == FieldOfView::Kind::kPinhole;
      const double el = std::atan2(s.z(), std::hypot(s.x(), s.y()));
      const bool in_view = pinhole ? s.x() > 0.0 && std::abs(s.y()) <= th * s.x() && std::abs(s.z()) <= tv * s.x()
                                   : el >= view.fov.el_min_rad && el <= view.fov.el_max_rad;
      if (in_view) out.push_back(q.cast<float>());
    }
  }
  return out;
}

const Eigen::Vector3d kOrigin = Eigen::Vector3d::Zero();

TEST(TrackerView, ClustersAtTheBorderOfTheViewAreTruncated) {
  const SensorView view = Camera();
  const double r = 0.4;
  // Well inside the view: not cut.
  Tracker inside;
  ASSERT_TRUE(inside.Update(0.0, SeenSphere({5.0, 0.0, 0.0}, r, view), &kOrigin, &view).ok());
  ASSERT_EQ(inside.detections().size(), 1u);
  EXPECT_FALSE(inside.detections()[0].truncated());
  EXPECT_EQ(inside.detections()[0].borders, 0u);
  // Half out on the +y side (azimuth 43.5 degrees at 5 m is y = 4.75 m): cut at +y only.
  Tracker edge;
  ASSERT_TRUE(edge.Update(0.0, SeenSphere({5.0, 4.75, 0.0}, r, view), &kOrigin, &view).ok());
  ASSERT_EQ(edge.detections().size(), 1u);
  EXPECT_TRUE(edge.detections()[0].truncated());
  EXPECT_EQ(edge.detections()[0].borders, unsigned{ViewBorderTest::kPlusY});
  // At the bottom of the view.
  Tracker low;
  ASSERT_TRUE(low.Update(0.0, SeenSphere({5.0, 0.0, -2.77}, r, view), &kOrigin, &view).ok());
  ASSERT_EQ(low.detections().size(), 1u);
  EXPECT_EQ(low.detections()[0].borders, unsigned{ViewBorderTest::kMinusZ});
  // Without a view nothing is known to be cut.
  Tracker blind;
  ASSERT_TRUE(blind.Update(0.0, SeenSphere({5.0, 4.75, 0.0}, r, view), &kOrigin).ok());
  ASSERT_EQ(blind.detections().size(), 1u);
  EXPECT_FALSE(blind.detections()[0].truncated());
}

// A sphere crossing the view at constant velocity towards +y and out of it at the side: while
// it leaves, the centers of its cut clusters are biased towards the visible part; completed
// from the track's size they stay on the true path, and so does the prediction.
struct CrossingResult {
  double max_lateral_error_while_cut = 0.0;     // of the track's center across the ray to it, level (the cut axis)
  double max_prediction_error_while_cut = 0.0;  // at 1.0 s ahead
  int cut_frames = 0;
  Eigen::Vector3d half_size = Eigen::Vector3d::Zero();
};

// The camera at `camera` (pose and view); the sphere crosses its image from the left to the
// right edge at 5 m, 1 m right of the optical axis at t = 0; `use_view` passes the view on.
CrossingResult Cross(const SensorView& camera, bool use_view) {
  const double r = 0.4;
  const Eigen::Matrix3d R_WS = camera.T_WS.R();
  const Eigen::Vector3d p0 = camera.T_WS * Eigen::Vector3d(5.0, 1.0, 0.3);
  const Eigen::Vector3d v = R_WS * Eigen::Vector3d(0.0, 3.0, 0.0);
  const Eigen::Vector3d& origin = camera.T_WS.p;
  Tracker tracker;
  CrossingResult res;
  for (int k = 0; k < 40; ++k) {
    const double t = k * kDt;
    const Eigen::Vector3d c = p0 + v * t;
    const Points points = SeenSphere(c, r, camera);
    if (points.size() < 20) break;  // nearly gone
    EXPECT_TRUE(tracker.Update(t, points, &origin, use_view ? &camera : nullptr).ok());
    if (tracker.ConfirmedTracks().size() != 1) continue;
    const TrackedObstacle tr = tracker.ConfirmedTracks()[0];
    // Cut by the border: the true sphere reaches beyond azimuth 43.5 - 1 degrees (in S).
    const Eigen::Vector3d c_S = camera.T_WS.Inverse() * c;
    const bool cut = c_S.y() + r > std::tan(42.5 * kDeg) * (c_S.x() - r);
    if (!cut) continue;
    ++res.cut_frames;
    // The cut axis of the cluster's view frame: level (the camera's up made square to the ray)
    // and square to the ray from the camera to the sphere. Along the ray the center keeps the
    // depth completion's bias, weighted down in the fit.
    const Eigen::Vector3d lateral_W = R_WS.col(2).cross(c - origin).normalized();
    res.max_lateral_error_while_cut = std::max(res.max_lateral_error_while_cut, std::abs((tr.box.center_W - c).dot(lateral_W)));
    res.max_prediction_error_while_cut =
        std::max(res.max_prediction_error_while_cut, (tr.prediction.Position(t + 1.0) - (c + v)).norm());
    res.half_size = tr.box.half_size;
  }
  return res;
}

TEST(TrackerView, CutCentersAreCompletedFromTheTracksSize) {
  const SensorView view = Camera();
  const CrossingResult with_view = Cross(view, true);
  const CrossingResult blind = Cross(view, false);
  ASSERT_GE(with_view.cut_frames, 5);
  // Lateral completion from the known size: the center stays on the true path across the ray
  // (its depth keeps the depth completion's bias, up to 0.2 m for the last sliver, weighted
  // down in the fit), and the prediction within 0.06 m at 1 s.
  EXPECT_LT(with_view.max_lateral_error_while_cut, 0.01);
  EXPECT_LT(with_view.max_prediction_error_while_cut, 0.06);
  // Without the view the cut clusters pull the centers and the velocity back.
  EXPECT_GT(blind.max_lateral_error_while_cut, 0.15);
  EXPECT_GT(blind.max_prediction_error_while_cut, 0.25);
  // The size is the whole sphere's, not the cut clusters' (0.4 m; the visible half of a sphere
  // is a little less deep than wide).
  EXPECT_GT(with_view.half_size.y(), 0.35);
  EXPECT_LT(blind.half_size.y(), with_view.half_size.y() - 0.05);
}

TEST(TrackerView, CompletionHoldsForATurnedAndRaisedCamera) {
  // The camera yawed by 45 degrees (the box's extent along the image axes is then 1.41 r for
  // a sphere, not r), pitched down by 10 and away from the origin: the same crossing.
  for (const double yaw_deg : {45.0, -120.0}) {
    SCOPED_TRACE("yaw " + std::to_string(yaw_deg));
    SensorView view = Camera();
    view.T_WS = Pose::FromXyzRpy({2.0, -1.0, 1.5}, 0.0, 10.0 * kDeg, yaw_deg * kDeg);
    const CrossingResult with_view = Cross(view, true);
    const CrossingResult blind = Cross(view, false);
    ASSERT_GE(with_view.cut_frames, 5);
    EXPECT_LT(with_view.max_lateral_error_while_cut, 0.02);
    EXPECT_LT(with_view.max_prediction_error_while_cut, 0.1);
    EXPECT_GT(blind.max_lateral_error_while_cut, 0.15);
  }
}

// A track whose next cluster is cut by the view's border so much that its center is off by
// more than the maneuver threshold (here the camera turns away between two frames): the cut
// center cannot tell the object's position along the cut axis, so the fit must not restart
// (the track would leave the view predicted to stand still).
TEST(TrackerView, ACutClusterDoesNotRestartTheFit) {
  const double r = 0.4;
  const Eigen::Vector3d v(0.0, 2.0, 0.0);
  const Eigen::Vector3d p0(3.0, 1.0, 0.0);
  TrackerOptions o;
  o.min_full_views = 1000;  // no completion: the cut center stays where the visible sliver is
  Tracker tracker(o);
  SensorView view = Camera();
  for (int k = 0; k < 8; ++k) {
    const double t = k * kDt;
    ASSERT_TRUE(tracker.Update(t, SeenSphere(p0 + v * t, r, view), &kOrigin, &view).ok());
  }
  ASSERT_EQ(tracker.ConfirmedTracks().size(), 1u);
  const double vy_before = tracker.ConfirmedTracks()[0].v_W.y();
  ASSERT_NEAR(vy_before, 2.0, 0.2);
  // The camera turns 22 degrees to the right: only a sliver of the ball stays in view.
  const double t = 8 * kDt;
  const Eigen::Vector3d c = p0 + v * t;
  view.T_WS = Pose(Eigen::Quaterniond(Eigen::AngleAxisd(-22.0 * kDeg, Eigen::Vector3d::UnitZ())), kOrigin);
  ASSERT_TRUE(tracker.Update(t, SeenSphere(c, r, view), &kOrigin, &view).ok());
  ASSERT_EQ(tracker.detections().size(), 1u);
  ASSERT_TRUE(tracker.detections()[0].truncated());
  const double off = (tracker.detections()[0].box.center_W - c).norm();
  ASSERT_GT(off, o.maneuver_threshold_m) << "the cut center is off by more than the maneuver threshold";
  ASSERT_EQ(tracker.ConfirmedTracks().size(), 1u);
  EXPECT_NEAR(tracker.ConfirmedTracks()[0].v_W.y(), 2.0, 0.5) << "the track kept its velocity";
}

TEST(TrackerView, ATrackLostOutOfViewIsReacquiredNearItsLastMeasurement) {
  const SensorView view = Camera();
  const double r = 0.3;
  // Across the view towards +y, out of it for 0.4 s (turning back unseen), then back in 1.2 m
  // from where it was last measured, moving the other way.
  const Eigen::Vector3d p0(6.0, 0.0, 0.0);
  for (const bool enabled : {true, false}) {
    SCOPED_TRACE(enabled ? "reacquisition on" : "reacquisition off");
    TrackerOptions o;
    if (!enabled) o.reacquire_gate_m = 0.0;
    Tracker tracker(o);
    double t = 0.0;
    for (int k = 0; k < 15; ++k, t += kDt) ASSERT_TRUE(tracker.Update(t, SeenSphere(p0 + Eigen::Vector3d(0.0, 2.0 * t, 0.0), r, view), &kOrigin, &view).ok());
    ASSERT_EQ(tracker.ConfirmedTracks().size(), 1u);
    const std::uint32_t id = tracker.ConfirmedTracks()[0].id;
    const Eigen::Vector3d last = tracker.ConfirmedTracks()[0].box.center_W;
    for (int k = 0; k < 12; ++k, t += kDt) ASSERT_TRUE(tracker.Update(t, {}, &kOrigin, &view).ok());
    const Eigen::Vector3d back = last + Eigen::Vector3d(0.0, -1.2, 0.0);
    ASSERT_TRUE(tracker.Update(t, SeenSphere(back, r, view), &kOrigin, &view).ok());
    ASSERT_EQ(tracker.detections().size(), 1u);
    if (enabled) {
      EXPECT_EQ(tracker.stats().reacquired, 1u);
      ASSERT_EQ(tracker.tracks().size(), 1u);
      EXPECT_EQ(tracker.tracks()[0].id, id);
      // Still published (the planner keeps the obstacle), at its measured position and with no
      // velocity: the old one pointed the wrong way, and one from a single sample is noise.
      ASSERT_EQ(tracker.ConfirmedTracks().size(), 1u);
      const TrackedObstacle re = tracker.ConfirmedTracks()[0];
      EXPECT_LT((re.box.center_W - back).norm(), 0.35);
      EXPECT_EQ(re.v_W.norm(), 0.0);
      EXPECT_EQ(re.motion, MotionClass::kUnknown);
      EXPECT_LT((re.prediction.Position(t + 1.0) - re.box.center_W).norm(), 1e-12);
    } else {
      EXPECT_EQ(tracker.stats().reacquired, 0u);
      EXPECT_EQ(tracker.tracks().size(), 2u);  // the lost one coasts; a new one is born
    }
    // Moving back at 2 m/s: after a few frames the (reacquired or new) track predicts that.
    for (int k = 1; k <= 8; ++k) {
      ASSERT_TRUE(tracker.Update(t + k * kDt, SeenSphere(back + Eigen::Vector3d(0.0, -2.0 * k * kDt, 0.0), r, view), &kOrigin, &view).ok());
      if (enabled && k < o.confirm_detections - 1) {
        EXPECT_EQ(tracker.ConfirmedTracks()[0].v_W.norm(), 0.0) << "a velocity from " << k + 1 << " samples";
      } else if (enabled && k == o.confirm_detections - 1) {
        EXPECT_LT(tracker.ConfirmedTracks()[0].v_W.y(), -1.0) << "the fit of " << k + 1 << " samples";
      }
    }
    // With reacquisition the one track follows it; without, a second track does (the lost one
    // still coasts, confirmed, on its old prediction).
    const std::vector<TrackedObstacle> confirmed = tracker.ConfirmedTracks();
    ASSERT_EQ(confirmed.size(), enabled ? 1u : 2u);
    const TrackedObstacle& follower = confirmed.back();
    EXPECT_EQ(follower.id == id, enabled);
    EXPECT_NEAR(follower.v_W.y(), -2.0, 0.05);
  }
}

TEST(TrackerView, AFarClusterIsNotTakenByALostTrack) {
  const SensorView view = Camera();
  Tracker tracker;
  double t = 0.0;
  for (int k = 0; k < 10; ++k, t += kDt) ASSERT_TRUE(tracker.Update(t, SeenSphere({6.0, -1.0, 0.0}, 0.3, view), &kOrigin, &view).ok());
  ASSERT_EQ(tracker.ConfirmedTracks().size(), 1u);
  const std::uint32_t id = tracker.ConfirmedTracks()[0].id;
  // Unseen for 0.2 s: the gate is 1.5 m + 3 m/s * 0.2 s = 2.1 m; a cluster 4 m away is another object.
  for (int k = 0; k < 5; ++k, t += kDt) ASSERT_TRUE(tracker.Update(t, {}, &kOrigin, &view).ok());
  ASSERT_TRUE(tracker.Update(t, SeenSphere({6.0, 3.0, 0.0}, 0.3, view), &kOrigin, &view).ok());
  EXPECT_EQ(tracker.stats().reacquired, 0u);
  ASSERT_EQ(tracker.tracks().size(), 2u);
  EXPECT_NE(tracker.tracks()[1].id, id);
}

TEST(TrackerView, BadViewIsRefusedAndLeavesTheStateUnchanged) {
  SensorView view = Camera();
  Tracker tracker;
  ASSERT_TRUE(tracker.Update(0.0, SeenSphere({5.0, 0.0, 0.0}, 0.3, view), &kOrigin, &view).ok());
  const std::size_t tracks = tracker.tracks().size();
  SensorView bad = view;
  bad.T_WS.p.x() = std::nan("");
  Status s = tracker.Update(kDt, SeenSphere({5.0, 0.0, 0.0}, 0.3, view), &kOrigin, &bad);
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.message().find("view's pose"), std::string::npos) << s.message();
  bad = view;
  bad.fov.hfov_rad = std::numeric_limits<double>::infinity();
  s = tracker.Update(kDt, SeenSphere({5.0, 0.0, 0.0}, 0.3, view), &kOrigin, &bad);
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.message().find("field of view"), std::string::npos) << s.message();
  bad = view;
  bad.T_WS.q = Eigen::Quaterniond(0.0, 0.0, 0.0, 0.0);
  s = tracker.Update(kDt, SeenSphere({5.0, 0.0, 0.0}, 0.3, view), &kOrigin, &bad);
  EXPECT_NE(s.message().find("unit quaternion"), std::string::npos) << s.message();
  bad = view;
  bad.fov.hfov_rad = 0.0;
  s = tracker.Update(kDt, SeenSphere({5.0, 0.0, 0.0}, 0.3, view), &kOrigin, &bad);
  EXPECT_NE(s.message().find("(0, pi)"), std::string::npos) << s.message();
  bad = view;
  bad.fov = FieldOfView::Spherical(0.5, -0.2);
  s = tracker.Update(kDt, SeenSphere({5.0, 0.0, 0.0}, 0.3, view), &kOrigin, &bad);
  EXPECT_NE(s.message().find("el_min < el_max"), std::string::npos) << s.message();
  EXPECT_EQ(tracker.tracks().size(), tracks);
  EXPECT_EQ(tracker.tracks()[0].detections, 1);
}

// Occlusion by a static surface nearer than the object: a box face (the plane x = 3 m over
// y in [0.2, 2] m, z in [-1, 1] m) in front of a sphere coming out from behind it.
struct Occluder {
  double x = 3.0, y_lo = 0.2, y_hi = 2.0, z_lo = -1.0, z_hi = 1.0;
  // The face sampled every 3 cm (the static points of a frame).
  Points Surface() const {
    Points out;
    for (double y = y_lo; y <= y_hi + 1e-9; y += 0.03) {
      for (double z = z_lo; z <= z_hi + 1e-9; z += 0.03)
        out.emplace_back(static_cast<float>(x), static_cast<float>(y), static_cast<float>(z));
    }
    return out;
  }
  // The points the face hides from a camera at the origin.
  Points Visible(const Points& points) const {
    Points out;
    for (const Eigen::Vector3f& q : points) {
      const double s = x / q.x();  // where the ray to q crosses the face's plane
      const bool hidden = q.x() > x && q.y() * s >= y_lo && q.y() * s <= y_hi && q.z() * s >= z_lo && q.z() * s <= z_hi;
      if (!hidden) out.push_back(q);
    }
    return out;
  }
};

// A sphere (r 0.4 m, 5 m away) comes out from behind the face towards -y at 2 m/s. Its
// visible part grows from the leading edge, so the mean of its points lags the sphere; beside
// the nearer face the cluster is cut on that side, and the track's velocity comes from the
// leading edge.
struct EmergenceResult {
  // Of the confirmed track while the sphere comes out, across the view (y; along the ray the
  // center keeps the depth completion's bias, which grows with the visible part) [m/s].
  double max_velocity_error = 0.0;
  int cut_frames = 0;       // frames any detection was cut on the face's side (+Y)
  int emerging_frames = 0;  // frames with a confirmed track while partly hidden
  int emerging_cut = 0;     // of those, the frames its one detection was cut on the face's side
  Eigen::Vector3d half_size = Eigen::Vector3d::Zero();  // the track's at the end
  double min_size_margin =
      std::numeric_limits<double>::infinity();  // track half size minus the cut detection's half extent
};

EmergenceResult Emerge(const SensorView& view_in, bool give_static_points) {
  const Occluder box;
  const Points surface = box.Surface();
  SensorView view = view_in;
  view.static_points_W = give_static_points ? &surface : nullptr;
  const double r = 0.4;
  const Eigen::Vector3d p0(5.0, 1.1, 0.0);
  const Eigen::Vector3d v(0.0, -2.0, 0.0);
  Tracker tracker;
  EmergenceResult res;
  for (int k = 0; k < 30; ++k) {
    const double t = k * kDt;
    const Eigen::Vector3d c = p0 + v * t;
    const Points all = SeenSphere(c, r, view);
    const Points seen = box.Visible(all);
    EXPECT_TRUE(tracker.Update(t, seen, &kOrigin, &view).ok());
    const bool cut =
        tracker.detections().size() == 1 && (tracker.detections()[0].borders & ViewBorderTest::kPlusY) != 0;
    res.cut_frames += cut ? 1 : 0;
    if (tracker.ConfirmedTracks().size() == 1 && seen.size() < all.size()) {
      ++res.emerging_frames;
      res.emerging_cut += cut ? 1 : 0;
      EXPECT_EQ(tracker.detections().size(), 1u);
      if (tracker.detections().size() != 1) continue;
      res.max_velocity_error = std::max(res.max_velocity_error, std::abs(tracker.ConfirmedTracks()[0].v_W.y() - v.y()));
      const Detection& d = tracker.detections()[0];
      res.min_size_margin = std::min(res.min_size_margin,
                                     (tracker.ConfirmedTracks()[0].box.half_size - 0.5 * (d.hi_W - d.lo_W)).minCoeff());
    }
  }
  if (!tracker.ConfirmedTracks().empty()) res.half_size = tracker.ConfirmedTracks()[0].box.half_size;
  return res;
}

TEST(TrackerView, AnObjectComingOutFromBehindABoxHasItsVelocityFromItsLeadingEdge) {
  // The camera's pinhole view and a Mid-360's spherical one (the cluster's own view frame).
  for (const FieldOfView& fov :
       {FieldOfView::Pinhole(87.0 * kDeg, 58.0 * kDeg), FieldOfView::Spherical(-7.0 * kDeg, 52.0 * kDeg)}) {
    SCOPED_TRACE(fov.kind == FieldOfView::Kind::kPinhole ? "pinhole" : "spherical");
    SensorView view = Camera();
    view.fov = fov;
    const EmergenceResult with = Emerge(view, true);
    const EmergenceResult without = Emerge(view, false);
    ASSERT_GE(with.emerging_frames, 5);
    EXPECT_EQ(with.emerging_cut, with.emerging_frames);
    EXPECT_EQ(without.cut_frames, 0);
    // From the edge: within 0.15 m/s from its confirmation on; the mean of the points lags by
    // about half the speed (the visible part grows at the sphere's own speed).
    EXPECT_LT(with.max_velocity_error, 0.15);
    EXPECT_GT(without.max_velocity_error, 0.8);
    // The size: never less than what is seen, cut or not (a cut view leaves the smoothed
    // size alone), and the whole sphere's across the ray once it is out.
    EXPECT_GE(with.min_size_margin, -1e-9);
    EXPECT_GT(with.half_size.y(), 0.35);
  }
}

// A vertical post at (x, y), z in [-1, 1] m, sampled every 3 cm.
Points Post(double x, double y) {
  Points out;
  for (double z = -1.0; z <= 1.0; z += 0.03)
    out.emplace_back(static_cast<float>(x), static_cast<float>(y), static_cast<float>(z));
  return out;
}

// The y of a post at x = 3 m just past the limb of a sphere of radius r at (5, 0, 0), as seen
// from the origin: beside the sphere's left edge in the image, nearer.
double JustPastTheLimbY(double r) { return 3.0 * (r / std::sqrt(25.0 - r * r)) + 0.02; }

TEST(TrackerView, ASurfaceBehindTheObjectOrFarBesideItDoesNotCutIt) {
  const SensorView camera = Camera();
  const double r = 0.4;
  const Eigen::Vector3d c(5.0, 0.0, 0.0);
  // A wall 1 m behind the sphere, all around it in the image: farther, so no occluder.
  Points wall;
  for (double y = -2.0; y <= 2.0; y += 0.03) {
    for (double z = -1.0; z <= 1.0; z += 0.03) wall.emplace_back(6.4F, static_cast<float>(y), static_cast<float>(z));
  }
  // A nearer post about 14 degrees to the side: beyond the margin.
  const Points post = Post(3.0, 3.0 * std::tan(10.0 * kDeg) + 0.2);
  for (const Points* statics : {static_cast<const Points*>(&wall), &post}) {
    SensorView view = camera;
    view.static_points_W = statics;
    Tracker tracker;
    ASSERT_TRUE(tracker.Update(0.0, SeenSphere(c, r, view), &kOrigin, &view).ok());
    ASSERT_EQ(tracker.detections().size(), 1u);
    EXPECT_EQ(tracker.detections()[0].borders, 0u);
  }
  // The same post just beside the sphere's edge cuts it on that side (+Y: left).
  const Points near_post = Post(3.0, JustPastTheLimbY(r));
  SensorView view = camera;
  view.static_points_W = &near_post;
  Tracker tracker;
  ASSERT_TRUE(tracker.Update(0.0, SeenSphere(c, r, view), &kOrigin, &view).ok());
  ASSERT_EQ(tracker.detections().size(), 1u);
  EXPECT_EQ(tracker.detections()[0].borders, unsigned{ViewBorderTest::kPlusY});
  // Off: no cut.
  TrackerOptions off;
  off.occlusion_margin_deg = 0.0;
  Tracker blind(off);
  ASSERT_TRUE(blind.Update(0.0, SeenSphere(c, r, view), &kOrigin, &view).ok());
  EXPECT_EQ(blind.detections()[0].borders, 0u);
}

TEST(TrackerView, NonFiniteStaticPointsAreIgnored) {
  // The frame's static points may hold what a sensor gives for no return: NaN or infinite
  // points change nothing (a post beside the sphere cuts it with or without them).
  const double r = 0.4;
  const Eigen::Vector3d c(5.0, 0.0, 0.0);
  const Points post = Post(3.0, JustPastTheLimbY(r));
  Points dirty = post;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const float inf = std::numeric_limits<float>::infinity();
  dirty.insert(dirty.begin(),
               {Eigen::Vector3f(nan, 0.0F, 0.0F), Eigen::Vector3f(inf, inf, inf), Eigen::Vector3f(-inf, 0.1F, 0.0F),
                Eigen::Vector3f(2.0F, nan, 0.0F), Eigen::Vector3f(0.0F, 0.0F, 0.0F)});
  for (const Points* statics : {&post, static_cast<const Points*>(&dirty)}) {
    SensorView view = Camera();
    view.static_points_W = statics;
    Tracker tracker;
    ASSERT_TRUE(tracker.Update(0.0, SeenSphere(c, r, view), &kOrigin, &view).ok());
    ASSERT_EQ(tracker.detections().size(), 1u);
    EXPECT_EQ(tracker.detections()[0].borders, unsigned{ViewBorderTest::kPlusY});
    EXPECT_TRUE(tracker.detections()[0].box.center_W.allFinite());
  }
}

TEST(TrackerView, ASphereSinkingBelowASphericalViewIsCompletedFromItsTop) {
  // A Mid-360's view (-7 to 52 degrees): a sphere 5 m away sinks at 1 m/s while crossing at
  // 2 m/s, below the lower limit of the view; its cut clusters are completed along V's -z from
  // the visible top, so the vertical velocity stays right.
  SensorView view;
  view.fov = FieldOfView::Spherical(-7.0 * kDeg, 52.0 * kDeg);
  const double r = 0.4;
  const Eigen::Vector3d p0(5.0, -1.0, 0.0);
  const Eigen::Vector3d v(0.0, 2.0, -1.0);
  double max_vz_error[2] = {0.0, 0.0};
  int cut = 0;
  TrackerOptions unbiased;  // the vertical speed itself is what is checked: no level prior
  unbiased.level_prior_s2 = 0.0;
  for (const bool use_view : {true, false}) {
    Tracker tracker(unbiased);
    for (int k = 0; k < 45; ++k) {
      const double t = k * kDt;
      const Eigen::Vector3d c = p0 + v * t;
      ASSERT_TRUE(tracker.Update(t, SeenSphere(c, r, view), &kOrigin, use_view ? &view : nullptr).ok());
      if (tracker.detections().size() != 1 || tracker.ConfirmedTracks().size() != 1) continue;
      const double el_bottom = std::atan2(c.z() - r, c.head<2>().norm());
      if (el_bottom > view.fov.el_min_rad) continue;  // not cut yet
      if (use_view) cut += (tracker.detections()[0].borders & ViewBorderTest::kMinusZ) != 0 ? 1 : 0;
      double& e = max_vz_error[use_view ? 0 : 1];
      e = std::max(e, std::abs(tracker.ConfirmedTracks()[0].v_W.z() - v.z()));
    }
  }
  EXPECT_GE(cut, 10);
  EXPECT_LT(max_vz_error[0], 0.15) << max_vz_error[1];
  EXPECT_GT(max_vz_error[1], 0.3) << max_vz_error[0];
}

}  // namespace
}  // namespace dynfly::track

// Sensor models: geometry of the returns, ground-truth labels, scan patterns.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <set>

#include "dynfly/sim/sensors.hpp"

namespace dynfly::sim {
namespace {

Pose Level(const Eigen::Vector3d& p) { return Pose(Eigen::Quaterniond::Identity(), p); }

SensorOptions NoNoise(const std::string& type) {
  SensorOptions o = SensorOptions::Preset(type);
  o.depth_noise_per_m = 0.0;
  o.range_noise_m = 0.0;
  o.extrinsic_xyz_m.setZero();
  return o;
}

// No ground; a 0.2 m thick wall whose near face is at x = face_x, extent x extent wide.
WorldDescription Wall(double face_x, double extent) {
  WorldDescription d;
  d.ground = false;
  Primitive wall;
  wall.shape.type = ShapeType::kBox;
  wall.shape.size = Eigen::Vector3d(0.2, extent, extent);
  wall.center_W = Eigen::Vector3d(face_x + 0.1, 0, 0);
  d.statics.push_back(wall);
  return d;
}

// A wall at x = 5 seen by the depth camera: every point has depth 5 in S (x forward).
TEST(DepthCamera, WallAtKnownDepth) {
  World world(Wall(5.0, 40.0));
  SensorOptions o = NoNoise("depth_camera");
  Sensor cam(o, 1);
  ASSERT_TRUE(cam.CastNextBatch(Level({0, 0, 0}), world));
  const SensorFrame f = cam.TakeFrame();
  ASSERT_EQ(f.cloud.size(), static_cast<std::size_t>(o.width_px * o.height_px));
  double max_y = 0.0;
  for (const Point& p : f.cloud.points) {
    EXPECT_NEAR(p.x, 5.0, 1e-4);
    max_y = std::max(max_y, static_cast<double>(p.y));
  }
  // The horizontal field of view: the outermost pixel centers are just inside +-hfov/2.
  const double half = std::tan(0.5 * o.hfov_deg * std::numbers::pi / 180.0) * 5.0;
  EXPECT_LT(max_y, half);
  EXPECT_GT(max_y, half * (1.0 - 2.0 / o.width_px));
  for (const PointTruth& t : f.truth) {
    EXPECT_EQ(t.object_id, 1u);
    EXPECT_FALSE(t.moving);
  }
  // Beyond max range: nothing.
  Sensor far(o, 1);
  ASSERT_TRUE(far.CastNextBatch(Level({-6, 0, 0}), world));
  EXPECT_EQ(far.TakeFrame().cloud.size(), 0u);
}

TEST(DepthCamera, NoiseGrowsWithDepthSquared) {
  World world(Wall(8.0, 60.0));
  SensorOptions o = NoNoise("depth_camera");
  o.depth_noise_per_m = 0.002;
  Sensor cam(o, 9);
  cam.CastNextBatch(Level({0, 0, 0}), world);
  const SensorFrame f = cam.TakeFrame();
  double sum = 0, sum2 = 0;
  for (const Point& p : f.cloud.points) {
    sum += p.x - 8.0;
    sum2 += (p.x - 8.0) * (p.x - 8.0);
  }
  const double n = static_cast<double>(f.cloud.size());
  EXPECT_NEAR(sum / n, 0.0, 0.005);
  EXPECT_NEAR(std::sqrt(sum2 / n), 0.002 * 64.0, 0.01);
}

// Points on a moving object carry the moving label and its id; the rest stay static.
TEST(Sensors, MovingObjectPointsAreLabelledMoving) {
  for (const std::string type : {"depth_camera", "mid360", "spinning_lidar"}) {
    WorldDescription d;
    MovingObject ball;
    ball.shape.type = ShapeType::kSphere;
    ball.shape.radius_m = 0.5;
    ball.motion = Reciprocating{Eigen::Vector3d(4, -1, 2), Eigen::Vector3d(4, 1, 2), 2.0, 0.25};
    d.moving.push_back(ball);
    World world(d);
    Sensor s(NoNoise(type), 3);
    std::size_t moving = 0;
    std::size_t total = 0;
    while (true) {
      world.SetTime(s.NextBatchTimeS(), Eigen::Vector3d(0, 0, 2));
      if (s.CastNextBatch(Level({0, 0, 2}), world)) break;
    }
    const SensorFrame f = s.TakeFrame();
    for (std::size_t i = 0; i < f.cloud.size(); ++i) {
      ++total;
      const Point& p = f.cloud.points[i];
      if (f.truth[i].moving) {
        ++moving;
        EXPECT_EQ(f.truth[i].object_id, 1u);
        // On the sphere near (4, y, 2) in S (S = W shifted by the pose here).
        EXPECT_NEAR(std::hypot(p.x - 4.0, p.z - 0.0), 0.5, 0.5) << type;
      } else {
        EXPECT_EQ(f.truth[i].object_id, kGroundId) << type;
        EXPECT_NEAR(p.z, -2.0, 1e-3) << type;  // the ground, 2 m below the sensor
      }
    }
    EXPECT_GT(moving, 10u) << type;
    EXPECT_GT(total, moving) << type;
  }
}

// The Mid-360 pattern covers its field of view and successive frames differ.
TEST(Mid360, PatternCoversFieldOfViewAndDoesNotRepeat) {
  const SensorOptions o = NoNoise("mid360");
  Sensor s(o, 0);
  const int per_frame = s.BatchesPerFrame();
  EXPECT_EQ(per_frame, 100);
  std::vector<Eigen::Vector3d> dirs;
  std::vector<Eigen::Vector3d> frame0;
  std::vector<Eigen::Vector3d> frame1;
  for (int b = 0; b < per_frame; ++b) {
    s.BatchDirections(b, dirs);
    frame0.insert(frame0.end(), dirs.begin(), dirs.end());
    s.BatchDirections(b + per_frame, dirs);
    frame1.insert(frame1.end(), dirs.begin(), dirs.end());
  }
  ASSERT_EQ(frame0.size(), 20000u);
  // Coverage: every 5 x 5 degree cell of 360 x [-7, 52] degrees gets points in one frame.
  const double lo = -7.0;
  const double hi = 52.0;
  const int n_az = 72;
  const int n_el = static_cast<int>(std::floor((hi - lo) / 5.0));
  std::vector<int> cells(n_az * n_el, 0);
  for (const Eigen::Vector3d& d : frame0) {
    EXPECT_NEAR(d.norm(), 1.0, 1e-9);
    const double az = std::atan2(d.y(), d.x()) * 180.0 / std::numbers::pi + 180.0;
    const double el = std::asin(d.z()) * 180.0 / std::numbers::pi;
    EXPECT_GE(el, lo - 1e-6);
    EXPECT_LE(el, hi + 1e-6);
    const int i = std::min(n_az - 1, static_cast<int>(az / 5.0));
    const int j = static_cast<int>((el - lo) / 5.0);
    if (j < n_el) ++cells[j * n_az + i];
  }
  for (int c : cells) EXPECT_GT(c, 0);
  // Non-repetitive: no direction of frame 1 coincides with one of frame 0.
  std::set<std::pair<long, long>> seen;
  for (const Eigen::Vector3d& d : frame0) seen.insert({std::lround(d.x() * 1e6), std::lround(d.y() * 1e6 + d.z() * 1e3)});
  int repeated = 0;
  for (const Eigen::Vector3d& d : frame1) repeated += seen.count({std::lround(d.x() * 1e6), std::lround(d.y() * 1e6 + d.z() * 1e3)}) > 0;
  EXPECT_LT(repeated, 20);
  // The rotation recurrence stays on the exact sequence: compare with the closed form at a far batch.
  s.BatchDirections(123456, dirs);
  const double a1 = 1.0 / 1.32471795724474602596;
  const double a2 = a1 * a1;
  const std::uint64_t k = 123456ull / 100 * 20000 + (123456ull % 100) * 200 + 199;
  const double kd = static_cast<double>(k);
  const double az = 2 * std::numbers::pi * std::fmod(0.5 + kd * a1, 1.0) - std::numbers::pi;
  const double el = (lo + (hi - lo) * std::fmod(0.5 + kd * a2, 1.0)) * std::numbers::pi / 180.0;
  EXPECT_LT((dirs.back() - Eigen::Vector3d(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el))).norm(), 1e-8);
}

TEST(SpinningLidar, LinesAndColumns) {
  const SensorOptions o = NoNoise("spinning_lidar");
  Sensor s(o, 0);
  std::vector<Eigen::Vector3d> all;
  std::vector<Eigen::Vector3d> dirs;
  for (int b = 0; b < s.BatchesPerFrame(); ++b) {
    s.BatchDirections(b, dirs);
    all.insert(all.end(), dirs.begin(), dirs.end());
  }
  EXPECT_EQ(static_cast<int>(all.size()), o.RaysPerFrame());
  std::set<long> elevations;
  for (const Eigen::Vector3d& d : all) elevations.insert(std::lround(std::asin(d.z()) * 180.0 / std::numbers::pi * 100));
  EXPECT_EQ(static_cast<int>(elevations.size()), o.lines);
  EXPECT_EQ(*elevations.begin(), std::lround(o.elevation_min_deg * 100));
  EXPECT_EQ(*elevations.rbegin(), std::lround(o.elevation_max_deg * 100));
}

// A LiDAR frame taken while flying is de-skewed: a static wall comes out flat although
// the vehicle moved 0.4 m during the frame, and time offsets span the frame.
TEST(Mid360, FrameIsDeskewedAndTimeStamped) {
  World world(Wall(10.0, 200.0));
  Sensor s(NoNoise("mid360"), 0);
  const double v = 4.0;
  while (true) {
    const double t = s.NextBatchTimeS();
    world.SetTime(t, Eigen::Vector3d::Zero());
    if (s.CastNextBatch(Level({v * t, 0, 0}), world)) break;
  }
  const SensorFrame f = s.TakeFrame();
  ASSERT_GT(f.cloud.size(), 1000u);
  float max_dt = 0.0F;
  for (const Point& p : f.cloud.points) {
    EXPECT_NEAR(p.x, 10.0, 1e-3);  // the wall at the frame stamp's viewpoint
    max_dt = std::max(max_dt, p.dt_s);
    EXPECT_GE(p.dt_s, 0.0F);
  }
  EXPECT_NEAR(max_dt, 0.099, 1e-3);
}

TEST(SensorOptions, PresetsValidateAndBadValuesAreNamed) {
  for (const std::string type : {"depth_camera", "mid360", "spinning_lidar"}) {
    EXPECT_TRUE(SensorOptions::Preset(type).Validate().ok()) << type;
  }
  SensorOptions o = SensorOptions::Preset("mid360");
  o.max_range_m = 0.05;
  EXPECT_NE(o.Validate().message().find("max_range_m"), std::string::npos);
  o = SensorOptions::Preset("laser_pointer");
  EXPECT_NE(o.Validate().message().find("laser_pointer"), std::string::npos);
  EXPECT_THROW(Sensor(o, 0), Error);
}

}  // namespace
}  // namespace dynfly::sim

// Moving-point detector (spec 20 section 1): options and presets, the three tests on analytic
// scenes, frame-out on a walker, the +-pi azimuth seam, the refusal of bad input, bounded
// memory and determinism (style.md items 9 and 10).
//
// Every frame is ray-cast in this file from analytic geometry (a ground plane z = 0, boxes,
// spheres, vertical cylinders, each moving at constant velocity or oscillating), so each point
// carries the id of the primitive it hit as truth. Three ray patterns: camera-like (the
// simulated D435-class pinhole, 87 x 58 degrees, 10 m, noise 0.001 d^2), LiDAR-like (360 x
// [-15, 15] degrees at 0.75 degrees, 40 m, 2 cm noise, swept in 0.1 s and de-skewed exactly) and
// the simulated 32-line spinning unit. The summary rates of the behaviour tests are printed.
// All randomness comes from local, fixed-seed generators.
#include "dynfly/detect/detector.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <functional>
#include <limits>
#include <numbers>
#include <numeric>
#include <random>
#include <string>
#include <vector>

#include "dynfly/core/geometry.hpp"
#include "dynfly/core/point_cloud.hpp"
#include "dynfly/core/status.hpp"

namespace dynfly::detect {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kNan = std::numeric_limits<double>::quiet_NaN();
constexpr int kGround = 0;  // truth id of the ground plane; primitives have ids >= 1

// An unoptimized ASan + UBSan build (Debug) runs the detector about 100 times slower than
// Release. There the long full-resolution behaviour sequences, whose measured rates are the
// assertions, are skipped; the code paths they take (the three presets, tests 1 to 3, free
// space, frame-out with ground, the seam) also run there, on the shorter and coarser sequences
// of the other tests. Optimized sanitizer builds (scripts/build.sh asan) run everything.
#if defined(__SANITIZE_ADDRESS__)
#define DYNFLY_DETECT_TEST_ASAN 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#define DYNFLY_DETECT_TEST_ASAN 1
#endif
#endif
#if defined(DYNFLY_DETECT_TEST_ASAN) && !defined(__OPTIMIZE__)
constexpr bool kSlowBuild = true;
#else
constexpr bool kSlowBuild = false;
#endif
constexpr const char* kOptimizedOnly = "long behaviour sequence: skipped in an unoptimized sanitizer build";

// ---------------------------------------------------------------------------------------------
// Synthetic world

// An analytic primitive; its reference point moves as p0 + v t + amp sin(omega t) until
// stop_s, and stays where it is after.
struct Primitive {
  enum class Kind { kBox, kSphere, kCylinder };
  Kind kind = Kind::kBox;
  int id = 1;
  Eigen::Vector3d p0_W = Eigen::Vector3d::Zero();    // box center, sphere center, cylinder foot
  Eigen::Vector3d half_m = Eigen::Vector3d::Zero();  // box half sizes
  double radius_m = 0.0;                             // sphere, cylinder
  double height_m = 0.0;                             // cylinder
  Eigen::Vector3d v_W = Eigen::Vector3d::Zero();
  Eigen::Vector3d amp_W = Eigen::Vector3d::Zero();
  double omega_rad_s = 0.0;
  double stop_s = std::numeric_limits<double>::infinity();

  Eigen::Vector3d At(double t_s) const {
    const double t = std::min(t_s, stop_s);
    return p0_W + v_W * t + amp_W * std::sin(omega_rad_s * t);
  }
};

Primitive Box(int id, const Eigen::Vector3d& center, const Eigen::Vector3d& half) {
  Primitive p;
  p.kind = Primitive::Kind::kBox;
  p.id = id;
  p.p0_W = center;
  p.half_m = half;
  return p;
}

Primitive Sphere(int id, const Eigen::Vector3d& center, double radius_m,
                 const Eigen::Vector3d& v = Eigen::Vector3d::Zero()) {
  Primitive p;
  p.kind = Primitive::Kind::kSphere;
  p.id = id;
  p.p0_W = center;
  p.radius_m = radius_m;
  p.v_W = v;
  return p;
}

Primitive Cylinder(int id, const Eigen::Vector3d& foot, double radius_m, double height_m,
                   const Eigen::Vector3d& v = Eigen::Vector3d::Zero()) {
  Primitive p;
  p.kind = Primitive::Kind::kCylinder;
  p.id = id;
  p.p0_W = foot;
  p.radius_m = radius_m;
  p.height_m = height_m;
  p.v_W = v;
  return p;
}

// p swinging about its place: p0 + amp sin(omega t).
Primitive Swinging(Primitive p, const Eigen::Vector3d& amp_W, double omega_rad_s) {
  p.amp_W = amp_W;
  p.omega_rad_s = omega_rad_s;
  return p;
}

constexpr double kEps = 1e-9;

// Plain vectors for the ray caster's inner loop (it must stay cheap in the unoptimized
// sanitizer build, where Eigen expressions cost dozens of calls each).
struct V3 {
  double x = 0.0;
  double y = 0.0;
  double z = 0.0;
};

V3 ToV3(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }

// Ray parameter of the first hit along o + t d (|d| = 1), +inf if none. A ray starting inside
// a primitive does not hit it.
double HitBox(const V3& o, const V3& d, const V3& c, const V3& half) {
  double t0 = -kInf;
  double t1 = kInf;
  const double os[3] = {o.x, o.y, o.z};
  const double ds[3] = {d.x, d.y, d.z};
  const double cs[3] = {c.x, c.y, c.z};
  const double hs[3] = {half.x, half.y, half.z};
  for (int a = 0; a < 3; ++a) {
    const double lo = cs[a] - hs[a];
    const double hi = cs[a] + hs[a];
    if (std::fabs(ds[a]) < 1e-12) {
      if (os[a] < lo || os[a] > hi) return kInf;
      continue;
    }
    const double ta = (lo - os[a]) / ds[a];
    const double tb = (hi - os[a]) / ds[a];
    t0 = std::max(t0, std::min(ta, tb));
    t1 = std::min(t1, std::max(ta, tb));
  }
  return (t0 <= t1 && t0 > kEps) ? t0 : kInf;
}

double HitSphere(const V3& o, const V3& d, const V3& c, double r) {
  const double ox = o.x - c.x;
  const double oy = o.y - c.y;
  const double oz = o.z - c.z;
  const double b = ox * d.x + oy * d.y + oz * d.z;
  const double disc = b * b - (ox * ox + oy * oy + oz * oz - r * r);
  if (disc < 0.0) return kInf;
  const double t = -b - std::sqrt(disc);
  return t > kEps ? t : kInf;
}

double HitCylinder(const V3& o, const V3& d, const V3& foot, double r, double h) {
  double best = kInf;
  const double ox = o.x - foot.x;
  const double oy = o.y - foot.y;
  const double a = d.x * d.x + d.y * d.y;
  if (a > 1e-12) {
    const double b = ox * d.x + oy * d.y;
    const double disc = b * b - a * (ox * ox + oy * oy - r * r);
    if (disc >= 0.0) {
      const double t = (-b - std::sqrt(disc)) / a;
      const double z = o.z + t * d.z;
      if (t > kEps && z >= foot.z && z <= foot.z + h) best = t;
    }
  }
  if (std::fabs(d.z) > 1e-12) {  // top cap
    const double t = (foot.z + h - o.z) / d.z;
    const double x = ox + t * d.x;
    const double y = oy + t * d.y;
    if (t > kEps && x * x + y * y <= r * r) best = std::min(best, t);
  }
  return best;
}

struct Scene {
  bool ground = true;
  std::vector<Primitive> objects;

  const Primitive& Object(int id) const {
    for (const Primitive& p : objects) {
      if (p.id == id) return p;
    }
    throw Error("no primitive " + std::to_string(id));
  }
};

// A sensor: unit ray directions in S, range, range noise sigma = noise_a_m + noise_b_per_m d^2,
// and the sweep: a ray at azimuth az is captured sweep_s (az + pi) / 2 pi after the frame stamp
// (0: a global shutter).
struct Sensor {
  std::vector<V3> dirs_S;  // unit rays in S, ordered so that rays of equal capture time are adjacent
  double max_range_m = 10.0;
  double min_depth_m = 0.0;  // hits nearer in depth (along x of S) return nothing and hide what lies behind
  double noise_a_m = 0.0;
  double noise_b_per_m = 0.0;
  double sweep_s = 0.0;
};

V3 Ray(double az_rad, double el_rad) {
  return {std::cos(el_rad) * std::cos(az_rad), std::cos(el_rad) * std::sin(az_rad), std::sin(el_rad)};
}

// Rays at cell centres of a regular azimuth x elevation grid (so none lies on a pixel edge of
// the equally regular depth images by construction), column by column.
std::vector<V3> GridDirections(double az_min_deg, double az_max_deg, double az_step_deg, double el_min_deg,
                               double el_max_deg, double el_step_deg) {
  const int n_az = static_cast<int>(std::lround((az_max_deg - az_min_deg) / az_step_deg));
  const int n_el = static_cast<int>(std::lround((el_max_deg - el_min_deg) / el_step_deg));
  std::vector<V3> dirs;
  dirs.reserve(static_cast<std::size_t>(n_az) * static_cast<std::size_t>(n_el));
  for (int a = 0; a < n_az; ++a) {
    for (int e = 0; e < n_el; ++e) {
      dirs.push_back(Ray((az_min_deg + (a + 0.5) * az_step_deg) * kDeg, (el_min_deg + (e + 0.5) * el_step_deg) * kDeg));
    }
  }
  return dirs;
}

// Pinhole rays through the centres of a cols x rows pixel grid spanning hfov x vfov about x.
std::vector<V3> PinholeDirections(int cols, int rows, double hfov_deg, double vfov_deg) {
  const double tu = std::tan(0.5 * hfov_deg * kDeg);
  const double tv = std::tan(0.5 * vfov_deg * kDeg);
  std::vector<V3> dirs;
  dirs.reserve(static_cast<std::size_t>(cols) * static_cast<std::size_t>(rows));
  for (int r = 0; r < rows; ++r) {
    const double v = tv * (1.0 - 2.0 * (r + 0.5) / rows);
    for (int c = 0; c < cols; ++c) {
      const double u = tu * (1.0 - 2.0 * (c + 0.5) / cols);
      dirs.push_back(ToV3(Eigen::Vector3d(1.0, u, v).normalized()));
    }
  }
  return dirs;
}

// Camera-like: the simulated D435-class camera the depth_camera preset is derived for, 87 x 58
// degrees, 160 x 120 pixels (0.54 degrees, half the preset's depth-image pixel), 10 m, noise
// 0.001 d^2. Fewer columns (rows in proportion) keep the long sequences cheap where the test
// is not about false positives.
Sensor Camera(int cols = 160) {
  Sensor s;
  s.dirs_S = PinholeDirections(cols, cols * 3 / 4, 87.0, 58.0);
  s.max_range_m = 10.0;
  s.noise_b_per_m = 0.001;
  return s;
}

// LiDAR-like: the full circle x [-15, 15] degrees, swept in 0.1 s.
Sensor Lidar(double step_deg = 0.75) {
  Sensor s;
  s.dirs_S = GridDirections(-180.0, 180.0, step_deg, -15.0, 15.0, step_deg);
  s.max_range_m = 40.0;
  s.noise_a_m = 0.02;
  s.sweep_s = 0.1;
  return s;
}

// The mid360 preset with the elevation band of the LiDAR-like grid (the preset's other fields,
// among them the full-circle azimuth range and the 0.015 rad pixels, unchanged).
DetectorOptions LidarOptions() {
  DetectorOptions o = DetectorOptions::Preset("mid360");
  o.el_min_deg = -17.0;
  o.el_max_deg = 17.0;
  o.free_el_min_deg = -15.0;
  o.free_el_max_deg = 15.0;
  EXPECT_TRUE(o.Validate().ok()) << o.Validate().message();
  return o;
}

struct Frame {
  std::vector<Point> points;
  std::vector<int> truth;  // primitive id per point (kGround for the ground)
};

using PoseAt = std::function<Pose(double)>;

PoseAt StaticPose(const Eigen::Vector3d& p_W, double yaw = 0.0) {
  const Pose T_WS = Pose::FromXyzRpy(p_W, 0.0, 0.0, yaw);
  return [=](double) { return T_WS; };
}

// The nearest hit along every ray within the sensor's range, de-skewed: each ray is cast from
// the pose at its capture time t_s + dt against the world at that time, and its hit expressed
// in S at the frame stamp t_s. Rays that hit nothing return nothing (a real sensor against the
// sky).
Frame Cast(const Scene& scene, const Sensor& sensor, double t_s, const PoseAt& pose_at, std::mt19937* rng) {
  Frame f;
  f.points.reserve(sensor.dirs_S.size());
  f.truth.reserve(sensor.dirs_S.size());
  const Pose T_SW = pose_at(t_s).Inverse();
  const Eigen::Matrix3d R_SW = T_SW.R();
  const Eigen::Vector3d p_SW = T_SW.p;
  const double r_sw[9] = {R_SW(0, 0), R_SW(0, 1), R_SW(0, 2), R_SW(1, 0), R_SW(1, 1),
                          R_SW(1, 2), R_SW(2, 0), R_SW(2, 1), R_SW(2, 2)};
  std::vector<V3> at(scene.objects.size());
  std::vector<V3> half(scene.objects.size());
  for (std::size_t k = 0; k < scene.objects.size(); ++k) half[k] = ToV3(scene.objects[k].half_m);
  double at_s = kNan;  // the capture time `at`, o and r_ws are for
  V3 o;
  double r_ws[9] = {};
  std::normal_distribution<double> gauss(0.0, 1.0);
  for (const V3& d_S : sensor.dirs_S) {
    const double dt = sensor.sweep_s > 0.0
                          ? sensor.sweep_s * (std::atan2(d_S.y, d_S.x) + std::numbers::pi) / (2.0 * std::numbers::pi)
                          : 0.0;
    if (!(std::fabs(t_s + dt - at_s) < 1e-9)) {  // a new column of the sweep
      at_s = t_s + dt;
      for (std::size_t k = 0; k < scene.objects.size(); ++k) at[k] = ToV3(scene.objects[k].At(at_s));
      const Pose T_WS = pose_at(at_s);
      const Eigen::Matrix3d R = T_WS.R();
      for (int i = 0; i < 9; ++i) r_ws[i] = R(i / 3, i % 3);
      o = ToV3(T_WS.p);
    }
    const V3 d = {r_ws[0] * d_S.x + r_ws[1] * d_S.y + r_ws[2] * d_S.z,
                  r_ws[3] * d_S.x + r_ws[4] * d_S.y + r_ws[5] * d_S.z,
                  r_ws[6] * d_S.x + r_ws[7] * d_S.y + r_ws[8] * d_S.z};
    double best = kInf;
    int id = -1;
    if (scene.ground && d.z < -1e-12) {
      best = -o.z / d.z;
      id = kGround;
    }
    for (std::size_t k = 0; k < scene.objects.size(); ++k) {
      const Primitive& p = scene.objects[k];
      double t = kInf;
      switch (p.kind) {
        case Primitive::Kind::kBox:
          t = HitBox(o, d, at[k], half[k]);
          break;
        case Primitive::Kind::kSphere:
          t = HitSphere(o, d, at[k], p.radius_m);
          break;
        case Primitive::Kind::kCylinder:
          t = HitCylinder(o, d, at[k], p.radius_m, p.height_m);
          break;
      }
      if (t < best) {
        best = t;
        id = p.id;
      }
    }
    if (id < 0 || best > sensor.max_range_m || (sensor.min_depth_m > 0.0 && best * d_S.x < sensor.min_depth_m))
      continue;
    double range = best;
    if (rng != nullptr) range += (sensor.noise_a_m + sensor.noise_b_per_m * best * best) * gauss(*rng);
    const double wx = o.x + range * d.x;
    const double wy = o.y + range * d.y;
    const double wz = o.z + range * d.z;
    f.points.push_back({static_cast<float>(r_sw[0] * wx + r_sw[1] * wy + r_sw[2] * wz + p_SW.x()),
                        static_cast<float>(r_sw[3] * wx + r_sw[4] * wy + r_sw[5] * wz + p_SW.y()),
                        static_cast<float>(r_sw[6] * wx + r_sw[7] * wy + r_sw[8] * wz + p_SW.z()),
                        static_cast<float>(at_s - t_s)});
    f.truth.push_back(id);
  }
  return f;
}

using OnFrame = std::function<void(int, double, const Frame&, const FrameLabels&)>;

// Frames at rate_hz from t = 0; every Detect must succeed.
void RunSequence(MovingPointDetector& det, const Scene& scene, const Sensor& sensor, double rate_hz, int frames,
                 const PoseAt& pose_at, std::uint32_t seed, const OnFrame& on_frame) {
  std::mt19937 rng(seed);
  FrameLabels labels;
  for (int k = 0; k < frames; ++k) {
    const double t = k / rate_hz;
    const Frame f = Cast(scene, sensor, t, pose_at, &rng);
    const Status s = det.Detect(t, pose_at(t), f.points, labels);
    ASSERT_TRUE(s.ok()) << "frame " << k << ": " << s.message();
    ASSERT_EQ(labels.point_out.size(), f.points.size());
    ASSERT_EQ(labels.frame_out.size(), f.points.size());
    ASSERT_EQ(labels.test.size(), f.points.size());
    if (on_frame) on_frame(k, t, f, labels);
  }
}

// Label counts over a selection of points.
struct Counts {
  long points = 0;
  long point_dyn = 0;
  long frame_dyn = 0;
  long test[5] = {0, 0, 0, 0, 0};

  double PointRate() const { return points > 0 ? static_cast<double>(point_dyn) / static_cast<double>(points) : 0.0; }
  double FrameRate() const { return points > 0 ? static_cast<double>(frame_dyn) / static_cast<double>(points) : 0.0; }
  double TestRate(int k) const { return points > 0 ? static_cast<double>(test[k]) / static_cast<double>(points) : 0.0; }
};

void Add(Counts& c, const FrameLabels& labels, std::size_t i) {
  ++c.points;
  c.point_dyn += labels.point_out[i] == PointLabel::kDynamic ? 1 : 0;
  c.frame_dyn += labels.frame_out[i] == PointLabel::kDynamic ? 1 : 0;
  ++c.test[std::min<int>(labels.test[i], 4)];
}

std::string Describe(const Counts& c) {
  return std::to_string(c.points) + " points, point-out " + std::to_string(c.point_dyn) + ", frame-out " +
         std::to_string(c.frame_dyn) + ", tests 1/2/3/4 " + std::to_string(c.test[1]) + "/" +
         std::to_string(c.test[2]) + "/" + std::to_string(c.test[3]) + "/" + std::to_string(c.test[4]);
}

// The summary of a behaviour test, printed (the measured rates are the point of these tests)
// and returned for SCOPED_TRACE, so it is attached to every failure.
std::string Report(const std::string& text) {
  std::printf("[ summary  ] %s\n", text.c_str());
  return text;
}

double Azimuth(const Point& p) { return std::atan2(static_cast<double>(p.y), static_cast<double>(p.x)); }

// ---------------------------------------------------------------------------------------------
// Options and presets

TEST(DetectorOptionsTest, EveryPresetValidates) {
  const std::vector<std::string> names = DetectorOptions::PresetNames();
  ASSERT_EQ(names.size(), 3u);
  for (const std::string& name : names) {
    SCOPED_TRACE(name);
    const DetectorOptions o = DetectorOptions::Preset(name);
    const Status s = o.Validate();
    EXPECT_TRUE(s.ok()) << s.message();
    EXPECT_GT(o.ImageWidth(), 0);
    EXPECT_GT(o.ImageHeight(), 0);
    // The image covers the configured field of view.
    EXPECT_GE(o.ImageWidth() * o.hor_res_rad, (o.az_max_deg - o.az_min_deg) * kDeg - 1e-9);
    EXPECT_GE(o.ImageHeight() * o.ver_res_rad, (o.el_max_deg - o.el_min_deg) * kDeg - 1e-9);
    EXPECT_NO_THROW(MovingPointDetector det(o));
  }
  EXPECT_TRUE(DetectorOptions().Validate().ok());
  EXPECT_TRUE(DetectorOptions::Preset("mid360").FullCircle());
  EXPECT_TRUE(DetectorOptions::Preset("spinning_lidar").FullCircle());
  EXPECT_FALSE(DetectorOptions::Preset("depth_camera").FullCircle());
}

TEST(DetectorOptionsTest, UnknownPresetThrowsNamingIt) {
  try {
    (void)DetectorOptions::Preset("nope");
    FAIL() << "Preset(\"nope\") did not throw";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("nope"), std::string::npos) << e.what();
  }
}

TEST(DetectorOptionsTest, InvalidOptionsNameTheFieldAndThrowFromTheConstructor) {
  struct Case {
    const char* field;
    std::function<void(DetectorOptions&)> edit;
  };
  const std::vector<Case> cases = {
      {"hor_res_rad", [](DetectorOptions& o) { o.hor_res_rad = 0.0; }},
      {"ver_res_rad", [](DetectorOptions& o) { o.ver_res_rad = kNan; }},
      {"az_max_deg", [](DetectorOptions& o) { o.az_max_deg = o.az_min_deg; }},
      {"az_max_deg",
       [](DetectorOptions& o) {
         o.az_min_deg = 30.0;
         o.az_max_deg = -30.0;
       }},
      {"el_max_deg", [](DetectorOptions& o) { o.el_max_deg = o.el_min_deg - 1.0; }},
      {"occluded_map_thr1", [](DetectorOptions& o) { o.occluded_map_thr1 = o.max_depth_images + 1; }},
      {"max_depth_images", [](DetectorOptions& o) { o.max_depth_images = 0; }},
      {"max_range_m", [](DetectorOptions& o) { o.max_range_m = o.min_range_m; }},
      {"depth_image_dur_s", [](DetectorOptions& o) { o.depth_image_dur_s = -0.1; }},
      {"depth_image_dur_s", [](DetectorOptions& o) { o.depth_image_dur_s = 61.0; }},
      {"max_pixel_points", [](DetectorOptions& o) { o.max_pixel_points = 256; }},
      {"trust_ratio", [](DetectorOptions& o) { o.trust_ratio = 1.5; }},
      {"voxel_m", [](DetectorOptions& o) { o.voxel_m = kInf; }},
      {"free_votes1", [](DetectorOptions& o) { o.free_votes1 = o.occluded_map_thr1 + 1; }},
      {"free_votes1", [](DetectorOptions& o) { o.free_votes1 = -1; }},
      {"carry_generations", [](DetectorOptions& o) { o.carry_generations = 251; }},
      {"carry_generations", [](DetectorOptions& o) { o.carry_generations = -1; }},
      {"carry_depth_m", [](DetectorOptions& o) { o.carry_depth_m = kNan; }},
      {"carry_speed_mps", [](DetectorOptions& o) { o.carry_speed_mps = -1.0; }},
      {"interp_half_px1", [](DetectorOptions& o) { o.interp_half_px1 = 4; }},
      {"interp_half_px1", [](DetectorOptions& o) { o.interp_half_px1 = -1; }},
      {"interp_depth1_m", [](DetectorOptions& o) { o.interp_depth1_m = kNan; }},
      {"interp_depth1_per_m", [](DetectorOptions& o) { o.interp_depth1_per_m = 1.5; }},
      {"interp_span1", [](DetectorOptions& o) { o.interp_span1 = -0.1; }},
      // Fine enough for the range checks, but the image would be too large.
      {"hor_res_rad",
       [](DetectorOptions& o) {
         o.hor_res_rad = 1e-4;
         o.ver_res_rad = 1e-4;
       }},
  };
  for (const std::string& preset : DetectorOptions::PresetNames()) {
    for (const Case& c : cases) {
      SCOPED_TRACE(preset + ": " + c.field);
      DetectorOptions o = DetectorOptions::Preset(preset);
      c.edit(o);
      const Status s = o.Validate();
      ASSERT_FALSE(s.ok());
      EXPECT_NE(s.message().find(c.field), std::string::npos) << s.message();
      try {
        MovingPointDetector det(o);
        ADD_FAILURE() << "the constructor accepted invalid options";
      } catch (const Error& e) {
        EXPECT_NE(std::string(e.what()).find(c.field), std::string::npos) << e.what();
      }
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Static worlds: no false positives

// Ground, a back wall, two side walls, a crate, a pillar and a floating ball: all static.
Scene StaticRoomAhead() {
  Scene s;
  s.objects.push_back(Box(1, {9.5, 0.0, 1.5}, {0.25, 8.0, 1.5}));
  s.objects.push_back(Box(2, {5.0, 4.5, 1.5}, {5.0, 0.2, 1.5}));
  s.objects.push_back(Box(3, {5.0, -4.5, 1.5}, {5.0, 0.2, 1.5}));
  s.objects.push_back(Box(4, {5.0, -1.5, 0.5}, {0.5, 0.5, 0.5}));
  s.objects.push_back(Box(5, {6.0, 1.2, 1.25}, {0.2, 0.2, 1.25}));
  s.objects.push_back(Sphere(6, {4.0, 0.5, 2.0}, 0.3));
  return s;
}

TEST(DetectorStaticWorld, CameraMovingThroughAStaticRoomLabelsNothingDynamic) {
  if (kSlowBuild) GTEST_SKIP() << kOptimizedOnly;
  // The camera moves forward at 0.5 m/s with a yaw and pitch sway, 30 Hz for 1.3 s; after 0.8 s
  // of warm-up (the preset's ring spans 0.6 s, plus the 0.1 s buffer delay) fewer than 0.1 % of
  // the points may be labelled dynamic, point-out and frame-out.
  const Scene scene = StaticRoomAhead();
  const Sensor sensor = Camera();
  MovingPointDetector det(DetectorOptions::Preset("depth_camera"));
  const PoseAt pose = [](double t) {
    return Pose::FromXyzRpy({0.5 * t, 0.0, 1.0}, 0.0, 0.02 * std::sin(1.3 * t), 0.1 * std::sin(0.8 * t));
  };
  Counts all;
  RunSequence(det, scene, sensor, 30.0, 39, pose, 11, [&](int, double t, const Frame& f, const FrameLabels& labels) {
    if (t < 0.8) return;
    for (std::size_t i = 0; i < f.points.size(); ++i) Add(all, labels, i);
  });
  SCOPED_TRACE(Report(Describe(all)));
  ASSERT_GT(all.points, 200000);
  EXPECT_LT(all.PointRate(), 1e-3);
  EXPECT_LT(all.FrameRate(), 1e-3);
  EXPECT_GE(det.ImagesInUse(), 2);
}

// A closed room around the LiDAR with a crate and a ball straddling the azimuth seam behind it
// (negative x, across y = 0) and a crate straddling azimuth 0 ahead.
Scene StaticRoomAround() {
  Scene s;
  s.objects.push_back(Box(1, {8.2, 0.0, 1.5}, {0.2, 8.4, 1.5}));
  s.objects.push_back(Box(2, {-8.2, 0.0, 1.5}, {0.2, 8.4, 1.5}));
  s.objects.push_back(Box(3, {0.0, 8.2, 1.5}, {8.0, 0.2, 1.5}));
  s.objects.push_back(Box(4, {0.0, -8.2, 1.5}, {8.0, 0.2, 1.5}));
  s.objects.push_back(Box(5, {-3.0, 0.0, 0.4}, {0.4, 0.6, 0.4}));
  s.objects.push_back(Sphere(6, {-5.0, 0.0, 1.2}, 0.4));
  s.objects.push_back(Box(7, {4.0, 0.0, 0.5}, {0.3, 0.5, 0.5}));
  return s;
}

TEST(DetectorStaticWorld, LidarTurningInAStaticRoomLabelsNothingDynamicAcrossTheSeam) {
  if (kSlowBuild) GTEST_SKIP() << kOptimizedOnly;
  // mid360-like (full circle, columns wrap) at 10 Hz for 2.2 s; the sensor drifts and turns at
  // 0.3 rad/s so the seam sweeps over the walls and the objects behind it.
  const Scene scene = StaticRoomAround();
  const Sensor sensor = Lidar();
  MovingPointDetector det(LidarOptions());
  const PoseAt pose = [](double t) { return Pose::FromXyzRpy({0.2 * t, 0.1 * t, 1.0}, 0.0, 0.0, 0.3 * t); };
  Counts all;
  Counts seam;  // points within 10 degrees of azimuth +-pi in S
  RunSequence(det, scene, sensor, 10.0, 22, pose, 12, [&](int, double t, const Frame& f, const FrameLabels& labels) {
    if (t < 1.0) return;
    for (std::size_t i = 0; i < f.points.size(); ++i) {
      Add(all, labels, i);
      if (std::fabs(Azimuth(f.points[i])) > 170.0 * kDeg) Add(seam, labels, i);
    }
  });
  SCOPED_TRACE(Report("all: " + Describe(all) + "; seam: " + Describe(seam)));
  ASSERT_GT(seam.points, 3000);
  EXPECT_LT(all.PointRate(), 1e-3);
  EXPECT_LT(all.FrameRate(), 1e-3);
  EXPECT_LT(seam.PointRate(), 1e-3);
  EXPECT_LT(seam.FrameRate(), 1e-3);
}

// ---------------------------------------------------------------------------------------------
// Test 1: motion across the beam

TEST(DetectorTest1, SphereCrossingInFrontOfAWallIsFoundByOcclusion) {
  if (kSlowBuild) GTEST_SKIP() << kOptimizedOnly;
  // A ball of radius 0.4 m 4 m ahead crosses from right to left at 3 m/s in front of a wall
  // 7 m ahead; the camera is static, 30 Hz. The ball enters the view at t = 0.8 s, after the
  // warm-up.
  Scene scene;
  scene.objects.push_back(Box(1, {7.25, 0.0, 1.5}, {0.25, 8.0, 1.5}));
  scene.objects.push_back(Sphere(2, {4.0, -4.2 - 3.0 * 0.8, 1.0}, 0.4, {0.0, 3.0, 0.0}));
  const Sensor sensor = Camera();
  MovingPointDetector det(DetectorOptions::Preset("depth_camera"));
  Counts ball;
  Counts background;
  RunSequence(det, scene, sensor, 30.0, 48, StaticPose({0.0, 0.0, 1.0}), 21,
              [&](int, double t, const Frame& f, const FrameLabels& labels) {
                if (t < 1.3) return;  // the ball has moved in view for 0.5 s
                for (std::size_t i = 0; i < f.points.size(); ++i) Add(f.truth[i] == 2 ? ball : background, labels, i);
              });
  SCOPED_TRACE(Report("ball: " + Describe(ball) + "; background: " + Describe(background)));
  ASSERT_GT(ball.points, 3000);
  EXPECT_GT(ball.FrameRate(), 0.8);
  EXPECT_GT(ball.TestRate(1), 0.5) << "test 1 fires on most of the ball";
  EXPECT_LT(background.FrameRate(), 5e-3);
}

// The camera backs away from a box face it starts 0.15 m from, inside its blind zone (0.3 m in
// depth, as the simulated camera's), as in paper_scene2 seed 21 of dynipc: the vehicle turned
// between boxes 0.3-0.8 m from its center and up to 47 % of the points of a frame were
// labelled moving. In the first second the face's points lie in the blind zone of older
// images, which saw nothing there while the face, under 0.2 m away, hid the whole view and
// returned nothing (an empty pixel in view counts as free space). (Around the face that is a
// limit: the ground revealed there occludes that "free space" and fires test 1, though the
// frame-out drops it; docs/detect.md.)
TEST(DetectorTest1, ABoxFaceComingOutOfTheBlindZoneStaysStatic) {
  if (kSlowBuild) GTEST_SKIP() << kOptimizedOnly;
  Scene scene;
  scene.ground = false;
  scene.objects.push_back(Box(2, {0.35, 0.0, 1.0}, {0.2, 0.3, 0.3}));  // its face at x = 0.15 m
  Sensor sensor = Camera();
  sensor.min_depth_m = 0.3;
  const PoseAt backing = [](double t) { return Pose::FromXyzRpy({-0.4 * t, 0.0, 1.0}, 0.0, 0.0, 0.0); };
  MovingPointDetector det(DetectorOptions::Preset("depth_camera"));
  Counts face;
  RunSequence(det, scene, sensor, 30.0, 45, backing, 29, [&](int, double, const Frame& f, const FrameLabels& labels) {
    for (std::size_t i = 0; i < f.points.size(); ++i) Add(face, labels, i);
  });
  SCOPED_TRACE(Report("face: " + Describe(face)));
  ASSERT_GT(face.points, 20000) << "the face is in view, 0.3 to 0.75 m away, for most of the run";
  EXPECT_LT(face.FrameRate(), 1e-3);
  EXPECT_EQ(face.test[1], 0) << "no image votes on a point in its blind zone";
}

// Runs a detector with options `o` over `scene` from a sensor standing at sensor_p_W and counts
// the ball (primitive 2) in the frames where ball_counted(t) holds and primitive 3 in the
// frames from other_from_s on.
Counts CountBallAndObject(const DetectorOptions& o, const Scene& scene, const Sensor& sensor, double rate_hz,
                          int frames, std::uint32_t seed, const std::function<bool(double)>& ball_counted,
                          double other_from_s, Counts& other, const Eigen::Vector3d& sensor_p_W = {0.0, 0.0, 1.0}) {
  MovingPointDetector det(o);
  Counts ball;
  RunSequence(det, scene, sensor, rate_hz, frames, StaticPose(sensor_p_W), seed,
              [&](int, double t, const Frame& f, const FrameLabels& labels) {
                const bool count_ball = ball_counted(t);
                const bool count_other = t >= other_from_s;
                for (std::size_t i = 0; i < f.points.size(); ++i) {
                  if (count_ball && f.truth[i] == 2) Add(ball, labels, i);
                  if (count_other && f.truth[i] == 3) Add(other, labels, i);
                }
              });
  return ball;
}

// A ball passing through a box near a static camera, as the spheres of paper_scene2 pass
// through the boxes they meet: inside the box only its cap bulges out of the face, within
// 0.3 m of it, next to face points at about its range. Counts the ball while its cap lies
// wholly on the face (|y| < 0.6 m: the cap's rim has a radius of 0.39 m, the face a half
// width of 1 m) and the box's points over the whole run.
Counts BallThroughABox(const DetectorOptions& o, Counts& box) {
  // The face is 2.5 m ahead, 2 m wide; the ball (radius 0.4 m) crosses at 2 m/s along y with
  // its center 0.1 m inside the face, from y = -2.5 m at t = 0.7 s (after the warm-up); a wall
  // 7 m ahead.
  Scene scene;
  scene.objects.push_back(Box(1, {7.25, 0.0, 1.5}, {0.25, 8.0, 1.5}));
  scene.objects.push_back(Box(3, {3.0, 0.0, 1.5}, {0.5, 1.0, 1.5}));
  scene.objects.push_back(Sphere(2, {2.6, -2.5 - 2.0 * 0.7, 1.0}, 0.4, {0.0, 2.0, 0.0}));
  const auto cap_on_face = [](double t) { return std::fabs(-2.5 + 2.0 * (t - 0.7)) < 0.6; };
  return CountBallAndObject(o, scene, Camera(), 30.0, 75, 31, cap_on_face, 0.0, box);
}

TEST(DetectorTest1, ABallPassingThroughABoxIsFoundWithTheCameraTolerances) {
  if (kSlowBuild) GTEST_SKIP() << kOptimizedOnly;
  const DetectorOptions preset = DetectorOptions::Preset("depth_camera");
  ASSERT_GT(preset.map_cons_depth1_per_m, 0.0);
  // Each of the preset's two changes alone: the occlusion margin it had (0.3 m + 0.03 d, more
  // than the cap's bulge) and the consistency tolerance it had (a fixed 0.3 m).
  DetectorOptions old_margin = preset;
  old_margin.enter_max_m = 0.3;
  DetectorOptions old_tolerance = preset;
  old_tolerance.map_cons_depth1_m = 0.3;
  old_tolerance.map_cons_depth1_per_m = 0.0;
  Counts box, box_margin, box_tolerance;
  const Counts ball = BallThroughABox(preset, box);
  const Counts ball_margin = BallThroughABox(old_margin, box_margin);
  const Counts ball_tolerance = BallThroughABox(old_tolerance, box_tolerance);
  SCOPED_TRACE(Report("preset: ball " + Describe(ball) + "; box " + Describe(box) + " | old margin: ball " +
                      Describe(ball_margin) + " | old tolerance: ball " + Describe(ball_tolerance)));
  ASSERT_GT(ball.points, 3000);
  ASSERT_GT(box.points, 50000);
  EXPECT_GT(ball.FrameRate(), 0.7);
  EXPECT_LT(ball_margin.FrameRate(), ball.FrameRate() - 0.3) << "the cap occludes the face by less than the margin";
  EXPECT_LT(ball_tolerance.FrameRate(), ball.FrameRate() - 0.3) << "the cap is consistent with the face beside it";
  EXPECT_LT(box.FrameRate(), 0.02);
}

// A ball (radius 0.3 m) crossing at 1.5 m/s and grazing through the front of a tree trunk
// (radius 0.15 m) 5 m from a static mid360-like LiDAR, a wall 15 m away: in front of the
// trunk its points lie within the consistency window of the trunk's points and up to 0.55 m
// nearer. Counts the ball while its center is within 0.6 m of the trunk's axis in y.
Counts BallPastATrunk(double map_cons_depth1_m, Counts& trunk) {
  Scene scene;
  scene.objects.push_back(Box(1, {15.25, 0.0, 1.5}, {0.25, 15.0, 1.5}));
  scene.objects.push_back(Cylinder(3, {5.0, 0.0, 0.0}, 0.15, 3.0));
  scene.objects.push_back(Sphere(2, {4.6, -3.0 - 1.5 * 1.0, 1.0}, 0.3, {0.0, 1.5, 0.0}));
  DetectorOptions o = LidarOptions();
  o.map_cons_depth1_m = map_cons_depth1_m;
  const auto near_trunk = [](double t) { return std::fabs(-3.0 + 1.5 * (t - 1.0)) < 0.6; };
  return CountBallAndObject(o, scene, Lidar(), 10.0, 55, 37, near_trunk, 0.0, trunk);
}

TEST(DetectorTest1, ABallPastATrunkIsFoundWithTheMid360Tolerance) {
  if (kSlowBuild) GTEST_SKIP() << kOptimizedOnly;
  const double preset_tol_m = LidarOptions().map_cons_depth1_m;
  Counts trunk, trunk_ref;
  const Counts ball = BallPastATrunk(preset_tol_m, trunk);
  const Counts ball_ref = BallPastATrunk(0.5, trunk_ref);
  SCOPED_TRACE(Report("preset: ball " + Describe(ball) + "; trunk " + Describe(trunk) + " | reference 0.5 m: ball " +
                      Describe(ball_ref) + "; trunk " + Describe(trunk_ref)));
  ASSERT_GT(ball.points, 500);
  ASSERT_GT(trunk.points, 5000);
  EXPECT_GT(ball.FrameRate(), 0.8);
  EXPECT_LT(ball_ref.FrameRate(), ball.FrameRate() - 0.15) << "the reference's tolerance holds the ball to the trunk";
  EXPECT_EQ(trunk.frame_dyn, 0);
}

// A ball brushing past a pillar: the frame-out box fill and growth must not take the
// pillar with it; the pillar was seen static in the newest depth image at the same pixel and
// range.
Counts PillarBeforeTheBall(double seen_static_tol_m, Counts& ball) {
  // The ball (radius 0.4 m) crosses at 3 m/s 3.85 m ahead, brushing through the back 5 cm of a
  // pillar 0.3 m square (as the spheres of paper_scene2 pass through boxes), in front of a wall
  // 7 m ahead.
  Scene scene;
  scene.objects.push_back(Box(1, {7.25, 0.0, 1.5}, {0.25, 8.0, 1.5}));
  scene.objects.push_back(Box(3, {3.4, 0.0, 1.5}, {0.15, 0.15, 1.5}));
  scene.objects.push_back(Sphere(2, {3.85, -4.2 - 3.0 * 0.8, 1.0}, 0.4, {0.0, 3.0, 0.0}));
  DetectorOptions o = DetectorOptions::Preset("depth_camera");
  o.seen_static_tol_m = seen_static_tol_m;
  Counts pillar;
  ball = CountBallAndObject(
      o, scene, Camera(), 30.0, 60, 23, [](double t) { return t >= 1.3; }, 1.3, pillar);
  return pillar;
}

TEST(DetectorFrameOut, APillarBeforeTheBallStaysStatic) {
  if (kSlowBuild) GTEST_SKIP() << kOptimizedOnly;
  Counts ball, ball_off;
  const Counts pillar = PillarBeforeTheBall(0.1, ball);
  const Counts pillar_off = PillarBeforeTheBall(0.0, ball_off);
  SCOPED_TRACE(Report("seen-static check on: ball " + Describe(ball) + "; pillar " + Describe(pillar) +
                      " | off: ball " + Describe(ball_off) + "; pillar " + Describe(pillar_off)));
  ASSERT_GT(ball.points, 2000);
  ASSERT_GT(pillar.points, 10000);
  EXPECT_GT(ball.FrameRate(), 0.8);
  // Without the check the box fill and the growth take pillar points next to the ball.
  EXPECT_GT(pillar_off.frame_dyn, 5 * std::max(1L, pillar.frame_dyn));
  EXPECT_LT(pillar.FrameRate(), 2e-3);
}

// A ball beside a box whose top is above the ball's center, seen from above: the frame-out box
// of the ball (grown by a voxel) holds a strip of the box top but not the floor, so the plane
// with the most inliers among its non-event points is the box top, through the ball.
Counts BallBesideABoxTop(bool ground_under_events, Counts& box) {
  // The camera 2 m up; the ball (radius 0.4 m, center 1 m up) swings along x, 3-5 m ahead, at
  // y = 0; the box (top 1.2 m up) runs along x from y = 0.5 m; a wall 8 m ahead.
  Scene scene;
  scene.objects.push_back(Box(1, {8.25, 0.0, 1.5}, {0.25, 8.0, 1.5}));
  scene.objects.push_back(Box(3, {4.5, 1.0, 0.6}, {2.5, 0.5, 0.6}));
  scene.objects.push_back(Swinging(Sphere(2, {4.0, 0.0, 1.0}, 0.4), {1.0, 0.0, 0.0}, 2.0));
  DetectorOptions o = DetectorOptions::Preset("depth_camera");
  o.ground_under_events = ground_under_events;
  return CountBallAndObject(o, scene, Camera(), 30.0, 75, 27, [](double t) { return t >= 1.0; }, 1.0, box,
                            {0.0, 0.0, 2.0});
}

TEST(DetectorFrameOut, TheGroundUnderABallIsNotTheBoxTopBesideIt) {
  if (kSlowBuild) GTEST_SKIP() << kOptimizedOnly;
  Counts box, box_off;
  const Counts ball = BallBesideABoxTop(true, box);
  const Counts ball_off = BallBesideABoxTop(false, box_off);
  SCOPED_TRACE(Report("ground under the events: ball " + Describe(ball) + "; box " + Describe(box) +
                      " | any plane: ball " + Describe(ball_off) + "; box " + Describe(box_off)));
  ASSERT_GT(ball.points, 2000);
  // Measured: 0.88 of the ball's points against 0.62 (below its point-out labels: the plane took
  // events too).
  EXPECT_GT(ball.FrameRate(), 0.8);
  EXPECT_GT(ball.frame_dyn, ball_off.frame_dyn + ball.points / 8) << "the box top's plane took the ball's middle";
  EXPECT_LT(ball_off.frame_dyn, ball_off.point_dyn);
  EXPECT_LT(box.FrameRate(), 0.01);
}

// A ball revealed by parallax from behind a box the camera flies past: in every older image the
// box stood in front of its first pixels, so no test can fire there and its first points are
// stored static; as it moves on, those points were the static neighbours that made its next
// points consistent with the static map. Returns the counts of the ball from t = 1.3 s (its
// first points came out at 0.67 s) and of everything else. carry_generations < 0: the preset's.
Counts BallRevealedBehindABox(double static_persist_s, Counts& rest, int carry_generations = -1) {
  // The camera flies +x at 3 m/s from (0, 0, 1); a box 2-4 m ahead hides y < -0.4 at its far
  // end; the ball (radius 0.4 m) 7 m ahead moves +y at 1 m/s from y = -2; a wall 12 m ahead.
  Scene scene;
  scene.objects.push_back(Box(1, {12.25, 0.0, 1.5}, {0.25, 8.0, 1.5}));
  scene.objects.push_back(Box(3, {3.0, -0.7, 1.5}, {1.0, 0.3, 1.5}));
  scene.objects.push_back(Sphere(2, {7.0, -2.0, 1.0}, 0.4, {0.0, 1.0, 0.0}));
  DetectorOptions o = DetectorOptions::Preset("depth_camera");
  o.static_persist_s = static_persist_s;
  if (carry_generations >= 0) o.carry_generations = carry_generations;
  MovingPointDetector det(o);
  Counts ball;
  const PoseAt pose_at = [](double t) { return Pose::FromXyzRpy({3.0 * t, 0.0, 1.0}, 0.0, 0.0, 0.0); };
  RunSequence(det, scene, Camera(), 30.0, 60, pose_at, 29,
              [&](int, double t, const Frame& f, const FrameLabels& labels) {
                if (t < 1.3) return;
                for (std::size_t i = 0; i < f.points.size(); ++i) Add(f.truth[i] == 2 ? ball : rest, labels, i);
              });
  return ball;
}

TEST(DetectorPersistence, ABallRevealedBehindABoxIsNotItsOwnBackground) {
  if (kSlowBuild) GTEST_SKIP() << kOptimizedOnly;
  const double persist_s = DetectorOptions::Preset("depth_camera").static_persist_s;
  ASSERT_GT(persist_s, 0.0);
  Counts rest, rest_alone, rest_off;
  const Counts ball = BallRevealedBehindABox(persist_s, rest);
  // Persistence alone, and neither: test 4 (on in the preset) also continues the ball once
  // found, so the comparison leaves it out.
  const Counts ball_alone = BallRevealedBehindABox(persist_s, rest_alone, 0);
  const Counts ball_off = BallRevealedBehindABox(0.0, rest_off, 0);
  SCOPED_TRACE(Report("preset: ball " + Describe(ball) + "; rest " + Describe(rest) +
                      " | persistence without test 4: " + Describe(ball_alone) + " | neither: ball " +
                      Describe(ball_off) + "; rest " + Describe(rest_off)));
  ASSERT_GT(ball.points, 20000);
  EXPECT_GT(ball.FrameRate(), 0.9);
  EXPECT_GT(ball_alone.FrameRate(), 0.9);
  // Without persistence the ball's own first points hide much of it from the tests (measured:
  // 0.80 against 0.90 of its points), and the frame-out's boxes fill less of it (0.91 against
  // 0.98).
  EXPECT_LT(ball_off.PointRate(), ball_alone.PointRate() - 0.08);
  EXPECT_LT(ball_off.FrameRate(), ball_alone.FrameRate() - 0.05);
  EXPECT_LT(rest.FrameRate(), 2e-3);
  EXPECT_LT(rest_alone.FrameRate(), 2e-3);
}

// ---------------------------------------------------------------------------------------------
// Test 4, continuation. A ball (radius 0.4 m) swings along the optical axis of a static camera,
// x = 3 - 2 sin(2 t) m (0.3 m to the side, a wall 7 m ahead): it comes within 0.6 m of the
// camera at t = 0.79 s, just after the warm-up, and recedes. Near the camera it covers the same
// pixels in every older image, which then hold only its own points: no background for test 1,
// and test 2 finds it only in some frames. Counts the ball over t in [from_s, to_s] and
// everything else over the whole run.
Counts BallRecedingFromTheCamera(int carry_generations, double from_s, double to_s, Counts& rest) {
  Scene scene;
  scene.objects.push_back(Box(1, {7.25, 0.0, 1.5}, {0.25, 8.0, 1.5}));
  scene.objects.push_back(Swinging(Sphere(2, {3.0, 0.3, 1.0}, 0.4), {-2.0, 0.0, 0.0}, 2.0));
  DetectorOptions o = DetectorOptions::Preset("depth_camera");
  o.carry_generations = carry_generations;
  MovingPointDetector det(o);
  Counts c;
  RunSequence(det, scene, Camera(), 30.0, 60, StaticPose({0.0, 0.0, 1.0}), 31,
              [&](int, double t, const Frame& f, const FrameLabels& labels) {
                for (std::size_t i = 0; i < f.points.size(); ++i) {
                  if (f.truth[i] != 2) {
                    Add(rest, labels, i);
                  } else if (t >= from_s && t <= to_s) {
                    Add(c, labels, i);
                  }
                }
              });
  return c;
}

TEST(DetectorTest4, ABallRecedingFromTheCameraIsFoundInEveryFrame) {
  if (kSlowBuild) GTEST_SKIP() << kOptimizedOnly;
  const int carry = DetectorOptions::Preset("depth_camera").carry_generations;
  ASSERT_GT(carry, 0);
  Counts rest, rest_off;
  // t in [1.0, 1.5] s: the ball recedes from 1.2 m to 2.7 m at 1.1-1.9 m/s.
  const Counts ball = BallRecedingFromTheCamera(carry, 1.0, 1.5, rest);
  const Counts ball_off = BallRecedingFromTheCamera(0, 1.0, 1.5, rest_off);
  SCOPED_TRACE(Report("test 4 on: ball " + Describe(ball) + "; rest " + Describe(rest) + " | off: ball " +
                      Describe(ball_off) + "; rest " + Describe(rest_off)));
  ASSERT_GT(ball.points, 20000);
  EXPECT_GT(ball.FrameRate(), 0.95);
  EXPECT_GT(ball.test[4], ball.points / 4) << "test 4 carries much of it";
  // Without it the ball is lost in about two frames of three.
  EXPECT_LT(ball_off.FrameRate(), 0.6);
  EXPECT_EQ(ball_off.test[4], 0);
  EXPECT_LT(rest.FrameRate(), 2e-3);
}

// The bound of test 4: a ball crossing against the sky (no ground, nothing behind: free space)
// stops at t = 1.2 s. The older images remember the free space behind it for a while; once
// they hold only the stopped ball, no test fires and test 4 may carry it carry_generations
// generations more (a generation: about one depth image, 0.1 s), then it is static. Test 1
// runs without its 3x3 fallback here: with it, and with a surface behind, the ball's edge
// pixels, which hold only its own dynamic points or mix them with the background, keep test 1
// firing on a stopped object that was found moving (docs/detect.md). Returns the ball's counts
// from t = from_s and sets last_dynamic_s to the last time it had a frame-out dynamic point.
Counts BallThatStops(int carry_generations, double from_s, double& last_dynamic_s) {
  Scene scene;
  scene.ground = false;
  Primitive ball = Sphere(2, {4.0, -4.2 - 3.0 * 0.8, 1.0}, 0.4, {0.0, 3.0, 0.0});
  ball.stop_s = 1.2;
  scene.objects.push_back(ball);
  DetectorOptions o = DetectorOptions::Preset("depth_camera");
  o.carry_generations = carry_generations;
  o.neighbour_fallback = false;
  MovingPointDetector det(o);
  Counts c;
  last_dynamic_s = -1.0;
  RunSequence(det, scene, Camera(80), 30.0, 105, StaticPose({0.0, 0.0, 1.0}), 37,
              [&](int, double t, const Frame& f, const FrameLabels& labels) {
                for (std::size_t i = 0; i < f.points.size(); ++i) {
                  if (f.truth[i] != 2) continue;
                  if (labels.frame_out[i] == PointLabel::kDynamic) last_dynamic_s = t;
                  if (t >= from_s) Add(c, labels, i);
                }
              });
  return c;
}

TEST(DetectorTest4, AStoppedBallIsCarriedOnlyItsGenerationsMore) {
  if (kSlowBuild) GTEST_SKIP() << kOptimizedOnly;
  const int carry = DetectorOptions::Preset("depth_camera").carry_generations;
  ASSERT_GT(carry, 0);
  double last0 = 0.0, last = 0.0, last_more = 0.0, last_long = 0.0;
  BallThatStops(0, 2.8, last0);
  const Counts moving = BallThatStops(carry, 0.9, last);
  BallThatStops(carry + 1, 2.8, last_more);
  const Counts settled_long = BallThatStops(250, 2.8, last_long);
  SCOPED_TRACE(Report("last dynamic at " + std::to_string(last0) + " s without test 4, " + std::to_string(last) +
                      " s with the preset's " + std::to_string(carry) + " generation(s), " + std::to_string(last_more) +
                      " s with one more; from 0.9 s: " + Describe(moving) +
                      " | with 250 generations, from 2.8 s: " + Describe(settled_long)));
  ASSERT_GT(settled_long.points, 1000);
  EXPECT_GT(moving.frame_dyn, moving.points / 4);
  // Each generation adds about one image (3 frames, 0.1 s) after the last test 1-3 event.
  EXPECT_GT(last, last0 + 0.05);
  EXPECT_LT(last, last0 + carry * 0.25 + 0.05);
  EXPECT_GT(last_more, last + 0.05);
  EXPECT_LT(last_more, last + 0.25);
  EXPECT_LT(last_more, 2.8);
  // With a bound beyond the run the stopped ball stays dynamic: the bound is what ends it.
  EXPECT_GT(settled_long.FrameRate(), 0.5);
}

// ---------------------------------------------------------------------------------------------
// Free space at the edge of the range (depth camera, sky behind): the images before saw nothing
// within 10 m along these rays. Runs the camera at pose_at over `scene` (no ground) and counts
// the labels of primitive `id`.
Counts AgainstTheSky(const DetectorOptions& o, const Scene& scene, const PoseAt& pose_at, int id, double from_s) {
  MovingPointDetector det(o);
  Counts c;
  RunSequence(det, scene, Camera(), 30.0, 60, pose_at, 29,
              [&](int, double t, const Frame& f, const FrameLabels& labels) {
                if (t < from_s) return;
                for (std::size_t i = 0; i < f.points.size(); ++i) {
                  if (f.truth[i] == id) Add(c, labels, i);
                }
              });
  return c;
}

// The depth camera preset with free space taking a surface's margin, 0.3 m + 0.03 d (the
// preset's surface margin when free space got its own; 0.1 m + 0.03 d since 2026-12-24).
DetectorOptions FreeSpaceAsASurface() {
  DetectorOptions o = DetectorOptions::Preset("depth_camera");
  o.free_margin_m = -1.0;
  o.enter_max_m = 0.3;
  return o;
}

TEST(DetectorFreeSpace, ABallCrossingNearTheRangeIsFoundWithFreeSpaceItsOwnMargin) {
  if (kSlowBuild) GTEST_SKIP() << kOptimizedOnly;
  // A ball of radius 0.4 m crossing at 6 m/s with its center 9.8 m ahead: its front is 9.4-9.7
  // m away, in front of the 10 m of free space by less than FreeSpaceAsASurface's margin there
  // (0.3 m + 0.03 * d = 0.58 m) but by more than the point's own noise (0.3 m: 3 sigma at 10 m).
  Scene scene;
  scene.ground = false;
  scene.objects.push_back(Sphere(2, {9.8, -4.0, 1.0}, 0.4, {0.0, 6.0, 0.0}));
  const PoseAt still = StaticPose({0.0, 0.0, 1.0});
  const DetectorOptions preset = DetectorOptions::Preset("depth_camera");
  ASSERT_DOUBLE_EQ(preset.free_margin_m, 0.3);
  const Counts now = AgainstTheSky(preset, scene, still, 2, 0.6);
  const Counts before = AgainstTheSky(FreeSpaceAsASurface(), scene, still, 2, 0.6);
  SCOPED_TRACE(Report("ball: " + Describe(now) + " (free space as a surface: " + Describe(before) + ")"));
  ASSERT_GT(now.points, 600);
  EXPECT_GT(now.FrameRate(), 0.5);
  EXPECT_GT(now.TestRate(1), 0.3);
  EXPECT_GT(now.frame_dyn, 3 * before.frame_dyn) << "the surface margin misses most of it";
}

TEST(DetectorFreeSpace, AStillBallEnteringTheRangeStaysStatic) {
  if (kSlowBuild) GTEST_SKIP() << kOptimizedOnly;
  // The camera approaches at 3 m/s a still ball 12.5 m ahead: it comes into the 10 m range, and
  // every image before saw nothing along those rays. But it saw nothing because the ball was
  // beyond its range, not because the space in front of it was empty there: nothing moves.
  Scene scene;
  scene.ground = false;
  scene.objects.push_back(Sphere(3, {12.5, 1.5, 1.0}, 0.4));
  const Counts c = AgainstTheSky(
      DetectorOptions::Preset("depth_camera"), scene,
      [](double t) {
        return Pose::FromXyzRpy({3.0 * t, 0.0, 1.0}, 0.0, 0.0, 0.0);
      },
      3, 0.0);
  SCOPED_TRACE(Report("still ball: " + Describe(c)));
  ASSERT_GT(c.points, 1000);
  EXPECT_EQ(c.point_dyn, 0);
  EXPECT_EQ(c.frame_dyn, 0);
}

// The first frame in which a ball against the sky has a frame-out dynamic point, and its
// counts over the run. The camera flies +x at 3 m/s; the ball (radius 0.4 m) keeps 9.2 m
// ahead of it, crossing at 3 m/s from y = -7 m: it comes into the 10 m range at t = 0.8 s, and
// its range falls to 8.8 m as it nears the axis. An older image, seen from up to 1.7 m farther
// back, has it in front of its free space by the 0.3 m margin only when it is near enough: at
// first the newest closed image alone does.
int FirstFrameFound(const DetectorOptions& o, Counts& ball) {
  Scene scene;
  scene.ground = false;
  scene.objects.push_back(Sphere(2, {9.2, -7.0, 1.0}, 0.4, {3.0, 3.0, 0.0}));
  MovingPointDetector det(o);
  int first = -1;
  const PoseAt pose_at = [](double t) { return Pose::FromXyzRpy({3.0 * t, 0.0, 1.0}, 0.0, 0.0, 0.0); };
  RunSequence(det, scene, Camera(80), 30.0, 75, pose_at, 41,
              [&](int k, double, const Frame& f, const FrameLabels& labels) {
                for (std::size_t i = 0; i < f.points.size(); ++i) {
                  if (f.truth[i] != 2) continue;
                  Add(ball, labels, i);
                  if (first < 0 && labels.frame_out[i] == PointLabel::kDynamic) first = k;
                }
              });
  return first;
}

TEST(DetectorFreeSpace, AgainstFreeSpaceOneVoteFindsABallNearTheRange) {
  if (kSlowBuild) GTEST_SKIP() << kOptimizedOnly;
  const DetectorOptions two = DetectorOptions::Preset("depth_camera");
  ASSERT_EQ(two.free_votes1, 0) << "the preset asks occluded_map_thr1's votes against free space too";
  ASSERT_EQ(two.occluded_map_thr1, 2);
  DetectorOptions one = two;
  one.free_votes1 = 1;
  Counts ball, ball_two;
  const int first = FirstFrameFound(one, ball);
  const int first_two = FirstFrameFound(two, ball_two);
  SCOPED_TRACE(Report("one vote: first found in frame " + std::to_string(first) + ", " + Describe(ball) +
                      " | two votes: frame " + std::to_string(first_two) + ", " + Describe(ball_two)));
  ASSERT_GT(ball.points, 300);
  ASSERT_GE(first, 24) << "found before it was in range";
  // Two votes find it later if at all: every older image but the newest saw it from too far.
  EXPECT_TRUE(first_two < 0 || first_two > first);
  EXPECT_GT(ball.frame_dyn, 5 * std::max(1L, ball_two.frame_dyn));
}

// A gap of a scan pattern (the Mid-360's rosette leaves pixels of an image unsampled among its
// returns) is not a view of free space. A static sensor sees a surface 9.2 m away on a block of
// 7 x 7 depth-image pixels whose centre pixel the pattern never samples, for 2.5 s; then one
// point at 12 m in that pixel, behind the surface: background seen past its edge, not an
// object. Counted as free space (free_max_filled_neighbours 8) the empty pixel makes the point
// occlude "free space" in every closed image; the preset's 0 judges it against the surface
// around, which it does not occlude. Returns the probe's label.
PointLabel ProbeBehindAGap(int free_max_filled_neighbours, int* test_fired) {
  DetectorOptions o = DetectorOptions::Preset("mid360");
  o.free_max_filled_neighbours = free_max_filled_neighbours;
  MovingPointDetector det(o);
  // The point at range_m along the centre of depth-image pixel (col, row).
  const auto point_at = [&](int col, int row, double range_m) {
    const V3 d =
        Ray(o.az_min_deg * kDeg + (col + 0.5) * o.hor_res_rad, o.el_min_deg * kDeg + (row + 0.5) * o.ver_res_rad);
    return Point{static_cast<float>(range_m * d.x), static_cast<float>(range_m * d.y),
                 static_cast<float>(range_m * d.z), 0.0F};
  };
  const int c0 = 209, r0 = 40;  // azimuth about 0, elevation about 26 degrees
  const Pose T_WS = Pose::FromXyzRpy({0.0, 0.0, 1.0}, 0.0, 0.0, 0.0);
  FrameLabels labels;
  std::vector<Point> pts;
  for (int k = 0; k <= 25; ++k) {
    pts.clear();
    for (int c = c0 - 3; c <= c0 + 3; ++c) {
      for (int r = r0 - 3; r <= r0 + 3; ++r) {
        if (c != c0 || r != r0) pts.push_back(point_at(c, r, 9.2));
      }
    }
    if (k == 25) pts.push_back(point_at(c0, r0, 12.0));
    EXPECT_TRUE(det.Detect(0.1 * k, T_WS, pts, labels).ok());
  }
  *test_fired = labels.test.back();
  return labels.point_out.back();
}

TEST(DetectorFreeSpace, AGapAmongReturnsIsNotFreeSpace) {
  ASSERT_EQ(DetectorOptions::Preset("mid360").free_max_filled_neighbours, 0);
  int fired_preset = -1, fired_all = -1;
  EXPECT_EQ(ProbeBehindAGap(0, &fired_preset), PointLabel::kStatic);
  EXPECT_EQ(fired_preset, 0);
  // What the check is for: with every empty pixel free, test 1 fires on the probe.
  EXPECT_EQ(ProbeBehindAGap(8, &fired_all), PointLabel::kDynamic);
  EXPECT_EQ(fired_all, 1);
}

// Tests 2 and 3: motion along the beam, against the sky

// A ball of radius 0.4 m on the ray of elevation 12 degrees from the sensor at (0, 0, 1), and
// nothing else (no ground either: it would only add static points far from the ball). range(t)
// is the distance of its center.
Scene BallOnARay(const std::function<double(double)>& range_at, double t_s) {
  const Eigen::Vector3d u(std::cos(12.0 * kDeg), 0.0, std::sin(12.0 * kDeg));
  Scene s;
  s.ground = false;
  s.objects.push_back(Sphere(1, Eigen::Vector3d(0.0, 0.0, 1.0) + range_at(t_s) * u, 0.4));
  return s;
}

// Runs the camera on the ball of BallOnARay with free space off (so test 1 has no background).
Counts RunRadial(const std::function<double(double)>& range_at, double from_s, int frames,
                 std::vector<Counts>* per_frame) {
  DetectorOptions o = DetectorOptions::Preset("depth_camera");
  o.free_space_range_m = 0.0;
  EXPECT_TRUE(o.Validate().ok());
  MovingPointDetector det(o);
  const Sensor sensor = Camera();
  std::mt19937 rng(31);
  FrameLabels labels;
  Counts total;
  for (int k = 0; k < frames; ++k) {
    const double t = k / 30.0;
    const PoseAt pose = StaticPose({0.0, 0.0, 1.0});
    const Frame f = Cast(BallOnARay(range_at, t), sensor, t, pose, &rng);
    EXPECT_TRUE(det.Detect(t, pose(t), f.points, labels).ok());
    Counts c;
    for (std::size_t i = 0; i < f.points.size(); ++i) {
      if (f.truth[i] == 1) Add(c, labels, i);
    }
    if (per_frame != nullptr) per_frame->push_back(c);
    if (t < from_s) continue;
    total.points += c.points;
    total.point_dyn += c.point_dyn;
    total.frame_dyn += c.frame_dyn;
    for (int j = 0; j < 4; ++j) total.test[j] += c.test[j];
  }
  return total;
}

TEST(DetectorTests23, RecedingBallAgainstTheSkyIsFoundByTest2) {
  // Still at 2.5 m for 0.5 s, then away at 4 m/s to 8.5 m.
  const auto range_at = [](double t) { return 2.5 + 4.0 * std::max(0.0, t - 0.5); };
  std::vector<Counts> per_frame;
  const Counts c = RunRadial(range_at, 1.0, 60, &per_frame);
  std::string trace;
  for (std::size_t k = 0; k < per_frame.size(); k += 3) {
    trace += "\n  frame " + std::to_string(k) + ": " + Describe(per_frame[k]);
  }
  SCOPED_TRACE("per frame:" + trace);
  SCOPED_TRACE(Report("after 0.5 s of motion: " + Describe(c)));
  ASSERT_GT(c.points, 1000);
  EXPECT_EQ(c.test[1], 0) << "no background: test 1 cannot fire";
  EXPECT_EQ(c.test[3], 0) << "a receding ball never approaches";
  EXPECT_GT(c.test[2], 0);
  EXPECT_GT(c.TestRate(2), 0.5);
  EXPECT_GT(c.FrameRate(), 0.8);
}

TEST(DetectorTests23, ApproachingBallAgainstTheSkyIsFoundByTest3) {
  // Still at 9 m for 0.5 s, then towards the sensor at 4 m/s to 3 m. Test 1 fires first (for
  // about 0.5 s): the ball's own earlier points, labelled static before it moved, are background
  // it now occludes; test 3 takes over once those have aged out of the 0.6 s ring and the chains
  // have their three links.
  const auto range_at = [](double t) { return 9.0 - 4.0 * std::max(0.0, t - 0.5); };
  std::vector<Counts> per_frame;
  const Counts c = RunRadial(range_at, 1.0, 60, &per_frame);
  std::string trace;
  for (std::size_t k = 0; k < per_frame.size(); k += 3) {
    trace += "\n  frame " + std::to_string(k) + ": " + Describe(per_frame[k]);
  }
  SCOPED_TRACE("per frame:" + trace);
  SCOPED_TRACE(Report("after 0.5 s of motion: " + Describe(c)));
  ASSERT_GT(c.points, 1000);
  EXPECT_EQ(c.test[2], 0) << "an approaching ball never recedes";
  EXPECT_GT(c.test[3], 0);
  EXPECT_GT(c.TestRate(3), 0.5);
  EXPECT_GT(c.FrameRate(), 0.8);
}

// ---------------------------------------------------------------------------------------------
// Frame-out: the ground under a walker

TEST(DetectorFrameOut, GroundUnderAWalkerStaysStatic) {
  if (kSlowBuild) GTEST_SKIP() << kOptimizedOnly;
  // A person-sized cylinder (radius 0.25 m, 1.7 m) walks across at 1.5 m/s 4 m ahead of a static
  // camera 1.2 m high, in front of a wall 7 m ahead; it enters the view at t = 0.8 s.
  Scene scene;
  scene.objects.push_back(Box(1, {7.25, 0.0, 1.5}, {0.25, 8.0, 1.5}));
  scene.objects.push_back(Cylinder(2, {4.0, -4.05 - 1.5 * 0.8, 0.0}, 0.25, 1.7, {0.0, 1.5, 0.0}));
  const Sensor sensor = Camera();
  MovingPointDetector det(DetectorOptions::Preset("depth_camera"));
  Counts walker;
  Counts near_foot;  // ground within 0.5 m of the walker's surface
  Counts other;
  RunSequence(det, scene, sensor, 30.0, 57, StaticPose({0.0, 0.0, 1.2}), 41,
              [&](int, double t, const Frame& f, const FrameLabels& labels) {
                if (t < 1.5) return;
                const Eigen::Vector3d foot = scene.Object(2).At(t);
                for (std::size_t i = 0; i < f.points.size(); ++i) {
                  if (f.truth[i] == 2) {
                    Add(walker, labels, i);
                    continue;
                  }
                  const Point& p = f.points[i];
                  const Eigen::Vector2d p_W(p.x, p.y);  // static camera at the origin, no rotation
                  if (f.truth[i] == kGround && (p_W - foot.head<2>()).norm() < 0.25 + 0.5) {
                    Add(near_foot, labels, i);
                  } else {
                    Add(other, labels, i);
                  }
                }
              });
  SCOPED_TRACE(
      Report("walker: " + Describe(walker) + "; near foot: " + Describe(near_foot) + "; other: " + Describe(other)));
  ASSERT_GT(walker.points, 3000);
  ASSERT_GT(near_foot.points, 1000);
  EXPECT_GT(walker.FrameRate(), 0.7);
  EXPECT_LT(near_foot.FrameRate(), 0.01);
  EXPECT_LT(other.FrameRate(), 2e-3);
}

// ---------------------------------------------------------------------------------------------
// The +-pi azimuth seam

TEST(DetectorSeam, BallCrossingAzimuthPiIsFoundLikeOneCrossingAzimuthZero) {
  // Two balls 4 m from a static LiDAR, one ahead (x > 0) and one behind (x < 0), both crossing
  // y = 0 at t = 1.1 s at 3 m/s in front of the room's walls; mid360-like, 10 Hz.
  Scene scene = StaticRoomAround();
  scene.objects.resize(4);  // the walls only
  scene.objects.push_back(Sphere(10, {4.0, 3.3, 1.0}, 0.4, {0.0, -3.0, 0.0}));
  scene.objects.push_back(Sphere(11, {-4.0, 3.3, 1.0}, 0.4, {0.0, -3.0, 0.0}));
  const Sensor sensor = Lidar();
  MovingPointDetector det(LidarOptions());
  Counts ahead;
  Counts behind;
  Counts behind_seam;  // points of the ball behind within 5 degrees of azimuth +-pi
  Counts walls;
  RunSequence(det, scene, sensor, 10.0, 16, StaticPose({0.0, 0.0, 1.0}), 51,
              [&](int, double t, const Frame& f, const FrameLabels& labels) {
                if (t < 1.0) return;
                for (std::size_t i = 0; i < f.points.size(); ++i) {
                  if (f.truth[i] == 10) {
                    Add(ahead, labels, i);
                  } else if (f.truth[i] == 11) {
                    Add(behind, labels, i);
                    if (std::fabs(Azimuth(f.points[i])) > 175.0 * kDeg) Add(behind_seam, labels, i);
                  } else {
                    Add(walls, labels, i);
                  }
                }
              });
  SCOPED_TRACE(Report("ahead: " + Describe(ahead) + "; behind: " + Describe(behind) +
                      "; behind at the seam: " + Describe(behind_seam) + "; walls: " + Describe(walls)));
  ASSERT_GT(behind_seam.points, 100);
  EXPECT_GT(ahead.FrameRate(), 0.8);
  EXPECT_GT(behind.FrameRate(), 0.8);
  EXPECT_GT(behind_seam.FrameRate(), 0.8);
  EXPECT_NEAR(ahead.FrameRate(), behind.FrameRate(), 0.05);
  EXPECT_NEAR(ahead.PointRate(), behind.PointRate(), 0.05);
  EXPECT_LT(walls.FrameRate(), 2e-3);
}

// A ball moving radially towards and away from a static LiDAR in the walled room, along
// azimuth az of the sensor; counts over t >= 1 s. The scene is symmetric under quarter turns,
// and so are the sensor's rays (0.75 degree columns), the depth images' 420 columns, and the
// sensor's timing (no sweep: every point at the frame's stamp) and noise (none): the ball at
// az = pi, its points on both sides of the seam, then meets every pixel and range that it meets
// at az = 0, turned by 210 columns. (Its points come first and last in the frame there, which
// changes no label either: DetectorOrder below.)
Counts RadialBall(double az, Counts& rest) {
  const Eigen::Vector3d u(std::cos(az), std::sin(az), 0.0);
  Scene scene = StaticRoomAround();
  scene.objects.resize(4);  // the walls only
  // 1-5 m from the sensor.
  scene.objects.push_back(Swinging(Sphere(20, Eigen::Vector3d(0.0, 0.0, 1.0) + 3.0 * u, 0.4), -2.0 * u, 2.0));
  DetectorOptions o = LidarOptions();
  o.hor_res_rad = 2.0 * std::numbers::pi / 420.0;
  // The frame-out's RANSAC samples in the order of the world's voxels, which a turn of the scene
  // changes; held under the events, its plane does not (the mid360 preset lets it be any plane).
  o.ground_under_events = true;
  MovingPointDetector det(o);
  Sensor sensor = Lidar();
  sensor.sweep_s = 0.0;
  sensor.noise_a_m = 0.0;
  Counts c;
  RunSequence(det, scene, sensor, 10.0, 30, StaticPose({0.0, 0.0, 1.0}), 41,
              [&](int, double t, const Frame& f, const FrameLabels& labels) {
                if (t < 1.0) return;
                for (std::size_t i = 0; i < f.points.size(); ++i) {
                  Add(f.truth[i] == 20 ? c : rest, labels, i);
                }
              });
  return c;
}

TEST(DetectorSeam, ABallMovingAlongAzimuthPiIsLabelledAsAlongAzimuthZero) {
  // Every test's windows wrap at the seam: a ball there must get the labels it gets anywhere
  // else, test by test (tests 2-4 fire on it too, as it moves along the beam). A fault confined
  // to the two seam columns could hide within the tolerance; a wrong wrap cost 13 %.
  Counts rest_ahead, rest_behind, rest_side;
  const Counts ahead = RadialBall(0.0, rest_ahead);
  const Counts behind = RadialBall(std::numbers::pi, rest_behind);
  const Counts side = RadialBall(0.5 * std::numbers::pi, rest_side);
  SCOPED_TRACE(Report("ahead: ball " + Describe(ahead) + " | behind: ball " + Describe(behind) + " | side: ball " +
                      Describe(side) + " | rest behind " + Describe(rest_behind)));
  ASSERT_GT(ahead.points, 5000);
  EXPECT_GT(ahead.FrameRate(), 0.5);
  for (int k = 2; k <= 4; ++k) EXPECT_GT(ahead.test[k], 100) << "test " << k;
  // Equal up to rounding: the rays' directions are computed per angle, and a pixel's list is in
  // the order of its points' ranges, which rounding can swap where two are nearly equal. Within
  // 1 % of the points (a wrong wrap cost 13 % of the ball's point-out labels).
  const double tol = 0.01 * static_cast<double>(ahead.points);
  for (const Counts* c : {&behind, &side}) {
    EXPECT_EQ(c->points, ahead.points);
    EXPECT_NEAR(c->point_dyn, ahead.point_dyn, tol);
    EXPECT_NEAR(c->frame_dyn, ahead.frame_dyn, tol);
    for (int k = 1; k <= 4; ++k) EXPECT_NEAR(c->test[k], ahead.test[k], tol) << "test " << k;
  }
  EXPECT_LT(rest_behind.FrameRate(), 2e-3);
}

// ---------------------------------------------------------------------------------------------
// Bad input

// A ball crossing in front of a wall (as in DetectorTest1) seen by a coarse camera: the
// reference sequence of the input tests.
Scene CrossingBall() {
  Scene scene;
  scene.objects.push_back(Box(1, {7.25, 0.0, 1.5}, {0.25, 8.0, 1.5}));
  scene.objects.push_back(Sphere(2, {4.0, -3.8 - 3.0 * 0.5, 1.0}, 0.4, {0.0, 3.0, 0.0}));
  return scene;
}

struct Recorded {
  std::vector<Frame> frames;
  std::vector<FrameLabels> labels;
  DetectorStats stats;
};

constexpr int kReferenceFrames = 36;

// The crossing ball at 30 Hz seen by the 60-column camera: frames and the labels of an
// undisturbed detector (recorded once, shared by the input tests).
const Recorded& CrossingBallReference() {
  static const Recorded r = [] {
    Recorded rec;
    MovingPointDetector det(DetectorOptions::Preset("depth_camera"));
    RunSequence(det, CrossingBall(), Camera(60), 30.0, kReferenceFrames, StaticPose({0.0, 0.0, 1.0}), 61,
                [&](int, double, const Frame& f, const FrameLabels& labels) {
                  rec.frames.push_back(f);
                  rec.labels.push_back(labels);
                });
    rec.stats = det.stats();
    return rec;
  }();
  return r;
}

void ExpectSameLabels(const FrameLabels& a, const FrameLabels& b) {
  ASSERT_EQ(a.point_out.size(), b.point_out.size());
  ASSERT_EQ(a.frame_out.size(), b.frame_out.size());
  ASSERT_EQ(a.test.size(), b.test.size());
  EXPECT_TRUE(a.point_out == b.point_out);
  EXPECT_TRUE(a.frame_out == b.frame_out);
  EXPECT_TRUE(a.test == b.test);
}

long Dynamic(const FrameLabels& labels) {
  return static_cast<long>(std::count(labels.frame_out.begin(), labels.frame_out.end(), PointLabel::kDynamic));
}

// Labels that a refused call must clear.
FrameLabels Junk() {
  FrameLabels l;
  l.point_out.assign(3, PointLabel::kDynamic);
  l.frame_out.assign(3, PointLabel::kDynamic);
  l.test.assign(3, 1);
  return l;
}

void ExpectRefused(const Status& s, const FrameLabels& labels, const char* word) {
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.message().find(word), std::string::npos) << s.message();
  EXPECT_TRUE(labels.point_out.empty());
  EXPECT_TRUE(labels.frame_out.empty());
  EXPECT_TRUE(labels.test.empty());
}

// free_votes1 changes only votes against free space: where every ray of the camera hits a
// surface (the ball of DetectorTest1 crossing before the wall, under a ceiling; the camera
// flying at the wall at 1.5 m/s, so the images vote differently), the labels with one
// free-space vote are those with occluded_map_thr1's, frame by frame.
TEST(DetectorFreeSpace, OneVoteAgainstFreeSpaceLeavesAWorldOfSurfacesAsItWas) {
  if (kSlowBuild) GTEST_SKIP() << kOptimizedOnly;
  Scene scene;
  scene.objects.push_back(Box(1, {7.25, 0.0, 1.5}, {0.25, 8.0, 1.5}));
  scene.objects.push_back(Box(3, {3.5, 0.0, 3.1}, {4.0, 8.0, 0.1}));  // the ceiling
  scene.objects.push_back(Sphere(2, {4.0, -4.2 - 3.0 * 0.8, 1.0}, 0.4, {0.0, 3.0, 0.0}));
  DetectorOptions one = DetectorOptions::Preset("depth_camera");
  one.free_votes1 = 1;
  MovingPointDetector a(DetectorOptions::Preset("depth_camera"));
  MovingPointDetector b(one);
  // The camera's full resolution: coarser rays leave depth-image pixels between them empty,
  // and an empty pixel in view is free space.
  const Sensor sensor = Camera();
  const PoseAt pose_at = [](double t) { return Pose::FromXyzRpy({1.5 * t, 0.0, 1.0}, 0.0, 0.0, 0.0); };
  std::mt19937 rng(43);
  FrameLabels la, lb;
  long found = 0;
  for (int k = 0; k < 60; ++k) {
    const double t = k / 30.0;
    const Frame f = Cast(scene, sensor, t, pose_at, &rng);
    ASSERT_EQ(f.points.size(), sensor.dirs_S.size()) << "a ray found no surface";
    ASSERT_TRUE(a.Detect(t, pose_at(t), f.points, la).ok());
    ASSERT_TRUE(b.Detect(t, pose_at(t), f.points, lb).ok());
    SCOPED_TRACE("frame " + std::to_string(k));
    ExpectSameLabels(la, lb);
    found += Dynamic(la);
  }
  EXPECT_GT(found, 500);  // the ball was found: the comparison is not between two empty sets
}

TEST(DetectorOrder, TheTestsDoNotDependOnTheOrderOfThePoints) {
  // The tests visit a frame's points in pixel-block order when they come in no spatial order
  // (a scanning LiDAR) and in their own order when they mostly do (a camera's raster). The
  // reference camera frames, fed in raster order (their own order is kept) and shuffled (they
  // are sorted), must get the same test labels point for point: both visits, and the way back
  // from each to the input's indices, agree.
  const Recorded& ref = CrossingBallReference();
  MovingPointDetector det(DetectorOptions::Preset("depth_camera"));
  const Pose T_WS = Pose::FromXyzRpy({0.0, 0.0, 1.0}, 0.0, 0.0, 0.0);
  std::mt19937 rng(7);
  long fired = 0;
  FrameLabels labels;
  for (int k = 0; k < kReferenceFrames; ++k) {
    SCOPED_TRACE("frame " + std::to_string(k));
    const std::vector<Point>& points = ref.frames[static_cast<std::size_t>(k)].points;
    std::vector<std::size_t> perm(points.size());
    std::iota(perm.begin(), perm.end(), std::size_t{0});
    std::shuffle(perm.begin(), perm.end(), rng);
    std::vector<Point> shuffled(points.size());
    for (std::size_t i = 0; i < perm.size(); ++i) shuffled[i] = points[perm[i]];
    ASSERT_TRUE(det.Detect(k / 30.0, T_WS, shuffled, labels).ok());
    const FrameLabels& want = ref.labels[static_cast<std::size_t>(k)];
    ASSERT_EQ(labels.point_out.size(), points.size());
    long mismatches = 0;
    for (std::size_t i = 0; i < perm.size(); ++i) {
      mismatches += labels.point_out[i] != want.point_out[perm[i]] || labels.test[i] != want.test[perm[i]];
      fired += labels.test[i] != 0;
    }
    EXPECT_EQ(mismatches, 0);
  }
  EXPECT_GT(fired, 200);  // the ball was found: the comparison is not between two empty sets
}

// The closed depth images answer test 1, the static-consistency checks and test 4's static
// check from arrays packed when they close (packed_images, the default); the per-pixel lists
// answer the same questions. Both must give the same labels, frame by frame, with a moving and
// turning sensor (every image's pose differs) and moving objects. `shuffle`: each frame's points
// in a random order (the same for both), as a scanning LiDAR gives them, so that the tests visit
// them in pixel-block order and the frame's record keeps their input order. Returns the points
// each test fired on with the packed images.
std::array<long, 5> ExpectPackedLikeLists(const DetectorOptions& o, const Scene& scene, const Sensor& sensor,
                                          double rate_hz, int frames, const PoseAt& pose_at, bool shuffle) {
  DetectorOptions lists = o;
  lists.packed_images = false;
  MovingPointDetector packed(o);
  MovingPointDetector unpacked(lists);
  std::mt19937 rng(5);
  FrameLabels la, lb;
  std::array<long, 5> fired{};
  for (int k = 0; k < frames; ++k) {
    const double t = k / rate_hz;
    Frame f = Cast(scene, sensor, t, pose_at, &rng);
    if (shuffle) std::shuffle(f.points.begin(), f.points.end(), rng);
    EXPECT_TRUE(packed.Detect(t, pose_at(t), f.points, la).ok());
    EXPECT_TRUE(unpacked.Detect(t, pose_at(t), f.points, lb).ok());
    SCOPED_TRACE("frame " + std::to_string(k));
    ExpectSameLabels(la, lb);
    for (const std::uint8_t test : la.test) ++fired[test];
  }
  EXPECT_GT(packed.MemoryBytes(), unpacked.MemoryBytes()) << "the packed detector packed nothing";
  return fired;
}

TEST(DetectorPacked, PackedImagesLabelAsTheListsDoWithTheCameraPreset) {
  // The camera preset's persistence: beyond the 3x3 pixels only persistent static points count.
  Scene scene = CrossingBall();
  scene.objects.push_back(Sphere(3, {5.0, 2.0, 1.5}, 0.3, {-0.5, -1.0, 0.0}));
  const PoseAt pose_at = [](double t) {
    return Pose::FromXyzRpy({0.8 * t, 0.0, 1.0}, 0.0, 0.0, 0.25 * std::sin(2.0 * t));
  };
  const std::array<long, 5> fired =
      ExpectPackedLikeLists(DetectorOptions::Preset("depth_camera"), scene, Camera(80), 30.0, 45, pose_at, false);
  EXPECT_GT(fired[1], 200) << "test 1 fired: the comparison is not between two empty sets";
  EXPECT_GT(fired[4], 0) << "test 4 fired";
}

TEST(DetectorPacked, PackedImagesLabelAsTheListsDoWithTheMid360PresetAcrossTheSeam) {
  // The LiDAR preset's free space (empty pixels in view) and full circle: a ball crosses azimuth
  // pi behind the sensor while another passes a trunk ahead.
  Scene scene;
  scene.objects.push_back(Box(1, {15.25, 0.0, 1.5}, {0.25, 15.0, 1.5}));
  scene.objects.push_back(Cylinder(3, {5.0, 0.0, 0.0}, 0.15, 3.0));
  scene.objects.push_back(Sphere(2, {4.6, -3.0, 1.0}, 0.3, {0.0, 1.5, 0.0}));
  scene.objects.push_back(Sphere(4, {-6.0, -2.0, 1.2}, 0.4, {0.0, 2.0, 0.0}));
  const PoseAt pose_at = [](double t) { return Pose::FromXyzRpy({0.5 * t, 0.3 * t, 1.0}, 0.0, 0.0, 0.3 * t); };
  const std::array<long, 5> fired = ExpectPackedLikeLists(LidarOptions(), scene, Lidar(1.0), 10.0, 30, pose_at, true);
  EXPECT_GT(fired[1], 50) << "test 1 fired: the comparison is not between two empty sets";
}

// The labels do not depend on the order a frame's points come in: one detector gets each frame
// as cast, another the same points in a random order, and its labels, put back in the cast
// order, must be the first's. Returns the points each test fired on and the frame-out's.
std::array<long, 6> ExpectOrderFree(const DetectorOptions& o, const Scene& scene, const Sensor& sensor, double rate_hz,
                                    int frames, const PoseAt& pose_at) {
  MovingPointDetector cast(o);
  MovingPointDetector shuffled(o);
  std::mt19937 rng(9);
  FrameLabels la, lb, back;
  std::array<long, 6> fired{};
  for (int k = 0; k < frames; ++k) {
    const double t = k / rate_hz;
    const Frame f = Cast(scene, sensor, t, pose_at, &rng);
    std::vector<std::size_t> order(f.points.size());
    std::iota(order.begin(), order.end(), std::size_t{0});
    std::shuffle(order.begin(), order.end(), rng);
    std::vector<Point> points(f.points.size());
    for (std::size_t j = 0; j < order.size(); ++j) points[j] = f.points[order[j]];
    EXPECT_TRUE(cast.Detect(t, pose_at(t), f.points, la).ok());
    EXPECT_TRUE(shuffled.Detect(t, pose_at(t), points, lb).ok());
    back = lb;
    for (std::size_t j = 0; j < order.size(); ++j) {
      back.point_out[order[j]] = lb.point_out[j];
      back.frame_out[order[j]] = lb.frame_out[j];
      back.test[order[j]] = lb.test[j];
    }
    SCOPED_TRACE("frame " + std::to_string(k));
    ExpectSameLabels(la, back);
    for (const std::uint8_t test : la.test) ++fired[test];
    fired[5] += Dynamic(la);
  }
  return fired;
}

TEST(DetectorOrder, LabelsDoNotDependOnThePointOrderWithTheMid360Preset) {
  // A walker and a ball on the ground, a trunk, a wall: the frame-out fits the ground under them
  // (its RANSAC samples the points by index) and fills their boxes.
  Scene scene;
  scene.objects.push_back(Box(1, {12.25, 0.0, 1.5}, {0.25, 12.0, 1.5}));
  scene.objects.push_back(Cylinder(3, {5.0, 1.0, 0.0}, 0.15, 3.0));
  scene.objects.push_back(Cylinder(2, {4.0, -3.0, 0.0}, 0.25, 1.7, {0.0, 1.5, 0.0}));
  scene.objects.push_back(Sphere(4, {-5.0, -2.0, 0.4}, 0.4, {0.5, 2.0, 0.0}));
  const PoseAt pose_at = [](double t) { return Pose::FromXyzRpy({0.5 * t, 0.3 * t, 1.0}, 0.0, 0.0, 0.3 * t); };
  // 0.5 degree rays: 3-4 points of a frame in a pixel, whose order the image's list keeps.
  const std::array<long, 6> fired = ExpectOrderFree(LidarOptions(), scene, Lidar(0.5), 10.0, 30, pose_at);
  EXPECT_GT(fired[1], 50) << "test 1 fired: the comparison is not between two empty sets";
  EXPECT_GT(fired[5], 500) << "the frame-out found the objects";
}

TEST(DetectorOrder, LabelsDoNotDependOnThePointOrderWithTheCameraPreset) {
  Scene scene = CrossingBall();
  scene.objects.push_back(Cylinder(3, {5.0, 2.0, 0.0}, 0.25, 1.7, {-0.5, -1.0, 0.0}));
  const PoseAt pose_at = [](double t) {
    return Pose::FromXyzRpy({0.8 * t, 0.0, 1.0}, 0.0, 0.0, 0.25 * std::sin(2.0 * t));
  };
  // The camera preset's persistence: a point inherits its surface's first-seen time from a
  // static point of its pixel's list. The full camera: 4 points of a frame in a pixel, 12 of an
  // image, as many as the preset keeps (max_pixel_points).
  const std::array<long, 6> fired =
      ExpectOrderFree(DetectorOptions::Preset("depth_camera"), scene, Camera(), 30.0, 45, pose_at);
  EXPECT_GT(fired[1], 200) << "test 1 fired: the comparison is not between two empty sets";
  EXPECT_GT(fired[5], 500) << "the frame-out found the objects";
}

TEST(DetectorInput, RefusedStampsAndPosesLeaveTheStateUnchanged) {
  // Every fifth frame is preceded by a repeated stamp, a stamp going backwards, non-finite
  // stamps, non-finite poses, a pose beyond 1e5 m and one whose quaternion is not of unit
  // norm, all at the next frame's stamp where possible: each is refused, and the labels of the
  // valid frames equal those of a detector that never saw the bad calls.
  const int frames = kReferenceFrames;
  const Recorded& ref = CrossingBallReference();
  ASSERT_EQ(ref.frames.size(), static_cast<std::size_t>(frames));
  MovingPointDetector det(DetectorOptions::Preset("depth_camera"));
  const Pose T_WS = Pose::FromXyzRpy({0.0, 0.0, 1.0}, 0.0, 0.0, 0.0);
  long dynamic = 0;
  for (int k = 0; k < frames; ++k) {
    SCOPED_TRACE("frame " + std::to_string(k));
    const double t = k / 30.0;
    const std::vector<Point>& points = ref.frames[static_cast<std::size_t>(k)].points;
    if (k > 0 && k % 5 == 0) {
      const double t_prev = (k - 1) / 30.0;
      const std::uint64_t frames_before = det.stats().frames;
      FrameLabels bad = Junk();
      ExpectRefused(det.Detect(t_prev, T_WS, points, bad), bad, "stamp");
      bad = Junk();
      ExpectRefused(det.Detect(t_prev - 0.05, T_WS, points, bad), bad, "stamp");
      bad = Junk();
      ExpectRefused(det.Detect(-1e9, T_WS, points, bad), bad, "stamp");
      bad = Junk();
      ExpectRefused(det.Detect(kNan, T_WS, points, bad), bad, "stamp");
      bad = Junk();
      ExpectRefused(det.Detect(kInf, T_WS, points, bad), bad, "stamp");
      Pose nan_p = T_WS;
      nan_p.p.x() = kNan;
      bad = Junk();
      ExpectRefused(det.Detect(t, nan_p, points, bad), bad, "pose");
      Pose inf_q = T_WS;
      inf_q.q.w() = kInf;
      bad = Junk();
      ExpectRefused(det.Detect(t, inf_q, points, bad), bad, "pose");
      Pose far = T_WS;
      far.p.y() = 2e5;
      bad = Junk();
      ExpectRefused(det.Detect(t, far, points, bad), bad, "pose");
      Pose scaled = T_WS;  // finite, but its quaternion is no rotation
      scaled.q.coeffs() *= 1.01;
      bad = Junk();
      ExpectRefused(det.Detect(t, scaled, points, bad), bad, "quaternion");
      EXPECT_EQ(det.stats().frames, frames_before);
    }
    FrameLabels labels;
    ASSERT_TRUE(det.Detect(t, T_WS, points, labels).ok());
    ExpectSameLabels(labels, ref.labels[static_cast<std::size_t>(k)]);
    dynamic += Dynamic(labels);
  }
  EXPECT_GT(dynamic, 300) << "the ball is detected, so the comparison means something";
  EXPECT_EQ(det.stats().frames, static_cast<std::uint64_t>(frames));
}

TEST(DetectorInput, NonFinitePointsAreStaticCountedAndKeepTheLabelsAligned) {
  // Points with a NaN or infinite coordinate or time offset are interleaved into every frame:
  // they are labelled static (test 0), counted, and the other points keep exactly the labels of
  // the clean sequence.
  const int frames = kReferenceFrames;
  const Recorded& ref = CrossingBallReference();
  ASSERT_EQ(ref.frames.size(), static_cast<std::size_t>(frames));
  MovingPointDetector det(DetectorOptions::Preset("depth_camera"));
  const Pose T_WS = Pose::FromXyzRpy({0.0, 0.0, 1.0}, 0.0, 0.0, 0.0);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const float inf = std::numeric_limits<float>::infinity();
  const std::vector<Point> junk = {{nan, 0.0F, 0.0F, 0.0F}, {1.0F, inf, 0.0F, 0.0F}, {1.0F, 0.0F, -inf, 0.0F},
                                   {2.0F, 0.5F, 0.1F, nan}, {2.0F, 0.5F, 0.1F, inf}, {nan, nan, nan, nan}};
  std::uint64_t junk_count = 0;
  std::uint64_t points_count = 0;
  long dynamic = 0;
  for (int k = 0; k < frames; ++k) {
    SCOPED_TRACE("frame " + std::to_string(k));
    const Frame& clean = ref.frames[static_cast<std::size_t>(k)];
    std::vector<Point> points;
    std::vector<int> source;  // index into the clean frame, -1 for junk
    for (std::size_t i = 0; i < clean.points.size(); ++i) {
      if (i % 97 == static_cast<std::size_t>(k) % 97) {
        points.push_back(junk[(i / 97) % junk.size()]);
        source.push_back(-1);
        ++junk_count;
      }
      points.push_back(clean.points[i]);
      source.push_back(static_cast<int>(i));
    }
    points.push_back(junk[static_cast<std::size_t>(k) % junk.size()]);  // and one at the end
    source.push_back(-1);
    ++junk_count;
    points_count += points.size();
    FrameLabels labels;
    ASSERT_TRUE(det.Detect(k / 30.0, T_WS, points, labels).ok());
    ASSERT_EQ(labels.point_out.size(), points.size());
    ASSERT_EQ(labels.frame_out.size(), points.size());
    ASSERT_EQ(labels.test.size(), points.size());
    const FrameLabels& want = ref.labels[static_cast<std::size_t>(k)];
    long mismatches = 0;
    for (std::size_t i = 0; i < points.size(); ++i) {
      if (source[i] < 0) {
        EXPECT_EQ(labels.point_out[i], PointLabel::kStatic);
        EXPECT_EQ(labels.frame_out[i], PointLabel::kStatic);
        EXPECT_EQ(labels.test[i], 0);
        continue;
      }
      const auto j = static_cast<std::size_t>(source[i]);
      mismatches += (labels.point_out[i] != want.point_out[j] || labels.frame_out[i] != want.frame_out[j] ||
                     labels.test[i] != want.test[j])
                        ? 1
                        : 0;
    }
    EXPECT_EQ(mismatches, 0);
    dynamic += Dynamic(labels);
  }
  EXPECT_GT(dynamic, 300);
  EXPECT_EQ(det.stats().skipped_points, junk_count);
  EXPECT_EQ(det.stats().points, points_count);
  EXPECT_EQ(det.stats().out_of_range, ref.stats.out_of_range);  // noise beyond max_range_m
}

TEST(DetectorInput, EmptyFramesGiveEmptyLabelsAndAreCounted) {
  MovingPointDetector det(DetectorOptions::Preset("depth_camera"));
  const Pose T_WS = Pose::FromXyzRpy({0.0, 0.0, 1.0}, 0.0, 0.0, 0.0);
  FrameLabels labels = Junk();
  ASSERT_TRUE(det.Detect(0.0, T_WS, {}, labels).ok()) << "an empty first frame";
  EXPECT_TRUE(labels.point_out.empty());
  EXPECT_TRUE(labels.frame_out.empty());
  EXPECT_TRUE(labels.test.empty());
  EXPECT_EQ(det.stats().empty_frames, 1u);
  EXPECT_EQ(det.stats().frames, 1u);
  // Empty frames within a sequence: the detector carries on and still finds the ball.
  const Scene scene = CrossingBall();
  const Sensor sensor = Camera(60);
  std::mt19937 rng(71);
  long dynamic_after = 0;
  int empties = 1;
  for (int k = 1; k < 40; ++k) {
    const double t = k / 30.0;
    labels = Junk();
    if (k % 7 == 0) {
      ASSERT_TRUE(det.Detect(t, T_WS, {}, labels).ok());
      EXPECT_TRUE(labels.point_out.empty());
      EXPECT_TRUE(labels.frame_out.empty());
      EXPECT_TRUE(labels.test.empty());
      ++empties;
      continue;
    }
    const Frame f = Cast(scene, sensor, t, StaticPose(T_WS.p), &rng);
    ASSERT_TRUE(det.Detect(t, T_WS, f.points, labels).ok());
    ASSERT_EQ(labels.frame_out.size(), f.points.size());
    if (k >= 30) dynamic_after += Dynamic(labels);
  }
  EXPECT_EQ(det.stats().empty_frames, static_cast<std::uint64_t>(empties));
  EXPECT_EQ(det.stats().frames, 40u);
  EXPECT_GT(dynamic_after, 150);
}

TEST(DetectorInput, PointsOutsideTheRangeAreStaticAndCounted) {
  // Points nearer than min_range_m (a propeller guard that moves in every frame) and farther
  // than max_range_m are appended to every frame: static, counted in out_of_range, and the other
  // points keep the labels of the clean sequence.
  const int frames = kReferenceFrames;
  const Recorded& ref = CrossingBallReference();
  ASSERT_EQ(ref.frames.size(), static_cast<std::size_t>(frames));
  const DetectorOptions o = DetectorOptions::Preset("depth_camera");
  MovingPointDetector det(o);
  const Pose T_WS = Pose::FromXyzRpy({0.0, 0.0, 1.0}, 0.0, 0.0, 0.0);
  std::mt19937 rng(81);
  std::uniform_real_distribution<float> u(-1.0F, 1.0F);
  std::uint64_t outside = 0;
  for (int k = 0; k < frames; ++k) {
    SCOPED_TRACE("frame " + std::to_string(k));
    const Frame& clean = ref.frames[static_cast<std::size_t>(k)];
    std::vector<Point> points = clean.points;
    for (int j = 0; j < 200; ++j) {
      // Within min_range_m: a cloud jumping about in front of the lens.
      Eigen::Vector3f p(0.5F + 0.5F * u(rng), 0.3F * u(rng), 0.3F * u(rng));
      p *= 0.95F * static_cast<float>(o.min_range_m) / std::max(p.norm(), 1e-3F);
      points.push_back({p.x(), p.y(), p.z(), 0.0F});
    }
    for (int j = 0; j < 50; ++j) {
      const float far = static_cast<float>(o.max_range_m) * (1.05F + 0.5F * (u(rng) + 1.0F));
      points.push_back({far, 0.2F * far * u(rng), 0.1F * far * u(rng), 0.0F});
    }
    outside += 250;
    FrameLabels labels;
    ASSERT_TRUE(det.Detect(k / 30.0, T_WS, points, labels).ok());
    ASSERT_EQ(labels.frame_out.size(), points.size());
    const FrameLabels& want = ref.labels[static_cast<std::size_t>(k)];
    const std::size_t n = clean.points.size();
    EXPECT_TRUE(std::equal(want.point_out.begin(), want.point_out.end(), labels.point_out.begin()));
    EXPECT_TRUE(std::equal(want.frame_out.begin(), want.frame_out.end(), labels.frame_out.begin()));
    EXPECT_TRUE(std::equal(want.test.begin(), want.test.end(), labels.test.begin()));
    for (std::size_t i = n; i < points.size(); ++i) {
      EXPECT_EQ(labels.point_out[i], PointLabel::kStatic);
      EXPECT_EQ(labels.frame_out[i], PointLabel::kStatic);
      EXPECT_EQ(labels.test[i], 0);
    }
  }
  EXPECT_EQ(det.stats().out_of_range, outside + ref.stats.out_of_range);
  EXPECT_EQ(det.stats().skipped_points, 0u);
}

// ---------------------------------------------------------------------------------------------
// Memory and determinism

// Four balls and a walker moving back and forth in a walled yard: many event points and
// clusters in every frame.
Scene BusyYard() {
  Scene s;
  s.objects.push_back(Box(1, {8.25, 0.0, 1.5}, {0.25, 8.0, 1.5}));
  s.objects.push_back(Box(2, {4.0, 4.25, 1.5}, {4.0, 0.25, 1.5}));
  s.objects.push_back(Box(3, {4.0, -4.25, 1.5}, {4.0, 0.25, 1.5}));
  for (int k = 0; k < 4; ++k) {
    Primitive b = Sphere(10 + k, {2.5 + 0.8 * k, -1.5 + 0.6 * k, 0.6 + 0.25 * k}, 0.3);
    b.amp_W = Eigen::Vector3d(0.4 * (k % 2), 1.5 + 0.2 * k, 0.2);
    b.omega_rad_s = 1.5 + 0.4 * k;
    s.objects.push_back(b);
  }
  for (int k = 0; k < 1; ++k) {
    Primitive w = Cylinder(20 + k, {3.5 + 2.0 * k, 0.0, 0.0}, 0.25, 1.7);
    w.amp_W = Eigen::Vector3d(0.3, 2.0, 0.0);
    w.omega_rad_s = 0.9 + 0.5 * k;
    s.objects.push_back(w);
  }
  return s;
}

TEST(DetectorMemory, BoundedByTheConfigurationAndNotGrowing) {
  const DetectorOptions o = DetectorOptions::Preset("depth_camera");
  MovingPointDetector det(o);
  const Scene scene = BusyYard();
  const Sensor sensor = Camera(40);
  const double rate_hz = 30.0;
  const std::size_t pixels = static_cast<std::size_t>(o.ImageWidth()) * static_cast<std::size_t>(o.ImageHeight());
  // Per image, at construction: its 24-byte cells and 32-byte points; once it has closed, the
  // arrays it packs (a 12-byte background and two range starts per pixel, up to two ranges per
  // point); and one free-space flag per pixel of packing scratch.
  const auto n_images = static_cast<std::size_t>(o.max_depth_images);
  const auto capacity = static_cast<std::size_t>(o.max_points_per_image);
  const std::size_t images = n_images * (pixels * 24 + capacity * 32);
  const std::size_t packed = n_images * (pixels * (12 + 2 * 4) + capacity * 2 * 4) + pixels;
  // Slack: the frames waiting for the buffer delay plus two recycled ones, at a generous 256
  // bytes per point (the detector's own records are 28 bytes), and 256 KiB of fixed overhead.
  const std::size_t buffered = static_cast<std::size_t>(std::ceil(o.buffer_delay_s * rate_hz)) + 3;
  const std::size_t n_max = sensor.dirs_S.size();
  const std::size_t bound = images + packed + buffered * n_max * 256 + 256 * 1024;
  const std::size_t at_start = det.MemoryBytes();
  std::size_t at_100 = 0;
  std::size_t peak = 0;
  long dynamic = 0;
  RunSequence(det, scene, sensor, rate_hz, 200, StaticPose({0.0, 0.0, 1.0}), 91,
              [&](int k, double, const Frame&, const FrameLabels& labels) {
                peak = std::max(peak, det.MemoryBytes());
                if (k == 99) at_100 = det.MemoryBytes();
                dynamic += Dynamic(labels);
              });
  const std::size_t at_200 = det.MemoryBytes();
  SCOPED_TRACE(Report("memory at start " + std::to_string(at_start) + " B, frame 100 " + std::to_string(at_100) +
                      " B, frame 200 " + std::to_string(at_200) + " B, peak " + std::to_string(peak) + " B, bound " +
                      std::to_string(bound) + " B (images " + std::to_string(images) + " B); clusters kept " +
                      std::to_string(det.stats().clusters_kept) + ", dynamic labels " + std::to_string(dynamic)));
  EXPECT_GT(det.stats().clusters_kept, 200u) << "the scene is busy";
  EXPECT_GE(at_start, images) << "the images are allocated at construction";
  EXPECT_LT(peak, bound);
  EXPECT_LT(at_200, bound);
  EXPECT_LT(static_cast<double>(at_200), 1.1 * static_cast<double>(at_100));
  EXPECT_EQ(det.ImagesInUse(), o.max_depth_images);
}

TEST(DetectorDeterminism, TheSameSequenceGivesTheSameLabels) {
  // The busy yard with a moving, turning camera: two fresh detectors and one moved into a new
  // object halfway agree on every label of every frame and on the statistics.
  const Scene scene = BusyYard();
  const Sensor sensor = Camera(60);
  const PoseAt pose = [](double t) { return Pose::FromXyzRpy({0.3 * t, 0.0, 1.0}, 0.0, 0.0, 0.15 * std::sin(t)); };
  const DetectorOptions o = DetectorOptions::Preset("depth_camera");
  std::vector<FrameLabels> first;
  MovingPointDetector a(o);
  RunSequence(a, scene, sensor, 30.0, 30, pose, 101,
              [&](int, double, const Frame&, const FrameLabels& labels) { first.push_back(labels); });
  ASSERT_EQ(first.size(), 30u);
  MovingPointDetector b(o);
  std::vector<FrameLabels> second;
  RunSequence(b, scene, sensor, 30.0, 30, pose, 101,
              [&](int, double, const Frame&, const FrameLabels& labels) { second.push_back(labels); });
  ASSERT_EQ(second.size(), 30u);
  long dynamic = 0;
  for (std::size_t k = 0; k < first.size(); ++k) {
    SCOPED_TRACE("frame " + std::to_string(k));
    ExpectSameLabels(first[k], second[k]);
    dynamic += Dynamic(first[k]);
  }
  EXPECT_GT(dynamic, 300);
  const DetectorStats& sa = a.stats();
  const DetectorStats& sb = b.stats();
  EXPECT_EQ(sa.points, sb.points);
  EXPECT_EQ(sa.dropped_points, sb.dropped_points);
  EXPECT_EQ(sa.fired1, sb.fired1);
  EXPECT_EQ(sa.fired2, sb.fired2);
  EXPECT_EQ(sa.fired3, sb.fired3);
  EXPECT_EQ(sa.fired4, sb.fired4);
  EXPECT_EQ(sa.clusters_kept, sb.clusters_kept);
  EXPECT_EQ(sa.clusters_dropped, sb.clusters_dropped);
  EXPECT_EQ(a.MemoryBytes(), b.MemoryBytes());

  // Moved halfway.
  MovingPointDetector c(o);
  std::mt19937 rng(101);
  FrameLabels labels;
  for (int k = 0; k < 30; ++k) {
    SCOPED_TRACE("moved run, frame " + std::to_string(k));
    const double t = k / 30.0;
    const Frame f = Cast(scene, sensor, t, pose, &rng);
    if (k == 15) {
      MovingPointDetector moved(std::move(c));
      c = std::move(moved);
    }
    ASSERT_TRUE(c.Detect(t, pose(t), f.points, labels).ok());
    ExpectSameLabels(labels, first[static_cast<std::size_t>(k)]);
  }
}

TEST(DetectorFrameOut, FrameOutOffCopiesThePointOutLabels) {
  DetectorOptions o = DetectorOptions::Preset("depth_camera");
  o.frame_out = false;
  MovingPointDetector det(o);
  long dynamic = 0;
  RunSequence(det, CrossingBall(), Camera(60), 30.0, 36, StaticPose({0.0, 0.0, 1.0}), 111,
              [&](int, double, const Frame&, const FrameLabels& labels) {
                EXPECT_TRUE(labels.frame_out == labels.point_out);
                EXPECT_TRUE(&labels.final_labels(false) == &labels.point_out);
                dynamic += Dynamic(labels);
              });
  EXPECT_GT(dynamic, 500);
  EXPECT_EQ(det.stats().clusters_kept + det.stats().clusters_dropped, 0u);
}

TEST(DetectorInput, FarFromTheOriginTheBallIsStillFound) {
  // The crossing ball with the whole scene shifted to 99 km from the world origin on every axis
  // (the pose limit is 1e5 m) at the finest valid voxel (0.1 m): voxel keys stay within their
  // bit fields and float positions stay precise enough, so recall and false positives match the
  // run at the origin.
  DetectorOptions o = DetectorOptions::Preset("depth_camera");
  o.voxel_m = 0.1;
  ASSERT_TRUE(o.Validate().ok()) << o.Validate().message();
  const Scene scene = CrossingBall();
  const Sensor sensor = Camera(60);
  const PoseAt local = StaticPose({0.0, 0.0, 1.0});
  Counts ball[2];
  Counts background[2];
  for (int run = 0; run < 2; ++run) {
    const Eigen::Vector3d offset = run == 0 ? Eigen::Vector3d::Zero() : Eigen::Vector3d(9.9e4, -9.9e4, -9.9e4);
    MovingPointDetector det(o);
    std::mt19937 rng(121);
    FrameLabels labels;
    for (int k = 0; k < 36; ++k) {
      const double t = k / 30.0;
      const Frame f = Cast(scene, sensor, t, local, &rng);
      Pose T_WS = local(t);
      T_WS.p += offset;
      ASSERT_TRUE(det.Detect(t, T_WS, f.points, labels).ok());
      if (t < 1.0) continue;
      for (std::size_t i = 0; i < f.points.size(); ++i) Add(f.truth[i] == 2 ? ball[run] : background[run], labels, i);
    }
  }
  SCOPED_TRACE(Report("at the origin: ball " + Describe(ball[0]) + "; background " + Describe(background[0]) +
                      "; at 99 km: ball " + Describe(ball[1]) + "; background " + Describe(background[1])));
  ASSERT_GT(ball[1].points, 150);
  EXPECT_GT(ball[0].FrameRate(), 0.8);
  EXPECT_GT(ball[1].FrameRate(), 0.8);
  EXPECT_NEAR(ball[1].FrameRate(), ball[0].FrameRate(), 0.05);
  EXPECT_LT(background[0].FrameRate(), 1e-3);
  EXPECT_LT(background[1].FrameRate(), 1e-3);
}

// ---------------------------------------------------------------------------------------------
// The spinning_lidar preset

// The simulated 32-line unit the preset is derived for: lines 1 degree apart over -16..15
// degrees, 0.2 degree columns, 60 m, swept in 0.1 s; optionally only the columns within
// +-az_half_deg of x.
Sensor SpinningLidar(double az_half_deg = 180.0) {
  Sensor s;
  for (int c = 0; c < 1800; ++c) {
    const double az_deg = -180.0 + 0.2 * (c + 0.5);
    if (std::fabs(az_deg) > az_half_deg) continue;
    for (int line = 0; line < 32; ++line) s.dirs_S.push_back(Ray(az_deg * kDeg, (-16.0 + line) * kDeg));
  }
  s.max_range_m = 60.0;
  s.noise_a_m = 0.02;
  s.sweep_s = 0.1;
  return s;
}

// The room around the spinning LiDAR moving along `pose`: counts over the frames from t = 1 s.
void RunSpinningLidarInTheRoom(const DetectorOptions& o, const PoseAt& pose, int frames, std::uint32_t seed,
                               Counts& all, Counts& ground) {
  MovingPointDetector det(o);
  RunSequence(det, StaticRoomAround(), SpinningLidar(), 10.0, frames, pose, seed,
              [&](int, double t, const Frame& f, const FrameLabels& labels) {
                if (t < 1.0) return;
                for (std::size_t i = 0; i < f.points.size(); ++i) {
                  Add(all, labels, i);
                  if (f.truth[i] == kGround) Add(ground, labels, i);
                }
              });
}

// The sensor drives along y = 1.8 m (clear of the crates) at 1 m/s.
void RunSpinningLidarThroughTheRoom(Counts& all, Counts& ground,
                                    const DetectorOptions& o = DetectorOptions::Preset("spinning_lidar")) {
  const PoseAt pose = [](double t) { return Pose::FromXyzRpy({t - 2.0, 1.8, 1.0}, 0.0, 0.0, 0.1 * t); };
  RunSpinningLidarInTheRoom(o, pose, 16, 131, all, ground);
}

TEST(DetectorStaticWorld, SpinningLidarDrivingThroughAStaticRoomFrameOutIsClean) {
  if (kSlowBuild) GTEST_SKIP() << kOptimizedOnly;
  Counts all;
  Counts ground;
  RunSpinningLidarThroughTheRoom(all, ground);
  SCOPED_TRACE(Report("all: " + Describe(all) + "; ground: " + Describe(ground)));
  ASSERT_GT(all.points, 150000);
  EXPECT_LT(all.FrameRate(), 1e-3);
  EXPECT_LT(ground.FrameRate(), 1e-3);
}

TEST(DetectorStaticWorld, SpinningLidarDrivingThroughAStaticRoomPointOutIsClean) {
  if (kSlowBuild) GTEST_SKIP() << kOptimizedOnly;
  Counts all;
  Counts ground;
  RunSpinningLidarThroughTheRoom(all, ground);
  SCOPED_TRACE(Report("all: " + Describe(all) + "; ground: " + Describe(ground)));
  EXPECT_LT(all.PointRate(), 1e-3);
}

TEST(DetectorStaticWorld, DepthInterpolationKeepsTheGroundBetweenLidarLinesStatic) {
  if (kSlowBuild) GTEST_SKIP() << kOptimizedOnly;
  // The reference's images (15 of one sweep each) and no free space, so that only the ground's
  // parallax is at play: at the farthest ground lines (-5 to -7 degrees, 8-11 m) it moves a
  // ground point into the row of the next line up, whose ground lies farther than enter_max_m
  // and map_cons_depth1_m. Interpolated between the two lines, the ground lies at its range.
  DetectorOptions o = DetectorOptions::Preset("spinning_lidar");
  o.max_depth_images = 15;
  o.depth_image_dur_s = 0.1;
  Counts all[2];
  Counts ground[2];
  for (int interp = 0; interp < 2; ++interp) {
    o.interp_half_px1 = interp;
    RunSpinningLidarThroughTheRoom(all[interp], ground[interp], o);
  }
  SCOPED_TRACE(Report("without: " + Describe(ground[0]) + "; with: " + Describe(ground[1])));
  ASSERT_GT(ground[1].points, 50000);
  EXPECT_GT(ground[0].PointRate(), 1e-2);  // measured: 2,404 of 95,470
  EXPECT_LT(ground[1].PointRate(), 1e-3);  // measured: 5
  EXPECT_LT(all[1].PointRate(), 1e-3);
}

TEST(DetectorStaticWorld, SpinningLidarFlyingThroughAStaticRoomIsClean) {
  if (kSlowBuild) GTEST_SKIP() << kOptimizedOnly;
  // The unit on a flying vehicle: 2.5 m/s along y = 1.8 m, yawing at 0.8 rad/s, pitching and
  // rolling by up to 8.6 and 5.7 degrees at 1 and 0.8 Hz (up to 0.94 rad/s). Each column of a
  // sweep is cast from the pose of its own time and the frame de-skewed, so the lines wander
  // across the image rows and leave strips of the nominal view unsampled. Measured: the
  // reference's 15 images of one sweep, with free space to 60 m, labelled 6,871 of 934,646
  // points moving at point-out level; this preset 10.
  Counts all;
  Counts ground;
  const PoseAt pose = [](double t) {
    return Pose::FromXyzRpy({2.5 * t - 4.0, 1.8, 1.5}, 0.1 * std::sin(2.0 * std::numbers::pi * 0.8 * t),
                            0.15 * std::sin(2.0 * std::numbers::pi * t), 0.8 * t);
  };
  RunSpinningLidarInTheRoom(DetectorOptions::Preset("spinning_lidar"), pose, 30, 137, all, ground);
  SCOPED_TRACE(Report("all: " + Describe(all) + "; ground: " + Describe(ground)));
  ASSERT_GT(all.points, 500000);
  EXPECT_LT(all.FrameRate(), 1e-3);
  EXPECT_LT(all.PointRate(), 1e-3);
}

TEST(DetectorFreeSpace, FreeSpaceMustEndAtTheSensorsRange) {
  if (kSlowBuild) GTEST_SKIP() << kOptimizedOnly;
  // A LiDAR with a 20 m range flies at 3 m/s towards a wall 30 m ahead. Until the wall comes
  // within 20 m its pixels are empty; as free space out to 40 m (the mid360 preset's, for the
  // simulated unit's 40 m) they make the wall's first points occlude it. (bench's
  // DetectorOptionsFor sets free_space_range_m to the sensor's range; tests/bench checks it.)
  Scene scene;
  scene.objects.push_back(Box(1, {30.0, 0.0, 3.0}, {0.3, 15.0, 3.0}));
  Sensor sensor = Lidar();
  sensor.max_range_m = 20.0;
  const PoseAt pose = [](double t) { return Pose::FromXyzRpy({3.0 * t, 0.0, 1.5}, 0.0, 0.0, 0.0); };
  Counts wall[2];
  for (int fitted = 0; fitted < 2; ++fitted) {
    DetectorOptions o = LidarOptions();
    o.free_space_range_m = fitted != 0 ? 20.0 : 40.0;
    MovingPointDetector det(o);
    RunSequence(det, scene, sensor, 10.0, 50, pose, 151, [&](int, double, const Frame& f, const FrameLabels& labels) {
      for (std::size_t i = 0; i < f.points.size(); ++i) {
        if (f.truth[i] == 1) Add(wall[fitted], labels, i);
      }
    });
  }
  SCOPED_TRACE(Report("free space to 40 m: " + Describe(wall[0]) + "; to 20 m: " + Describe(wall[1])));
  ASSERT_GT(wall[1].points, 5000);
  EXPECT_GT(wall[0].PointRate(), 0.01);
  EXPECT_LT(wall[1].PointRate(), 1e-3);
  EXPECT_LT(wall[1].FrameRate(), 1e-3);
}

TEST(DetectorPresets, SpinningLidarFindsABallCrossingInFrontOfAWall) {
  // The front +-20 degrees of the 32-line unit (static, so the rest of its circle stays out of
  // play) with the spinning_lidar preset: 5 images of 4 sweeps, 5 points per pixel.
  Scene scene;
  scene.objects.push_back(Box(1, {7.25, 0.0, 1.5}, {0.25, 8.0, 1.5}));
  scene.objects.push_back(Sphere(2, {4.0, -4.5, 1.0}, 0.4, {0.0, 3.0, 0.0}));
  const DetectorOptions o = DetectorOptions::Preset("spinning_lidar");
  MovingPointDetector det(o);
  Counts ball;
  Counts background;
  RunSequence(det, scene, SpinningLidar(20.0), 10.0, 18, StaticPose({0.0, 0.0, 1.0}), 141,
              [&](int, double t, const Frame& f, const FrameLabels& labels) {
                if (t < 1.0) return;
                for (std::size_t i = 0; i < f.points.size(); ++i) Add(f.truth[i] == 2 ? ball : background, labels, i);
              });
  SCOPED_TRACE(Report("ball: " + Describe(ball) + "; background: " + Describe(background)));
  ASSERT_GT(ball.points, 300);
  EXPECT_GT(ball.FrameRate(), 0.8);
  EXPECT_GT(ball.TestRate(1), 0.5);
  EXPECT_LT(background.FrameRate(), 1e-3);
  EXPECT_EQ(det.ImagesInUse(), o.max_depth_images);
}

}  // namespace
}  // namespace dynfly::detect

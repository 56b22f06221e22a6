#include "dynfly/sim/sensors.hpp"

#include <cmath>
#include <complex>
#include <numbers>

namespace dynfly::sim {
namespace {

constexpr double kDegToRad = std::numbers::pi / 180.0;

// Roberts' R2 low-discrepancy sequence: a golden-ratio-like sequence in 2D built on the
// plastic number. Consecutive points fill the unit square evenly and never repeat, the
// non-repetitive pattern the Mid-360 has (spec 10 accepts a golden-angle model).
constexpr double kPlastic = 1.32471795724474602596;
constexpr double kR2a1 = 1.0 / kPlastic;
constexpr double kR2a2 = 1.0 / (kPlastic * kPlastic);

double Frac(double x) { return x - std::floor(x); }

Eigen::Vector3d DirectionFromAzEl(double az, double el) {
  return {std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el)};
}

}  // namespace

SensorOptions SensorOptions::Preset(const std::string& type) {
  SensorOptions o;
  o.type = type;
  if (type == "mid360") {
    o.rate_hz = 10.0;
    o.min_range_m = 0.1;
    o.max_range_m = 40.0;
    o.elevation_min_deg = -7.0;
    o.elevation_max_deg = 52.0;
  } else if (type == "spinning_lidar") {
    o.rate_hz = 10.0;
    o.min_range_m = 0.3;
    o.max_range_m = 60.0;
    o.elevation_min_deg = -16.0;  // a 32-line, 31-degree unit (OS1-32 / VLP-32 class)
    o.elevation_max_deg = 15.0;
    o.range_noise_m = 0.02;
  }
  return o;
}

SensorType SensorOptions::Type() const {
  if (type == "mid360") return SensorType::kMid360;
  if (type == "spinning_lidar") return SensorType::kSpinningLidar;
  return SensorType::kDepthCamera;
}

int SensorOptions::RaysPerFrame() const {
  switch (Type()) {
    case SensorType::kDepthCamera:
      return width_px * height_px;
    case SensorType::kMid360:
      return static_cast<int>(std::lround(points_per_s / rate_hz));
    case SensorType::kSpinningLidar:
      return lines * static_cast<int>(std::lround(360.0 / azimuth_res_deg));
  }
  return 0;
}

Status SensorOptions::Validate() const {
  if (type != "depth_camera" && type != "mid360" && type != "spinning_lidar") {
    return Status::Invalid("type must be depth_camera, mid360 or spinning_lidar, got '" + type + "'");
  }
  Status s = check::First({check::InRange("rate_hz", rate_hz, 0.1, 1000.0), check::Positive("min_range_m", min_range_m),
                           check::Positive("max_range_m", max_range_m), check::NonNegative("range_noise_m", range_noise_m),
                           check::NonNegative("depth_noise_per_m", depth_noise_per_m),
                           check::InRange("hfov_deg", hfov_deg, 1.0, 170.0), check::InRange("vfov_deg", vfov_deg, 1.0, 170.0),
                           check::InRange("elevation_min_deg", elevation_min_deg, -90.0, 90.0),
                           check::InRange("elevation_max_deg", elevation_max_deg, -90.0, 90.0),
                           check::InRange("azimuth_res_deg", azimuth_res_deg, 0.01, 45.0),
                           check::Positive("points_per_s", points_per_s), check::Positive("batch_dt_s", batch_dt_s),
                           check::Finite("extrinsic_xyz_m", extrinsic_xyz_m),
                           check::Finite("extrinsic_rpy_deg", extrinsic_rpy_deg)});
  if (!s.ok()) return s;
  if (min_range_m >= max_range_m) {
    return Status::Invalid("min_range_m must be below max_range_m, got " + FormatFieldValue(min_range_m) + " and " +
                           FormatFieldValue(max_range_m));
  }
  if (elevation_min_deg >= elevation_max_deg) {
    return Status::Invalid("elevation_min_deg must be below elevation_max_deg, got " + FormatFieldValue(elevation_min_deg) +
                           " and " + FormatFieldValue(elevation_max_deg));
  }
  if (width_px < 1 || height_px < 1 || width_px * static_cast<long>(height_px) > 4'000'000) {
    return Status::Invalid("width_px x height_px must be between 1 and 4e6 pixels, got " + std::to_string(width_px) +
                           " x " + std::to_string(height_px));
  }
  if (lines < 1 || lines > 256) return Status::Invalid("lines must be in [1, 256], got " + std::to_string(lines));
  if (batch_dt_s > 1.0 / rate_hz) {
    return Status::Invalid("batch_dt_s must not exceed the frame period 1/rate_hz = " + FormatFieldValue(1.0 / rate_hz) +
                           ", got " + FormatFieldValue(batch_dt_s));
  }
  // In double first: a huge rate must not wrap around the int count.
  const double rays = Type() == SensorType::kMid360          ? points_per_s / rate_hz
                      : Type() == SensorType::kSpinningLidar ? lines * 360.0 / azimuth_res_deg
                                                             : static_cast<double>(width_px) * height_px;
  if (rays > 4e6) return Status::Invalid("more than 4e6 rays per frame: " + FormatFieldValue(rays));
  return Status::Ok();
}

Sensor::Sensor(const SensorOptions& options, std::uint64_t seed)
    : options_(options), type_(options.Type()), rng_(seed) {
  options_.Validate().ThrowIfError("sensor");
  const Eigen::Vector3d rpy = options_.extrinsic_rpy_deg * kDegToRad;
  T_BS_ = Pose::FromXyzRpy(options_.extrinsic_xyz_m, rpy.x(), rpy.y(), rpy.z());
  if (type_ == SensorType::kDepthCamera) {
    batches_per_frame_ = 1;
    const int w = options_.width_px;
    const int h = options_.height_px;
    const double fx = 0.5 * w / std::tan(0.5 * options_.hfov_deg * kDegToRad);
    const double fy = 0.5 * h / std::tan(0.5 * options_.vfov_deg * kDegToRad);
    camera_dirs_S_.reserve(static_cast<std::size_t>(w) * h);
    for (int v = 0; v < h; ++v) {
      for (int u = 0; u < w; ++u) {
        // Pixel centers; image right is -y and image down is -z in FLU.
        const double y = -((u + 0.5) - 0.5 * w) / fx;
        const double z = -((v + 0.5) - 0.5 * h) / fy;
        camera_dirs_S_.push_back(Eigen::Vector3d(1.0, y, z).normalized());
      }
    }
  } else {
    batches_per_frame_ = std::max(1, static_cast<int>(std::lround(1.0 / (options_.rate_hz * options_.batch_dt_s))));
  }
}

Sensor::~Sensor() = default;
Sensor::Sensor(Sensor&&) noexcept = default;
Sensor& Sensor::operator=(Sensor&&) noexcept = default;

double Sensor::NextBatchTimeS() const {
  return static_cast<double>(batch_) / (options_.rate_hz * batches_per_frame_);
}

void Sensor::BatchDirections(std::uint64_t batch, std::vector<Eigen::Vector3d>& dirs_S) const {
  dirs_S.clear();
  const std::uint64_t in_frame = batch % static_cast<std::uint64_t>(batches_per_frame_);
  const double el_lo = options_.elevation_min_deg * kDegToRad;
  const double el_hi = options_.elevation_max_deg * kDegToRad;
  switch (type_) {
    case SensorType::kDepthCamera:
      dirs_S = camera_dirs_S_;
      return;
    case SensorType::kMid360: {
      const std::uint64_t per_frame = static_cast<std::uint64_t>(options_.RaysPerFrame());
      const std::uint64_t frame = batch / static_cast<std::uint64_t>(batches_per_frame_);
      const std::uint64_t b = static_cast<std::uint64_t>(batches_per_frame_);
      const std::uint64_t k0 = frame * per_frame + in_frame * per_frame / b;
      const std::uint64_t k1 = frame * per_frame + (in_frame + 1) * per_frame / b;
      // Azimuth and elevation advance by constant steps (modulo their spans), so their
      // cosines and sines follow by rotation from the exact values at the batch start.
      const double span_el = el_hi - el_lo;
      const double step_az = 2.0 * std::numbers::pi * kR2a1;
      const double step_el = span_el * kR2a2;
      const double kd0 = static_cast<double>(k0);
      const std::complex<double> rot_az = std::polar(1.0, step_az);
      const std::complex<double> rot_el = std::polar(1.0, step_el);
      const std::complex<double> unwrap_el = std::polar(1.0, -span_el);
      double u_el = Frac(0.5 + kd0 * kR2a2);
      std::complex<double> e_az = std::polar(1.0, 2.0 * std::numbers::pi * Frac(0.5 + kd0 * kR2a1) - std::numbers::pi);
      std::complex<double> e_el = std::polar(1.0, el_lo + span_el * u_el);
      for (std::uint64_t k = k0; k < k1; ++k) {
        dirs_S.emplace_back(e_el.real() * e_az.real(), e_el.real() * e_az.imag(), e_el.imag());
        e_az *= rot_az;
        e_el *= rot_el;
        u_el += kR2a2;
        if (u_el >= 1.0) {
          u_el -= 1.0;
          e_el *= unwrap_el;
        }
      }
      return;
    }
    case SensorType::kSpinningLidar: {
      const int columns = static_cast<int>(std::lround(360.0 / options_.azimuth_res_deg));
      const int b = batches_per_frame_;
      const int c0 = static_cast<int>(in_frame) * columns / b;
      const int c1 = (static_cast<int>(in_frame) + 1) * columns / b;
      const int lines = options_.lines;
      for (int c = c0; c < c1; ++c) {
        // Clockwise from behind, as a Velodyne-class unit turns.
        const double az = std::numbers::pi - 2.0 * std::numbers::pi * (c + 0.5) / columns;
        for (int l = 0; l < lines; ++l) {
          const double el = lines == 1 ? 0.5 * (el_lo + el_hi) : el_lo + (el_hi - el_lo) * l / (lines - 1);
          dirs_S.push_back(DirectionFromAzEl(az, el));
        }
      }
      return;
    }
  }
}

bool Sensor::CastNextBatch(const Pose& T_WB, const World& world) {
  const double t_b = NextBatchTimeS();
  const bool first = batch_ % static_cast<std::uint64_t>(batches_per_frame_) == 0;
  const Pose T_WS = T_WB * T_BS_;
  if (first) {
    frame_ = SensorFrame{};
    frame_.index = batch_ / static_cast<std::uint64_t>(batches_per_frame_);
    frame_.cloud.stamp_s = t_b;
    frame_.T_WS = T_WS;
    frame_.cloud.points.reserve(static_cast<std::size_t>(options_.RaysPerFrame()));
    frame_.truth.reserve(static_cast<std::size_t>(options_.RaysPerFrame()));
  }
  // Maps a point in this batch's S into S at the frame stamp (de-skew with the true motion).
  const Pose T_S0S = frame_.T_WS.Inverse() * T_WS;
  const float dt = static_cast<float>(t_b - frame_.cloud.stamp_s);
  const bool camera = type_ == SensorType::kDepthCamera;
  std::normal_distribution<double> unit_normal(0.0, 1.0);

  const std::vector<Eigen::Vector3d>* dirs = &camera_dirs_S_;
  if (!camera) {
    BatchDirections(batch_, scratch_dirs_);
    dirs = &scratch_dirs_;
  }
  const Eigen::Matrix3d R_WS = T_WS.R();
  const std::size_t n = dirs->size();
  dirs_W_.resize(n);
  min_range_.resize(n);
  max_range_.resize(n);
  hits_.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d& d_S = (*dirs)[i];
    // A camera limits depth (the x coordinate), a LiDAR limits range.
    const double scale = camera ? 1.0 / d_S.x() : 1.0;
    dirs_W_[i] = (R_WS * d_S).cast<float>();
    min_range_[i] = static_cast<float>(options_.min_range_m * scale);
    max_range_[i] = static_cast<float>(options_.max_range_m * scale);
  }
  world.CastBundle(T_WS.p, dirs_W_.data(), min_range_.data(), max_range_.data(), n, hits_.data(), camera);
  frame_.rays_cast += n;
  for (std::size_t i = 0; i < n; ++i) {
    const RayHit& hit = hits_[i];
    if (hit.range_m < 0.0) continue;
    const Eigen::Vector3d& d_S = (*dirs)[i];
    double range = hit.range_m;
    if (camera) {
      const double depth = range * d_S.x();
      const double sigma = options_.depth_noise_per_m * depth * depth;
      range = (depth + sigma * unit_normal(rng_)) / d_S.x();
    } else {
      range += options_.range_noise_m * unit_normal(rng_);
    }
    if (!(range > 0.0)) continue;
    const Eigen::Vector3d p_S0 = T_S0S * Eigen::Vector3d(d_S * range);
    frame_.cloud.points.push_back(Point{static_cast<float>(p_S0.x()), static_cast<float>(p_S0.y()),
                                        static_cast<float>(p_S0.z()), dt});
    frame_.truth.push_back(PointTruth{hit.object_id, hit.moving});
  }
  ++batch_;
  frame_ready_ = batch_ % static_cast<std::uint64_t>(batches_per_frame_) == 0;
  return frame_ready_;
}

SensorFrame Sensor::TakeFrame() {
  frame_ready_ = false;
  return std::move(frame_);
}

}  // namespace dynfly::sim

#include "dynfly/control/flatness.hpp"

#include <algorithm>
#include <cmath>

namespace dynfly::control {
namespace {
constexpr double kPi = 3.14159265358979323846;
}  // namespace

Status FlatnessOptions::Validate() const {
  return check::First({check::Positive("mass_kg", mass_kg), check::NonNegative("drag_per_s", drag_per_s),
                       check::Positive("min_thrust_accel_mps2", min_thrust_accel_mps2)});
}

FlatOutput Flatness(const FlatInput& in, const Eigen::Quaterniond& q_WB_now, const FlatnessOptions& o) {
  FlatOutput out;
  const Eigen::Quaterniond q_now = q_WB_now.coeffs().allFinite() && q_WB_now.norm() > 1e-9
                                       ? q_WB_now.normalized()
                                       : Eigen::Quaterniond::Identity();
  const Eigen::Vector3d z_now = q_now * Eigen::Vector3d::UnitZ();
  if (!(in.a_W.allFinite() && in.j_W.allFinite() && in.v_W.allFinite() && std::isfinite(in.yaw_rad) &&
        std::isfinite(in.yaw_rate_radps))) {
    out.degenerate = true;
    out.thrust_accel_mps2 = kGravityMps2;
    out.thrust_n = o.mass_kg * kGravityMps2 * std::max(0.0, z_now.z());
    out.q_WB = q_now;
    return out;
  }
  Eigen::Vector3d t = in.a_W + kGravityMps2 * Eigen::Vector3d::UnitZ() + o.drag_per_s * in.v_W;
  const Eigen::Vector3d t_dot = in.j_W + o.drag_per_s * in.a_W;
  double t_norm = t.norm();
  if (t_norm < o.min_thrust_accel_mps2) {
    out.degenerate = true;
    const Eigen::Vector3d dir = t_norm > 1e-9 ? Eigen::Vector3d(t / t_norm) : Eigen::Vector3d::UnitZ();
    t = dir * o.min_thrust_accel_mps2;
    t_norm = o.min_thrust_accel_mps2;
  }
  const Eigen::Vector3d z_B = t / t_norm;
  const double c = std::cos(in.yaw_rad), s = std::sin(in.yaw_rad);
  const Eigen::Vector3d x_C(c, s, 0.0), y_C(-s, c, 0.0);
  Eigen::Vector3d y_B = z_B.cross(x_C);
  double n = y_B.norm();
  Eigen::Vector3d x_B;
  if (n > 1e-6) {
    y_B /= n;
    x_B = y_B.cross(z_B);
  } else {
    // z_B along x_C: the heading is undefined; take x_B in the plane of y_C's normal.
    out.degenerate = true;
    x_B = y_C.cross(z_B).normalized();
    y_B = z_B.cross(x_B);
    n = 1.0;
  }
  const Eigen::Vector3d h = (t_dot - z_B.dot(t_dot) * z_B) / t_norm;
  out.w_B.x() = -h.dot(y_B);
  out.w_B.y() = h.dot(x_B);
  out.w_B.z() = (in.yaw_rate_radps * y_B.dot(y_C) - x_C.cross(x_B).dot(h)) / n;
  Eigen::Matrix3d R;
  R.col(0) = x_B;
  R.col(1) = y_B;
  R.col(2) = z_B;
  out.q_WB = Eigen::Quaterniond(R).normalized();
  out.thrust_accel_mps2 = t_norm;
  out.thrust_n = o.mass_kg * std::max(0.0, t.dot(z_now));
  return out;
}

RateThrustCommand ToRateThrustCommand(const FlatOutput& out, double t_s) {
  RateThrustCommand c;
  c.t_s = t_s;
  c.thrust_n = out.thrust_n;
  c.w_cmd_B = out.w_B;
  return c;
}

double WrapAngle(double a) {
  if (!std::isfinite(a)) return 0.0;
  a = std::fmod(a + kPi, 2.0 * kPi);
  if (a <= 0.0) a += 2.0 * kPi;
  return a - kPi;
}

YawReference YawAlongPath(const Eigen::Vector3d& direction_W, double previous_yaw_rad, double dt_s,
                          double max_yaw_rate_radps, double min_horizontal_m) {
  YawReference r;
  const double previous = WrapAngle(previous_yaw_rad);
  r.yaw_rad = previous;
  const double horizontal = direction_W.head<2>().norm();
  if (!direction_W.allFinite() || !(horizontal >= min_horizontal_m) || !(dt_s > 0.0)) return r;
  const double target = std::atan2(direction_W.y(), direction_W.x());
  const double max_step = std::max(0.0, max_yaw_rate_radps) * dt_s;
  const double step = std::clamp(WrapAngle(target - previous), -max_step, max_step);
  r.yaw_rad = WrapAngle(previous + step);
  r.yaw_rate_radps = step / dt_s;
  return r;
}

Status HoverThrottleOptions::Validate() const {
  Status s = check::First({check::InRange("initial_hover_throttle", initial_hover_throttle, 0.01, 1.0),
                           check::Positive("initial_std", initial_std),
                           check::NonNegative("process_std_per_update", process_std_per_update),
                           check::Positive("measurement_std_mps2", measurement_std_mps2),
                           check::InRange("min_throttle", min_throttle, 0.0, 1.0),
                           check::InRange("max_throttle", max_throttle, 0.0, 1.0)});
  if (s.ok() && !(min_throttle < max_throttle)) {
    return Status::Invalid("min_throttle must be < max_throttle, got " + FormatFieldValue(min_throttle) + " >= " +
                           FormatFieldValue(max_throttle));
  }
  if (s.ok() && !(initial_hover_throttle >= min_throttle && initial_hover_throttle <= max_throttle)) {
    return Status::Invalid("initial_hover_throttle must be within [min_throttle, max_throttle], got " +
                           FormatFieldValue(initial_hover_throttle));
  }
  return s;
}

HoverThrottleEstimator::HoverThrottleEstimator(const HoverThrottleOptions& options) : options_(options) {
  options_.Validate().ThrowIfError("hover throttle");
  Reset();
}

void HoverThrottleEstimator::Reset() {
  // k = g / h; std(k) ~ g std(h) / h^2 to first order.
  const double h = options_.initial_hover_throttle;
  k_ = kGravityMps2 / h;
  const double k_std = kGravityMps2 * options_.initial_std / (h * h);
  var_ = k_std * k_std;
}

bool HoverThrottleEstimator::Update(double throttle, double specific_thrust_mps2) {
  if (!std::isfinite(throttle) || !std::isfinite(specific_thrust_mps2) || throttle < options_.min_throttle) return false;
  const double h = hover_throttle();
  const double q_std = kGravityMps2 * options_.process_std_per_update / (h * h);
  var_ += q_std * q_std;
  // s = k c: H = c.
  const double r = options_.measurement_std_mps2 * options_.measurement_std_mps2;
  const double gain = var_ * throttle / (throttle * throttle * var_ + r);
  k_ += gain * (specific_thrust_mps2 - k_ * throttle);
  var_ *= 1.0 - gain * throttle;
  // k stays where the hover throttle is within the throttle range.
  k_ = std::clamp(k_, kGravityMps2 / options_.max_throttle, kGravityMps2 / std::max(options_.min_throttle, 1e-3));
  return true;
}

double HoverThrottleEstimator::Throttle(double thrust_accel_mps2) const {
  if (!std::isfinite(thrust_accel_mps2)) return std::clamp(hover_throttle(), options_.min_throttle, options_.max_throttle);
  return std::clamp(thrust_accel_mps2 / k_, options_.min_throttle, options_.max_throttle);
}

double HoverThrottleEstimator::hover_throttle() const { return kGravityMps2 / k_; }

double HoverThrottleEstimator::hover_throttle_std() const { return std::sqrt(var_) * kGravityMps2 / (k_ * k_); }

}  // namespace dynfly::control

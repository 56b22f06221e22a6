#include "dynfly/sim/odometry.hpp"

namespace dynfly::sim {

Status OdometryOptions::Validate() const {
  return check::First({check::InRange("rate_hz", rate_hz, 1.0, 10000.0), check::NonNegative("position_noise_m", position_noise_m),
                       check::NonNegative("velocity_noise_mps", velocity_noise_mps),
                       check::NonNegative("attitude_noise_rad", attitude_noise_rad), check::NonNegative("delay_s", delay_s),
                       check::InRange("dropout_probability", dropout_probability, 0.0, 1.0)});
}

OdometrySource::OdometrySource(const OdometryOptions& options, std::uint64_t seed) : options_(options), rng_(seed) {
  options_.Validate().ThrowIfError("odometry");
}

Odometry OdometrySource::Corrupt(const VehicleState& truth) {
  Odometry o;
  o.t_s = truth.t_s;
  o.T_WB = truth.T_WB;
  o.v_WB_W = truth.v_WB_W;
  o.w_WB_B = truth.w_WB_B;
  std::normal_distribution<double> n(0.0, 1.0);
  const auto noise3 = [&](double sigma) {
    if (sigma <= 0.0) return Eigen::Vector3d::Zero().eval();
    return Eigen::Vector3d(sigma * n(rng_), sigma * n(rng_), sigma * n(rng_));
  };
  o.T_WB.p += noise3(options_.position_noise_m);
  o.v_WB_W += noise3(options_.velocity_noise_mps);
  const Eigen::Vector3d dtheta = noise3(options_.attitude_noise_rad);
  if (dtheta.squaredNorm() > 0.0) {
    o.T_WB.q = (o.T_WB.q * Eigen::Quaterniond(Eigen::AngleAxisd(dtheta.norm(), dtheta.normalized()))).normalized();
  }
  return o;
}

void OdometrySource::Measure(const VehicleState& truth) {
  ++next_index_;
  std::uniform_real_distribution<double> u(0.0, 1.0);
  // Draw the dropout first so that the noise sequence does not depend on it.
  const bool drop = options_.dropout_probability > 0.0 && u(rng_) < options_.dropout_probability;
  Odometry o = Corrupt(truth);
  if (drop) {
    ++dropped_;
    return;
  }
  queue_.push_back(o);
}

void OdometrySource::Deliver(double t_s, std::vector<Odometry>& out) {
  while (!queue_.empty() && queue_.front().t_s + options_.delay_s <= t_s + 1e-12) {
    out.push_back(queue_.front());
    queue_.pop_front();
  }
}

}  // namespace dynfly::sim

#include "dynfly/sim/quadrotor.hpp"

#include <algorithm>
#include <cmath>

namespace dynfly::sim {

Status VehicleOptions::Validate() const {
  return check::First({check::Positive("mass_kg", mass_kg), check::InRange("thrust_to_weight", thrust_to_weight, 1.0, 100.0),
                       check::NonNegative("drag_per_s", drag_per_s), check::Positive("collision_radius_m", collision_radius_m),
                       check::Positive("rate_tau_s", rate_tau_s), check::Positive("thrust_tau_s", thrust_tau_s),
                       check::Positive("max_body_rate_radps", max_body_rate_radps),
                       check::InRange("physics_dt_s", physics_dt_s, 1e-5, 0.01)});
}

Quadrotor::Quadrotor(const VehicleOptions& options) : options_(options) {
  options_.Validate().ThrowIfError("vehicle");
  Reset(VehicleState{});
}

void Quadrotor::Reset(const VehicleState& state) {
  state_ = state;
  state_.a_WB_W.setZero();
  thrust_n_ = options_.HoverThrustN();
}

Quadrotor::Dx Quadrotor::Derivative(const X& x, double f_cmd, const Eigen::Vector3d& w_cmd) const {
  Dx d;
  d.dp = x.v;
  const Eigen::Vector3d z_B = x.q * Eigen::Vector3d::UnitZ();
  d.dv = (x.f / options_.mass_kg) * z_B + kGravityW - options_.drag_per_s * x.v;
  const Eigen::Quaterniond w_quat(0.0, x.w.x(), x.w.y(), x.w.z());
  d.dq = 0.5 * (x.q * w_quat).coeffs();
  d.dw = (w_cmd - x.w) / options_.rate_tau_s;
  d.df = (f_cmd - x.f) / options_.thrust_tau_s;
  return d;
}

Quadrotor::X Quadrotor::Add(const X& x, const Dx& d, double h) {
  X r;
  r.p = x.p + h * d.dp;
  r.v = x.v + h * d.dv;
  r.q.coeffs() = x.q.coeffs() + h * d.dq;
  r.w = x.w + h * d.dw;
  r.f = x.f + h * d.df;
  return r;
}

void Quadrotor::Step(double dt_s, const RateThrustCommand& cmd) {
  if (!(dt_s > 0.0)) return;
  const double f_max = options_.MaxThrustN();
  const double f_cmd = std::isfinite(cmd.thrust_n) ? std::clamp(cmd.thrust_n, 0.0, f_max) : options_.HoverThrustN();
  Eigen::Vector3d w_cmd = cmd.w_cmd_B.allFinite() ? cmd.w_cmd_B : Eigen::Vector3d::Zero();
  w_cmd = w_cmd.cwiseMax(-options_.max_body_rate_radps).cwiseMin(options_.max_body_rate_radps);

  const X x0{state_.T_WB.p, state_.v_WB_W, state_.T_WB.q, state_.w_WB_B, thrust_n_};
  const Dx k1 = Derivative(x0, f_cmd, w_cmd);
  const Dx k2 = Derivative(Add(x0, k1, 0.5 * dt_s), f_cmd, w_cmd);
  const Dx k3 = Derivative(Add(x0, k2, 0.5 * dt_s), f_cmd, w_cmd);
  const Dx k4 = Derivative(Add(x0, k3, dt_s), f_cmd, w_cmd);
  Dx sum;
  sum.dp = (k1.dp + 2.0 * k2.dp + 2.0 * k3.dp + k4.dp) / 6.0;
  sum.dv = (k1.dv + 2.0 * k2.dv + 2.0 * k3.dv + k4.dv) / 6.0;
  sum.dq = (k1.dq + 2.0 * k2.dq + 2.0 * k3.dq + k4.dq) / 6.0;
  sum.dw = (k1.dw + 2.0 * k2.dw + 2.0 * k3.dw + k4.dw) / 6.0;
  sum.df = (k1.df + 2.0 * k2.df + 2.0 * k3.df + k4.df) / 6.0;
  X x1 = Add(x0, sum, dt_s);
  x1.q.normalize();
  x1.f = std::clamp(x1.f, 0.0, f_max);

  state_.t_s += dt_s;
  state_.T_WB = Pose(x1.q, x1.p);
  state_.a_WB_W = sum.dv;
  state_.v_WB_W = x1.v;
  state_.w_WB_B = x1.w;
  thrust_n_ = x1.f;
}

void Quadrotor::AdvanceTo(double t_s, const RateThrustCommand& cmd) {
  // Steps of at most physics_dt_s; the last one is shortened to land exactly on t_s.
  while (state_.t_s < t_s - 1e-12) {
    Step(std::min(options_.physics_dt_s, t_s - state_.t_s), cmd);
  }
}

}  // namespace dynfly::sim

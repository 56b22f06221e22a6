#include "dynfly/sim/motion.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>

#include "dynfly/core/geometry.hpp"

namespace dynfly::sim {
namespace {

double Frac(double x) { return x - std::floor(x); }

MotionState Eval(const Reciprocating& m, double tau) {
  const Eigen::Vector3d ab = m.b_W - m.a_W;
  const double len = ab.norm();
  MotionState s;
  if (len <= 0.0 || m.speed_mps <= 0.0) {
    s.p_W = m.a_W;
    return s;
  }
  const double u = Frac(tau / m.PeriodS() + m.phase);
  const Eigen::Vector3d dir = ab / len;
  if (u < 0.5) {
    s.p_W = m.a_W + ab * (2.0 * u);
    s.v_W = dir * m.speed_mps;
  } else {
    s.p_W = m.b_W - ab * (2.0 * u - 1.0);
    s.v_W = -dir * m.speed_mps;
  }
  return s;
}

MotionState Eval(const Pendulum& m, double tau) {
  double theta = 0.0;
  double theta_dot = 0.0;
  m.Angle(tau, theta, theta_dot);
  const Eigen::Vector3d h(std::cos(m.plane_yaw_rad), std::sin(m.plane_yaw_rad), 0.0);
  const Eigen::Vector3d down(0.0, 0.0, -1.0);
  MotionState s;
  s.p_W = m.pivot_W + m.length_m * (std::sin(theta) * h + std::cos(theta) * down);
  s.v_W = m.length_m * theta_dot * (std::cos(theta) * h - std::sin(theta) * down);
  return s;
}

MotionState Eval(const Ballistic& m, double tau) {
  MotionState s;
  if (tau <= m.release_time_s) {
    s.p_W = m.p0_W;
    return s;
  }
  const double t_land = m.LandingTimeS();
  const double dt = std::min(tau, t_land) - m.release_time_s;
  s.p_W = m.p0_W + m.v0_W * dt + 0.5 * kGravityW * dt * dt;
  if (tau >= t_land) {
    s.p_W.z() = std::max(s.p_W.z(), m.ground_contact_z_m);
    s.exists = !m.remove_on_ground;
    return s;
  }
  s.v_W = m.v0_W + kGravityW * dt;
  return s;
}

MotionState Eval(const Waypoints& m, double tau) {
  MotionState s;
  const auto& pts = m.points_W;
  if (pts.empty()) return s;
  const std::size_t n = pts.size();
  const std::size_t segments = m.loop ? n : n - 1;
  double total = 0.0;
  for (std::size_t i = 0; i < segments; ++i) total += (pts[(i + 1) % n] - pts[i]).norm();
  if (segments == 0 || total <= 0.0 || m.speed_mps <= 0.0) {
    s.p_W = pts.front();
    return s;
  }
  double arc = m.phase * total + m.speed_mps * tau;
  if (m.loop) {
    arc = Frac(arc / total) * total;
  } else if (arc >= total) {
    s.p_W = pts.back();
    return s;
  } else {
    arc = std::max(arc, 0.0);
  }
  for (std::size_t i = 0; i < segments; ++i) {
    const Eigen::Vector3d seg = pts[(i + 1) % n] - pts[i];
    const double len = seg.norm();
    if (arc <= len || i + 1 == segments) {
      const double f = len > 0.0 ? std::min(arc / len, 1.0) : 0.0;
      s.p_W = pts[i] + f * seg;
      s.v_W = len > 0.0 ? Eigen::Vector3d(seg / len * m.speed_mps) : Eigen::Vector3d::Zero();
      return s;
    }
    arc -= len;
  }
  return s;
}

MotionState Eval(const Linear& m, double tau) {
  MotionState s;
  const double dt = std::max(0.0, tau - m.start_time_s);
  s.p_W = m.start_W + m.velocity_W * dt;
  s.v_W = tau >= m.start_time_s ? m.velocity_W : Eigen::Vector3d::Zero();
  return s;
}

}  // namespace

double EllipticK(double k) {
  double a = 1.0;
  double b = std::sqrt(1.0 - k * k);
  for (int i = 0; i < 40 && std::abs(a - b) > 1e-15 * a; ++i) {
    const double an = 0.5 * (a + b);
    b = std::sqrt(a * b);
    a = an;
  }
  return std::numbers::pi / (2.0 * a);
}

void JacobiSnCnDn(double u, double k, double& sn, double& cn, double& dn) {
  // Descending AGM (Abramowitz & Stegun 16.4): a_n, c_n, then phi back-substitution.
  constexpr int kMax = 16;
  std::array<double, kMax + 1> a{};
  std::array<double, kMax + 1> c{};
  a[0] = 1.0;
  double b = std::sqrt(1.0 - k * k);
  c[0] = k;
  int n = 0;
  while (n < kMax && std::abs(c[n]) > 1e-16) {
    a[n + 1] = 0.5 * (a[n] + b);
    c[n + 1] = 0.5 * (a[n] - b);
    b = std::sqrt(a[n] * b);
    ++n;
  }
  double phi = std::ldexp(1.0, n) * a[n] * u;
  for (int i = n; i > 0; --i) phi = 0.5 * (phi + std::asin(std::clamp(c[i] / a[i] * std::sin(phi), -1.0, 1.0)));
  sn = std::sin(phi);
  cn = std::cos(phi);
  dn = std::sqrt(std::max(0.0, 1.0 - k * k * sn * sn));
}

double Pendulum::PeriodS() const {
  const double k = std::sin(0.5 * amplitude_rad);
  return 4.0 * EllipticK(k) * std::sqrt(length_m / kGravityMps2);
}

void Pendulum::Angle(double tau_s, double& theta, double& theta_dot) const {
  // theta(t) = 2 asin(k sn(K - w0 t, k)), k = sin(theta0/2), w0 = sqrt(g/L): theta(0) = theta0.
  const double k = std::sin(0.5 * amplitude_rad);
  const double w0 = std::sqrt(kGravityMps2 / length_m);
  const double kk = EllipticK(k);
  const double u = kk - w0 * (tau_s + phase * PeriodS());
  double sn = 0.0;
  double cn = 0.0;
  double dn = 0.0;
  JacobiSnCnDn(u, k, sn, cn, dn);
  theta = 2.0 * std::asin(std::clamp(k * sn, -1.0, 1.0));
  // d theta / du = 2 k cn dn / cos(theta / 2), and cos(theta / 2) = dn.
  theta_dot = -2.0 * k * w0 * cn;
}

double Ballistic::LandingTimeS() const {
  // Solve z0 + vz t - g t^2 / 2 = ground_contact_z for the positive root.
  const double dz = p0_W.z() - ground_contact_z_m;
  const double vz = v0_W.z();
  const double g = kGravityMps2;
  const double disc = vz * vz + 2.0 * g * std::max(dz, 0.0);
  return release_time_s + (vz + std::sqrt(disc)) / g;
}

const char* MotionModelName(const MotionModel& model) {
  static constexpr std::array<const char*, 5> kNames = {"reciprocating", "pendulum", "ballistic",
                                                        "waypoints", "linear"};
  return kNames[model.index()];
}

MotionState Evaluate(const MotionModel& model, double tau_s) {
  return std::visit([tau_s](const auto& m) { return Eval(m, tau_s); }, model);
}

}  // namespace dynfly::sim

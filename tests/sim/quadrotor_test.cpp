// Vehicle dynamics against closed-form solutions.
#include <gtest/gtest.h>

#include <cmath>

#include "dynfly/sim/quadrotor.hpp"

namespace dynfly::sim {
namespace {

VehicleState At(const Eigen::Vector3d& p) {
  VehicleState s;
  s.T_WB = Pose(Eigen::Quaterniond::Identity(), p);
  return s;
}

TEST(Quadrotor, HoverAtHoverThrustStaysPut) {
  VehicleOptions o;
  Quadrotor q(o);
  q.Reset(At({0, 0, 2}));
  RateThrustCommand cmd;
  cmd.thrust_n = o.HoverThrustN();
  q.AdvanceTo(10.0, cmd);
  EXPECT_NEAR(q.state().t_s, 10.0, 1e-9);
  EXPECT_LT((q.state().T_WB.p - Eigen::Vector3d(0, 0, 2)).norm(), 1e-9);
  EXPECT_LT(q.state().v_WB_W.norm(), 1e-9);
}

TEST(Quadrotor, FreeFallMatchesGravityWithDrag) {
  VehicleOptions o;
  o.drag_per_s = 0.0;
  Quadrotor q(o);
  q.Reset(At({0, 0, 100}));
  RateThrustCommand cmd;
  cmd.thrust_n = 0.0;
  // The thrust loop decays from hover thrust with tau_f: a = g (exp(-t/tau) - 1) along z.
  // Integrating twice: z(t) = z0 - g t^2 / 2 + g tau (t - tau (1 - exp(-t/tau))).
  const double tau = o.thrust_tau_s;
  const double t = 2.0;
  q.AdvanceTo(t, cmd);
  const double g = kGravityMps2;
  const double z = 100 - 0.5 * g * t * t + g * tau * (t - tau * (1 - std::exp(-t / tau)));
  EXPECT_NEAR(q.state().T_WB.p.z(), z, 1e-6);
  EXPECT_NEAR(q.state().v_WB_W.z(), -g * t + g * tau * (1 - std::exp(-t / tau)), 1e-6);
  EXPECT_NEAR(q.state().a_WB_W.z(), -g, 1e-3);

  // With linear drag and no thrust from the start: v(t) = -g/c (1 - exp(-c t)).
  VehicleOptions d;
  d.drag_per_s = 0.5;
  d.thrust_tau_s = 1e-4;
  d.physics_dt_s = 1e-5;  // RK4 needs dt well below the lag time constant
  Quadrotor qd(d);
  qd.Reset(At({0, 0, 100}));
  qd.AdvanceTo(3.0, cmd);
  EXPECT_NEAR(qd.state().v_WB_W.z(), -g / 0.5 * (1 - std::exp(-0.5 * 3.0)), 2e-3);
}

TEST(Quadrotor, BodyRateStepFollowsFirstOrderLag) {
  VehicleOptions o;
  Quadrotor q(o);
  q.Reset(At({0, 0, 50}));
  RateThrustCommand cmd;
  cmd.thrust_n = o.HoverThrustN();
  cmd.w_cmd_B = Eigen::Vector3d(0.0, 0.0, 2.0);  // yaw rate step
  for (double t : {0.01, 0.03, 0.06, 0.1}) {
    q.AdvanceTo(t, cmd);
    EXPECT_NEAR(q.state().w_WB_B.z(), 2.0 * (1 - std::exp(-t / o.rate_tau_s)), 1e-8) << t;
  }
  // Yaw integrates the rate: psi(t) = 2 (t - tau (1 - exp(-t/tau))).
  const double t = 0.1;
  EXPECT_NEAR(q.state().T_WB.Yaw(), 2.0 * (t - o.rate_tau_s * (1 - std::exp(-t / o.rate_tau_s))), 1e-8);
}

TEST(Quadrotor, CommandsAreSaturated) {
  VehicleOptions o;
  Quadrotor q(o);
  q.Reset(At({0, 0, 50}));
  RateThrustCommand cmd;
  cmd.thrust_n = 1e6;
  cmd.w_cmd_B = Eigen::Vector3d(100.0, -100.0, 0.0);
  q.AdvanceTo(1.0, cmd);
  EXPECT_LE(q.thrust_n(), o.MaxThrustN() + 1e-9);
  EXPECT_NEAR(q.state().w_WB_B.x(), o.max_body_rate_radps, 1e-6);
  EXPECT_NEAR(q.state().w_WB_B.y(), -o.max_body_rate_radps, 1e-6);
}

TEST(Quadrotor, NonFiniteCommandNeverPropagates) {
  VehicleOptions o;
  Quadrotor q(o);
  q.Reset(At({0, 0, 2}));
  RateThrustCommand cmd;
  cmd.thrust_n = std::nan("");
  cmd.w_cmd_B = Eigen::Vector3d(NAN, 0, INFINITY);
  q.AdvanceTo(1.0, cmd);
  EXPECT_TRUE(q.state().AllFinite());
  EXPECT_LT((q.state().T_WB.p - Eigen::Vector3d(0, 0, 2)).norm(), 1e-9);  // treated as hover
}

TEST(Quadrotor, TiltedThrustAcceleratesSideways) {
  VehicleOptions o;
  o.drag_per_s = 0.0;
  Quadrotor q(o);
  VehicleState s = At({0, 0, 10});
  const double roll = 0.2;
  s.T_WB = Pose(Eigen::Quaterniond(Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitX())), s.T_WB.p);
  q.Reset(s);
  RateThrustCommand cmd;
  cmd.thrust_n = o.HoverThrustN() / std::cos(roll);
  q.AdvanceTo(0.5, cmd);
  // Positive roll tilts body z towards -y; the vertical component holds altitude once thrust settles.
  EXPECT_LT(q.state().v_WB_W.y(), 0.0);
  EXPECT_NEAR(q.state().a_WB_W.y(), -kGravityMps2 * std::tan(roll), 1e-3);
  EXPECT_NEAR(q.state().a_WB_W.z(), 0.0, 1e-2);
}

TEST(VehicleOptions, ValidateNamesTheField) {
  VehicleOptions o;
  EXPECT_TRUE(o.Validate().ok());
  o.mass_kg = -1.0;
  EXPECT_NE(o.Validate().message().find("mass_kg"), std::string::npos);
  EXPECT_THROW(Quadrotor{o}, Error);
}

}  // namespace
}  // namespace dynfly::sim

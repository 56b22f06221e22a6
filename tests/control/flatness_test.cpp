// Differential flatness (flatness.hpp, spec 40 section 5) through the simulator's quadrotor
// dynamics (dynfly::sim::Quadrotor, spec 10): the collective thrust and body rates computed from
// an analytic trajectory's acceleration, jerk and yaw must make the simulated vehicle reproduce
// that acceleration and jerk. Also the degenerate cases, the yaw helper and the hover-throttle
// estimator.
#include "dynfly/control/flatness.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "dynfly/sim/quadrotor.hpp"

namespace dynfly::control {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kG = kGravityMps2;

// A smooth 3D trajectory with its derivatives, and a yaw that turns back and forth.
struct Reference {
  Eigen::Vector3d p, v, a, j;
  double yaw, yaw_rate;
};
Reference At(double t) {
  const Eigen::Vector3d A(2.0, 1.5, 0.5), w(1.3, 0.9, 1.7);
  Reference r;
  for (int i = 0; i < 3; ++i) {
    const double s = std::sin(w[i] * t), c = std::cos(w[i] * t);
    r.p[i] = A[i] * s;
    r.v[i] = A[i] * w[i] * c;
    r.a[i] = -A[i] * w[i] * w[i] * s;
    r.j[i] = -A[i] * w[i] * w[i] * w[i] * c;
  }
  r.yaw = 0.4 * std::sin(0.8 * t);
  r.yaw_rate = 0.32 * std::cos(0.8 * t);
  return r;
}

FlatInput Input(const Reference& r) {
  FlatInput in;
  in.a_W = r.a;
  in.j_W = r.j;
  in.v_W = r.v;
  in.yaw_rad = r.yaw;
  in.yaw_rate_radps = r.yaw_rate;
  return in;
}

TEST(Flatness, HoverNeedsWeightAndNoRates) {
  FlatnessOptions o;
  FlatInput in;
  in.yaw_rad = 0.7;
  const FlatOutput out = Flatness(in, Eigen::Quaterniond::Identity(), o);
  EXPECT_NEAR(out.thrust_n, o.mass_kg * kG, 1e-12);
  EXPECT_NEAR(out.thrust_accel_mps2, kG, 1e-12);
  EXPECT_LT(out.w_B.norm(), 1e-12);
  EXPECT_FALSE(out.degenerate);
  EXPECT_NEAR(Pose(out.q_WB, Eigen::Vector3d::Zero()).Yaw(), 0.7, 1e-12);
  EXPECT_LT((out.q_WB * Eigen::Vector3d::UnitZ() - Eigen::Vector3d::UnitZ()).norm(), 1e-12);
  // Yaw rate at hover is r.
  in.yaw_rate_radps = 0.5;
  EXPECT_NEAR(Flatness(in, Eigen::Quaterniond::Identity(), o).w_B.z(), 0.5, 1e-12);
  // Thrust is projected on the current body z: tilted 60 degrees, half of it counts.
  const Eigen::Quaterniond tilted(Eigen::AngleAxisd(M_PI / 3, Eigen::Vector3d::UnitX()));
  EXPECT_NEAR(Flatness(in, tilted, o).thrust_n, 0.5 * o.mass_kg * kG, 1e-9);
  const RateThrustCommand c = ToRateThrustCommand(out, 2.5);
  EXPECT_EQ(c.t_s, 2.5);
  EXPECT_EQ(c.thrust_n, out.thrust_n);
  EXPECT_EQ(c.w_cmd_B, out.w_B);
}

// Feed thrust and rates to the simulated quadrotor at 1 kHz (fast rate and thrust loops, so
// that what is checked is the flatness map, not the autopilot's lag), starting on the
// trajectory, and compare its acceleration and jerk with the commanded ones; with the
// simulator's drag compensated, and without drag.
TEST(Flatness, ReproducesAccelerationAndJerkInTheSimulator) {
  for (double drag : {0.0, 0.1}) {
    sim::VehicleOptions vehicle;
    vehicle.drag_per_s = drag;
    vehicle.rate_tau_s = 0.002;
    vehicle.thrust_tau_s = 0.002;
    vehicle.physics_dt_s = 1e-4;
    vehicle.max_body_rate_radps = 20.0;
    sim::Quadrotor quad(vehicle);
    FlatnessOptions o;
    o.mass_kg = vehicle.mass_kg;
    o.drag_per_s = drag;
    const Reference r0 = At(0.0);
    const FlatOutput f0 = Flatness(Input(r0), Eigen::Quaterniond::Identity(), o);
    VehicleState x0;
    x0.T_WB = Pose(f0.q_WB, r0.p);
    x0.v_WB_W = r0.v;
    x0.w_WB_B = f0.w_B;
    quad.Reset(x0);
    constexpr double kControlDt = 0.001;
    double max_a_error = 0.0, max_j_error = 0.0, max_rate = 0.0;
    Eigen::Vector3d a_prev = Eigen::Vector3d::Zero();
    for (int k = 0; k < 3000; ++k) {
      const double t = k * kControlDt;
      const Reference ref = At(t);
      const FlatOutput f = Flatness(Input(ref), quad.state().T_WB.q, o);
      ASSERT_FALSE(f.degenerate);
      max_rate = std::max(max_rate, f.w_B.cwiseAbs().maxCoeff());
      quad.AdvanceTo(t + kControlDt, ToRateThrustCommand(f, t));
      const Eigen::Vector3d a = quad.state().a_WB_W;  // the last physics step's mean acceleration
      if (t > 0.05) {  // after the thrust loop's start transient (it starts at hover)
        max_a_error = std::max(max_a_error, (a - At(t + kControlDt - 0.5 * vehicle.physics_dt_s).a).norm());
        const Eigen::Vector3d j = (a - a_prev) / kControlDt;
        max_j_error = std::max(max_j_error, (j - At(t + 0.5 * kControlDt - 0.5 * vehicle.physics_dt_s).j).norm());
      }
      a_prev = a;
    }
    const Reference end = At(3.0);
    EXPECT_GT(max_rate, 0.3);  // the trajectory does turn the vehicle
    EXPECT_LT(max_a_error, 0.05) << "drag " << drag;
    EXPECT_LT(max_j_error, 0.5) << "drag " << drag;
    EXPECT_LT((quad.state().T_WB.p - end.p).norm(), 0.05) << "drag " << drag;
    EXPECT_LT(std::abs(WrapAngle(quad.state().T_WB.Yaw() - end.yaw)), 0.05) << "drag " << drag;  // open loop, 3 s
  }
}

TEST(Flatness, DegenerateAttitudesStayFinite) {
  const FlatnessOptions o;
  FlatInput free_fall;
  free_fall.a_W = Eigen::Vector3d(0, 0, -kG);
  free_fall.j_W = Eigen::Vector3d(1, 2, 3);
  FlatOutput out = Flatness(free_fall, Eigen::Quaterniond::Identity(), o);
  EXPECT_TRUE(out.degenerate);
  EXPECT_NEAR(out.thrust_accel_mps2, o.min_thrust_accel_mps2, 1e-12);
  EXPECT_TRUE(out.w_B.allFinite() && out.q_WB.coeffs().allFinite() && std::isfinite(out.thrust_n));
  // Thrust along x_C: z_B parallel to the heading.
  FlatInput sideways;
  sideways.a_W = Eigen::Vector3d(15, 0, -kG);
  sideways.j_W = Eigen::Vector3d(0, 1, 1);
  sideways.yaw_rate_radps = 0.3;
  out = Flatness(sideways, Eigen::Quaterniond::Identity(), o);
  EXPECT_TRUE(out.degenerate);
  EXPECT_TRUE(out.w_B.allFinite() && out.q_WB.coeffs().allFinite());
  EXPECT_LT((out.q_WB * Eigen::Vector3d::UnitZ() - Eigen::Vector3d::UnitX()).norm(), 1e-9);
  // Non-finite input: a hover output.
  FlatInput bad;
  bad.j_W.x() = kNaN;
  out = Flatness(bad, Eigen::Quaterniond::Identity(), o);
  EXPECT_TRUE(out.degenerate);
  EXPECT_NEAR(out.thrust_n, o.mass_kg * kG, 1e-12);
  EXPECT_EQ(out.w_B, Eigen::Vector3d::Zero());
  Eigen::Quaterniond nan_q;
  nan_q.coeffs().setConstant(kNaN);
  EXPECT_TRUE(std::isfinite(Flatness(FlatInput{}, nan_q, o).thrust_n));
}

TEST(Flatness, YawPointsAlongThePathWithinTheRateLimit) {
  YawReference y = YawAlongPath(Eigen::Vector3d(1, 1, 0), 0.0, 0.1, 1.0);
  EXPECT_NEAR(y.yaw_rad, 0.1, 1e-12);
  EXPECT_NEAR(y.yaw_rate_radps, 1.0, 1e-12);
  y = YawAlongPath(Eigen::Vector3d(1, 1, 5), 0.0, 0.1, 100.0);
  EXPECT_NEAR(y.yaw_rad, M_PI / 4, 1e-12);
  // The short way round through +-pi.
  y = YawAlongPath(Eigen::Vector3d(std::cos(-3.0), std::sin(-3.0), 0), 3.0, 0.1, 10.0);
  EXPECT_NEAR(y.yaw_rad, -3.0, 1e-9);
  EXPECT_GT(y.yaw_rate_radps, 0.0);
  EXPECT_NEAR(y.yaw_rate_radps, (2 * M_PI - 6.0) / 0.1, 1e-9);
  // Straight up or no direction: hold.
  y = YawAlongPath(Eigen::Vector3d(0.001, 0, 3), 0.5, 0.1, 1.0);
  EXPECT_EQ(y.yaw_rad, 0.5);
  EXPECT_EQ(y.yaw_rate_radps, 0.0);
  y = YawAlongPath(Eigen::Vector3d(kNaN, 1, 0), 0.5, 0.1, 1.0);
  EXPECT_EQ(y.yaw_rad, 0.5);
  EXPECT_NEAR(WrapAngle(3 * M_PI), M_PI, 1e-12);
  EXPECT_NEAR(WrapAngle(-M_PI), M_PI, 1e-12);
  EXPECT_NEAR(WrapAngle(-0.5), -0.5, 1e-12);
}

// A vehicle whose throttle-to-thrust map has a hover throttle of 0.42 flies up and down with the
// estimator's throttle; the specific thrust measured along body z feeds the estimator.
TEST(HoverThrottle, ConvergesToTheVehiclesHoverThrottle) {
  sim::VehicleOptions vehicle;
  sim::Quadrotor quad(vehicle);
  VehicleState x0;
  x0.T_WB.p = Eigen::Vector3d(0, 0, 5);
  quad.Reset(x0);
  constexpr double kTrueHover = 0.42;
  HoverThrottleOptions o;
  o.measurement_std_mps2 = 0.2;
  HoverThrottleEstimator estimator(o);
  EXPECT_NEAR(estimator.hover_throttle(), 0.3, 1e-12);
  const double prior_std = estimator.hover_throttle_std();
  double throttle = estimator.Throttle(kG);
  for (int k = 0; k < 400; ++k) {
    const double t = 0.01 * k;
    RateThrustCommand c;
    c.thrust_n = throttle * vehicle.mass_kg * kG / kTrueHover;
    quad.AdvanceTo(t + 0.01, c);
    const VehicleState& s = quad.state();
    // The specific thrust an accelerometer along z_B measures (drag is along v, not z_B, here).
    const Eigen::Vector3d z_B = s.T_WB.q * Eigen::Vector3d::UnitZ();
    const double specific = (s.a_WB_W - kGravityW + vehicle.drag_per_s * s.v_WB_W).dot(z_B);
    // The thrust the vehicle had reached at the end of the step (first-order loop) per throttle.
    EXPECT_TRUE(estimator.Update(quad.thrust_n() / (vehicle.mass_kg * kG / kTrueHover), specific));
    // Ask for g plus a gentle vertical excitation, kept near the start height.
    const double accel = kG + 1.5 * std::sin(2.0 * t) - 2.0 * (s.T_WB.p.z() - 5.0) - 1.0 * s.v_WB_W.z();
    throttle = estimator.Throttle(accel);
  }
  EXPECT_NEAR(estimator.hover_throttle(), kTrueHover, 0.01);
  EXPECT_LT(estimator.hover_throttle_std(), prior_std);
  EXPECT_LT(std::abs(quad.state().T_WB.p.z() - 5.0), 1.0);
  EXPECT_FALSE(estimator.Update(kNaN, 9.0));
  EXPECT_FALSE(estimator.Update(0.001, 9.0));  // below min_throttle: no information
  EXPECT_EQ(estimator.Throttle(1e6), o.max_throttle);
  EXPECT_EQ(estimator.Throttle(-5.0), o.min_throttle);
  estimator.Reset();
  EXPECT_NEAR(estimator.hover_throttle(), 0.3, 1e-12);
}

TEST(Flatness, RejectsInvalidOptions) {
  FlatnessOptions f;
  f.mass_kg = 0.0;
  EXPECT_NE(f.Validate().message().find("mass_kg"), std::string::npos);
  HoverThrottleOptions h;
  h.min_throttle = 0.9;
  h.max_throttle = 0.5;
  EXPECT_NE(h.Validate().message().find("min_throttle must be < max_throttle"), std::string::npos);
  h = HoverThrottleOptions{};
  h.initial_hover_throttle = 1.5;
  EXPECT_NE(h.Validate().message().find("initial_hover_throttle"), std::string::npos);
  EXPECT_THROW(HoverThrottleEstimator bad(h), Error);
}

}  // namespace
}  // namespace dynfly::control

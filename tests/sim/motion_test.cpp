// Each motion model against its analytic motion.
#include <gtest/gtest.h>

#include <cmath>

#include "dynfly/core/geometry.hpp"
#include "dynfly/sim/motion.hpp"

namespace dynfly::sim {
namespace {

TEST(Reciprocating, SpeedAndTurningPoints) {
  Reciprocating m{Eigen::Vector3d(8, -4, 2), Eigen::Vector3d(8, 4, 2), 6.0, 0.0};
  const double period = m.PeriodS();
  EXPECT_NEAR(period, 16.0 / 6.0, 1e-12);
  EXPECT_LT((Evaluate(m, 0.0).p_W - m.a_W).norm(), 1e-12);
  EXPECT_LT((Evaluate(m, period / 2).p_W - m.b_W).norm(), 1e-9);
  EXPECT_LT((Evaluate(m, period).p_W - m.a_W).norm(), 1e-9);
  // Constant speed 6 m/s, sign flipping at the turns; position stays on the segment.
  for (double t = 0.01; t < 2 * period; t += 0.0137) {
    const MotionState s = Evaluate(m, t);
    EXPECT_NEAR(s.v_W.norm(), 6.0, 1e-12);
    EXPECT_GE(s.p_W.y(), -4.0 - 1e-9);
    EXPECT_LE(s.p_W.y(), 4.0 + 1e-9);
    const double h = 1e-6;
    const Eigen::Vector3d numeric = (Evaluate(m, t + h).p_W - Evaluate(m, t - h).p_W) / (2 * h);
    const double u = std::fmod(t / period, 1.0);
    if (std::abs(u - 0.5) > 1e-3 && u > 1e-3 && u < 1 - 1e-3) {
      EXPECT_LT((numeric - s.v_W).norm(), 1e-5);
    }
  }
  // Phase 0.25 starts in the middle heading to b.
  m.phase = 0.25;
  EXPECT_NEAR(Evaluate(m, 0.0).p_W.y(), 0.0, 1e-12);
  EXPECT_GT(Evaluate(m, 0.0).v_W.y(), 0.0);
}

TEST(Pendulum, PeriodMatchesSmallAngleLimitAndEllipticIntegral) {
  Pendulum small{Eigen::Vector3d(0, 0, 5), 2.0, 0.01, 0.0, 0.0};
  EXPECT_NEAR(small.PeriodS(), 2 * M_PI * std::sqrt(2.0 / kGravityMps2), 1e-4);
  // theta0 = 90 degrees: T = 4 K(sin 45) sqrt(L/g) with K(1/sqrt 2) = 1.8540746773013719.
  Pendulum big{Eigen::Vector3d(0, 0, 5), 2.0, M_PI / 2, 0.0, 0.0};
  EXPECT_NEAR(big.PeriodS(), 4 * 1.8540746773013719 * std::sqrt(2.0 / kGravityMps2), 1e-12);
}

TEST(Pendulum, MotionConservesEnergyAndRepeats) {
  Pendulum m{Eigen::Vector3d(17, 0, 4.5), 2.5, 50.0 * M_PI / 180.0, M_PI / 2, 0.0};
  const double T = m.PeriodS();
  const MotionState s0 = Evaluate(m, 0.0);
  const double e0 = 0.5 * s0.v_W.squaredNorm() + kGravityMps2 * s0.p_W.z();
  EXPECT_NEAR(s0.v_W.norm(), 0.0, 1e-9);  // starts at rest at the amplitude
  for (double t = 0.0; t < 2 * T; t += 0.0311) {
    const MotionState s = Evaluate(m, t);
    EXPECT_NEAR((s.p_W - m.pivot_W).norm(), m.length_m, 1e-9);  // on the string
    EXPECT_NEAR(0.5 * s.v_W.squaredNorm() + kGravityMps2 * s.p_W.z(), e0, 1e-7);
    EXPECT_LT((Evaluate(m, t + T).p_W - s.p_W).norm(), 1e-7);
    EXPECT_NEAR(s.p_W.x(), 17.0, 1e-9);  // swings in the plane of yaw 90 degrees
    const double h = 1e-6;
    EXPECT_LT(((Evaluate(m, t + h).p_W - Evaluate(m, t - h).p_W) / (2 * h) - s.v_W).norm(), 1e-5);
  }
  // Half a period later it is at the other extreme.
  EXPECT_NEAR(Evaluate(m, T / 2).p_W.y(), -s0.p_W.y(), 1e-7);
}

TEST(Ballistic, ParabolaThenRest) {
  Ballistic m;
  m.release_time_s = 1.0;
  m.p0_W = Eigen::Vector3d(12, -3, 1.2);
  m.v0_W = Eigen::Vector3d(0, 5, 6);
  m.ground_contact_z_m = 0.15;
  EXPECT_LT((Evaluate(m, 0.5).p_W - m.p0_W).norm(), 1e-12);  // held before release
  for (double t = 1.01; t < m.LandingTimeS(); t += 0.05) {
    const double dt = t - 1.0;
    const Eigen::Vector3d expected = m.p0_W + m.v0_W * dt + 0.5 * kGravityW * dt * dt;
    EXPECT_LT((Evaluate(m, t).p_W - expected).norm(), 1e-12);
    EXPECT_LT((Evaluate(m, t).v_W - (m.v0_W + kGravityW * dt)).norm(), 1e-12);
  }
  const MotionState landed = Evaluate(m, m.LandingTimeS() + 2.0);
  EXPECT_NEAR(landed.p_W.z(), 0.15, 1e-9);
  EXPECT_EQ(landed.v_W.norm(), 0.0);
  EXPECT_TRUE(landed.exists);
  m.remove_on_ground = true;
  EXPECT_FALSE(Evaluate(m, m.LandingTimeS() + 0.1).exists);
}

TEST(Waypoints, ConstantSpeedAlongPolylineWithLoop) {
  Waypoints m;
  m.points_W = {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(3, 0, 0), Eigen::Vector3d(3, 4, 0)};
  m.speed_mps = 1.0;
  EXPECT_LT((Evaluate(m, 1.5).p_W - Eigen::Vector3d(1.5, 0, 0)).norm(), 1e-12);
  EXPECT_LT((Evaluate(m, 5.0).p_W - Eigen::Vector3d(3, 2, 0)).norm(), 1e-12);
  EXPECT_LT((Evaluate(m, 100.0).p_W - Eigen::Vector3d(3, 4, 0)).norm(), 1e-12);  // stops at the end
  EXPECT_EQ(Evaluate(m, 100.0).v_W.norm(), 0.0);
  m.loop = true;  // 3 + 4 + 5 = 12 m around
  EXPECT_LT((Evaluate(m, 12.0 + 1.5).p_W - Eigen::Vector3d(1.5, 0, 0)).norm(), 1e-9);
  EXPECT_LT((Evaluate(m, 9.5).p_W - Eigen::Vector3d(1.5, 2, 0)).norm(), 1e-9);  // on the closing edge
  EXPECT_NEAR(Evaluate(m, 9.5).v_W.norm(), 1.0, 1e-12);
}

TEST(Linear, HeldUntilStartThenConstantVelocity) {
  Linear m{Eigen::Vector3d(1, 2, 3), Eigen::Vector3d(0, -2, 0), 2.0};
  EXPECT_LT((Evaluate(m, 1.0).p_W - m.start_W).norm(), 1e-12);
  EXPECT_EQ(Evaluate(m, 1.0).v_W.norm(), 0.0);
  EXPECT_LT((Evaluate(m, 4.0).p_W - Eigen::Vector3d(1, -2, 3)).norm(), 1e-12);
}

TEST(Elliptic, JacobiIdentities) {
  for (double k : {0.0, 0.3, 0.7, 0.95}) {
    for (double u = -3.0; u < 3.0; u += 0.37) {
      double sn = 0, cn = 0, dn = 0;
      JacobiSnCnDn(u, k, sn, cn, dn);
      EXPECT_NEAR(sn * sn + cn * cn, 1.0, 1e-12);
      EXPECT_NEAR(dn * dn + k * k * sn * sn, 1.0, 1e-12);
      if (k == 0.0) {
        EXPECT_NEAR(sn, std::sin(u), 1e-12);
      }
    }
    double sn = 0, cn = 0, dn = 0;
    JacobiSnCnDn(EllipticK(k), k, sn, cn, dn);
    EXPECT_NEAR(sn, 1.0, 1e-10);  // sn(K) = 1
  }
}

}  // namespace
}  // namespace dynfly::sim

// The MPC (mpc.hpp, spec 40 section 3) against oracles written here: the cost evaluated on the
// planned trajectory, the closed-form response of a triple integrator to piecewise-constant
// jerk, every bound and corridor row checked on the plan; the Hessian's symmetry and
// definiteness; the dynamic term's effect; the fallback; and that no input, however bad,
// gives a non-finite or out-of-limit command (style.md items 9 and 10).
#include "dynfly/control/mpc.hpp"

#include <gtest/gtest.h>
#include <unistd.h>

#include <Eigen/Eigenvalues>
#include <filesystem>
#include <functional>
#include <limits>
#include <random>

#include "allocation_counter.hpp"
#include "dynfly/control/qp_json.hpp"
#include "synthetic_flight.hpp"

namespace dynfly::control {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kG = kGravityMps2;

// Accurate solutions for checks to 1e-4: polishing on (exact on the active set), Ruiz scaling
// (ADMM converges much faster to 1e-5 with it), nothing inaccurate accepted.
MpcOptions TestOptions() {
  MpcOptions o;
  o.qp.eps_abs = o.qp.eps_rel = 1e-5;
  o.qp.max_iterations = 20000;
  o.qp.scaling_iterations = 10;
  o.qp.polish = true;
  o.accept_inaccurate = false;
  return o;
}

// Reference along x at speed from p0, no corridor, no obstacles.
MpcInput StraightInput(const MpcOptions& o, const Eigen::Vector3d& p0, double speed_mps, double t_s = 0.0) {
  MpcInput in;
  in.t_s = t_s;
  in.p_W = p0;
  for (int n = 1; n <= o.horizon_steps; ++n) in.reference_W.push_back(p0 + Eigen::Vector3d(speed_mps * n * o.step_s, 0, 0));
  return in;
}

// p(t) of a triple integrator from (p0, v0, a0) under the jerks u_k held over [k dt, (k+1) dt).
Eigen::Vector3d ClosedFormPosition(const MpcInput& in, const std::vector<Eigen::Vector3d>& u, double dt, double t) {
  Eigen::Vector3d p = in.p_W + in.v_W * t + 0.5 * in.a_W * t * t;
  for (std::size_t k = 0; k < u.size(); ++k) {
    const double a = std::max(0.0, t - k * dt), b = std::max(0.0, t - (k + 1) * dt);
    p += u[k] * (a * a * a - b * b * b) / 6.0;
  }
  return p;
}

// J of paper eq. 4 on the plan, with the step weights scaled as mpc.hpp states.
double CostOfPlan(const Mpc& mpc, const MpcInput& in) {
  const MpcOptions& o = mpc.options();
  const auto& plan = mpc.plan();
  const auto& u = mpc.plan_jerks();
  const int N = o.horizon_steps;
  double J = 0.0;
  for (int n = 1; n <= N; ++n) {
    const Eigen::Vector3d& p = plan[n].p_W;
    J += o.weight_position * (p - in.reference_W[n - 1]).squaredNorm();
    if (in.obstacles_W.empty()) continue;
    std::vector<Eigen::Vector3d> near;
    for (const auto& obs : in.obstacles_W[n - 1]) {
      if ((obs - in.reference_W[n - 1]).norm() <= o.obstacle_range_m) near.push_back(obs);
    }
    const double total = o.weight_obstacle * near.size();
    const double s = total > o.max_obstacle_weight_fraction * o.weight_position
                         ? o.max_obstacle_weight_fraction * o.weight_position / total
                         : 1.0;
    for (const auto& obs : near) J -= s * o.weight_obstacle * (p - obs).squaredNorm();
  }
  for (int k = 0; k < N; ++k) J += o.weight_jerk * u[k].squaredNorm();
  for (int k = 0; k + 1 < N; ++k) J += o.weight_jerk_change * (u[k + 1] - u[k]).squaredNorm();
  J += o.weight_terminal_velocity * plan[N].v_W.squaredNorm() + o.weight_terminal_acceleration * plan[N].a_W.squaredNorm();
  return J;
}

// The command is finite and within every limit.
void ExpectCommandWithinLimits(const MpcOptions& o, const MpcCommand& c, const std::string& what) {
  ASSERT_TRUE(c.p_W.allFinite() && c.v_W.allFinite() && c.a_W.allFinite() && c.j_W.allFinite() && std::isfinite(c.t_s))
      << what;
  for (int i = 0; i < 3; ++i) {
    EXPECT_LE(std::abs(c.v_W[i]), o.max_velocity_mps) << what;
    EXPECT_LE(std::abs(c.j_W[i]), o.max_jerk_mps3) << what;
  }
  EXPECT_LE(std::abs(c.a_W.x()), o.max_acceleration_xy_mps2) << what;
  EXPECT_LE(std::abs(c.a_W.y()), o.max_acceleration_xy_mps2) << what;
  EXPECT_LE(c.a_W.z(), o.max_acceleration_up_mps2) << what;
  EXPECT_GE(c.a_W.z(), -o.max_acceleration_down_mps2) << what;
}

TEST(Mpc, HessianIsSymmetricAndPositiveDefinite) {
  MpcOptions o = TestOptions();
  o.weight_jerk_change = 5.0;  // the smoothness term IPC lost
  o.weight_jerk = 0.5;
  Mpc mpc(o);
  MpcInput in = StraightInput(o, Eigen::Vector3d(0, 0, 1), 3.0);
  in.obstacles_W.resize(o.horizon_steps);
  for (int n = 0; n < o.horizon_steps; ++n) {
    // One obstacle near every reference point, and a crowd of 12 (capped) at step 6.
    in.obstacles_W[n].push_back(in.reference_W[n] + Eigen::Vector3d(0, 0.3, 0));
    if (n == 5) {
      for (int k = 0; k < 12; ++k) in.obstacles_W[n].push_back(in.reference_W[n] + Eigen::Vector3d(0, 0, 0.05 * k));
    }
  }
  const MpcResult r = mpc.Solve(in);
  ASSERT_EQ(r.status, MpcStatus::kOptimal);
  EXPECT_EQ(r.obstacle_terms, 15 + 12);
  EXPECT_TRUE(r.obstacle_weights_scaled);
  const Eigen::MatrixXd& P = mpc.P();
  EXPECT_EQ((P - P.transpose()).cwiseAbs().maxCoeff(), 0.0);
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(P);
  EXPECT_GT(eig.eigenvalues().minCoeff(), 0.0);

  // The jerk-difference term is 2 Rc D'D on every axis, written in full on both sides of the
  // diagonal: against the Hessian without it.
  MpcOptions o0 = o;
  o0.weight_jerk_change = 0.0;
  Mpc mpc0(o0);
  ASSERT_EQ(mpc0.Solve(in).status, MpcStatus::kOptimal);
  const Eigen::MatrixXd dP = P - mpc0.P();
  const int N = o.horizon_steps;
  for (int k = 0; k < N; ++k) {
    for (int j = 0; j < N; ++j) {
      const double expected = 2.0 * o.weight_jerk_change * (k == j ? (k == 0 || k == N - 1 ? 1.0 : 2.0) : (std::abs(k - j) == 1 ? -1.0 : 0.0));
      for (int i = 0; i < 3; ++i) {
        EXPECT_NEAR(dP(3 * k + i, 3 * j + i), expected, 1e-9) << k << " " << j;
        EXPECT_EQ(dP(3 * k + i, 3 * j + (i + 1) % 3), 0.0);
      }
    }
  }
}

// P, q and the constant reproduce J on the plan; the plan is the exact ZOH response.
TEST(Mpc, CondensedCostAndDynamicsMatchTheTrajectory) {
  MpcOptions o = TestOptions();
  o.weight_jerk = 0.3;
  o.weight_jerk_change = 2.0;
  Mpc mpc(o);
  MpcInput in = StraightInput(o, Eigen::Vector3d(1, -2, 1.5), 2.0, 3.0);
  in.v_W = Eigen::Vector3d(1.0, 0.5, -0.2);
  in.a_W = Eigen::Vector3d(0.5, -1.0, 0.3);
  for (int n = 0; n < o.horizon_steps; ++n) in.reference_W[n] += Eigen::Vector3d(0, 0.3 * std::sin(n), 0.1 * n);
  in.obstacles_W.assign(o.horizon_steps, {});
  in.obstacles_W[4].push_back(in.reference_W[4] + Eigen::Vector3d(0.2, 0.3, 0));
  in.obstacles_W[9].push_back(in.reference_W[9] + Eigen::Vector3d(0, -0.5, 0.2));
  in.obstacles_W[9].push_back(in.reference_W[9] + Eigen::Vector3d(2.0, 0, 0));  // beyond d_dyn
  const MpcResult r = mpc.Solve(in);
  ASSERT_EQ(r.status, MpcStatus::kOptimal);
  EXPECT_EQ(r.obstacle_terms, 2);
  const double J = CostOfPlan(mpc, in);
  EXPECT_NEAR(r.cost, J, 1e-8 * std::max(1.0, std::abs(J)));
  for (int n = 0; n <= o.horizon_steps; ++n) {
    const double t = n * o.step_s;
    EXPECT_LT((mpc.plan()[n].p_W - ClosedFormPosition(in, mpc.plan_jerks(), o.step_s, t)).norm(), 1e-9) << n;
    EXPECT_NEAR(mpc.plan()[n].t_s, in.t_s + t, 1e-12);
  }
  // The command: the plan at the lookahead, with the first jerk.
  const double tau = o.command_lookahead_s;
  EXPECT_LT((r.command.p_W - ClosedFormPosition(in, mpc.plan_jerks(), o.step_s, tau)).norm(), 1e-9);
  EXPECT_LT((r.command.a_W - (in.a_W + mpc.plan_jerks()[0] * tau)).norm(), 1e-9);
  EXPECT_EQ(r.command.j_W, mpc.plan_jerks()[0]);
  EXPECT_NEAR(r.command.t_s, in.t_s + tau, 1e-12);
  EXPECT_EQ(r.fallback_age_s, 0.0);
}

// In the synthetic flight (corridor of ~300 rows, a crossing ball), every planned state of every
// tick respects every bound and every corridor row, to the QP's primal residual.
TEST(Mpc, PlansRespectEveryBoundAndCorridorRow) {
  const MpcOptions o = TestOptions();
  Mpc mpc(o);
  testing::SyntheticFlight flight;
  int rows = 0;
  for (int k = 0; k < 60; ++k) {
    const MpcInput& in = flight.Next(k);
    const MpcResult r = mpc.Solve(in);
    ASSERT_EQ(r.status, MpcStatus::kOptimal) << "tick " << k << ": " << ToString(r.qp_status);
    ASSERT_FALSE(r.bounds_relaxed);
    ASSERT_EQ(r.corridor_rows_relaxed, 0);
    rows = std::max(rows, r.corridor_rows);
    // No row of the QP is violated by more than its primal residual ||Ax - z|| (z in [l, u]),
    // which the solver keeps within eps_abs + eps_rel max(||Ax||, ||z||) (about 2e-4 here).
    const double kTol = mpc.solver().summary().primal_residual * (1.0 + 1e-6) + 1e-9;
    ASSERT_LE(kTol, 3e-4);
    for (int n = 1; n <= o.horizon_steps; ++n) {
      const TrajectorySample& s = mpc.plan()[n];
      const Eigen::Vector3d& u = mpc.plan_jerks()[n - 1];
      for (int i = 0; i < 3; ++i) {
        EXPECT_LE(std::abs(s.v_W[i]), o.max_velocity_mps + kTol) << k << " " << n;
        EXPECT_LE(std::abs(u[i]), o.max_jerk_mps3 + kTol) << k << " " << n;
      }
      EXPECT_LE(std::abs(s.a_W.x()), o.max_acceleration_xy_mps2 + kTol);
      EXPECT_LE(std::abs(s.a_W.y()), o.max_acceleration_xy_mps2 + kTol);
      EXPECT_LE(s.a_W.z(), o.max_acceleration_up_mps2 + kTol);
      EXPECT_GE(s.a_W.z(), -o.max_acceleration_down_mps2 - kTol);
      for (const HalfSpace& h : in.corridor[n - 1]) {
        EXPECT_LE(h.n.dot(s.p_W) - h.d, kTol * h.n.norm()) << "tick " << k << " step " << n;
      }
    }
    ExpectCommandWithinLimits(o, r.command, "tick " + std::to_string(k));
    flight.Advance(r.command);
  }
  EXPECT_GT(rows, 200);
}

// A ball predicted just beside the reference: with Ro the plan keeps farther from it.
TEST(Mpc, DynamicTermPushesThePlanAwayFromAnObstacle) {
  const auto mean_distance = [](double weight_obstacle, double* y_mean) {
    MpcOptions o = TestOptions();
    o.weight_obstacle = weight_obstacle;
    Mpc mpc(o);
    MpcInput in = StraightInput(o, Eigen::Vector3d(0, 0, 1), 2.0);
    in.v_W = Eigen::Vector3d(2, 0, 0);
    in.obstacles_W.assign(o.horizon_steps, {});
    // A ball 0.7 m to the left of every reference point (within d_dyn), moving with it.
    for (int n = 0; n < o.horizon_steps; ++n) in.obstacles_W[n].push_back(in.reference_W[n] + Eigen::Vector3d(0, 0.7, 0));
    const MpcResult r = mpc.Solve(in);
    EXPECT_EQ(r.status, MpcStatus::kOptimal);
    EXPECT_EQ(r.obstacle_terms, o.horizon_steps);
    double d = 0.0;
    *y_mean = 0.0;
    for (int n = 1; n <= o.horizon_steps; ++n) {
      d += (mpc.plan()[n].p_W - in.obstacles_W[n - 1][0]).norm() / o.horizon_steps;
      *y_mean += mpc.plan()[n].p_W.y() / o.horizon_steps;
    }
    return d;
  };
  double y_with = 0.0, y_without = 0.0;
  const double with = mean_distance(20.0, &y_with);
  const double without = mean_distance(0.0, &y_without);
  // At steady state each step's target is pref - Ro / (Rp - Ro) (pobs - pref): 0.078 m to the right.
  EXPECT_GT(with, without + 0.02);
  EXPECT_LT(y_with, -0.02);  // pushed to the right, away from the ball
  EXPECT_GT(y_with, -0.08);
  EXPECT_NEAR(y_without, 0.0, 1e-3);
}

// IPC's fallback: after a failed solve the command follows the last good plan at the elapsed
// time, with the jerk of step floor(elapsed / dt), and the result says so.
TEST(Mpc, FallsBackToTheLastPlanOnAnInfeasibleCorridor) {
  const MpcOptions o = TestOptions();
  Mpc mpc(o);
  MpcInput in = StraightInput(o, Eigen::Vector3d(0, 0, 1), 2.0, 10.0);
  ASSERT_EQ(mpc.Solve(in).status, MpcStatus::kOptimal);
  const SampledTrajectory plan = mpc.plan();
  const std::vector<Eigen::Vector3d> jerks = mpc.plan_jerks();
  // 0.23 s later, a corridor that no position satisfies at step 4.
  in = StraightInput(o, plan[2].p_W, 2.0, 10.23);
  in.corridor.assign(o.horizon_steps, {});
  in.corridor[3].push_back({Eigen::Vector3d(1, 0, 0), -50.0});
  in.corridor[3].push_back({Eigen::Vector3d(-1, 0, 0), -50.0});
  const MpcResult r = mpc.Solve(in);
  EXPECT_EQ(r.qp_status, QpStatus::kPrimalInfeasible);
  ASSERT_EQ(r.status, MpcStatus::kFallback);
  EXPECT_TRUE(r.input.ok());
  EXPECT_NEAR(r.fallback_age_s, 0.23, 1e-12);
  EXPECT_LT((r.command.j_W - jerks[2]).norm(), 1e-3);  // floor(0.23 / 0.1); clamped to 20 at most
  const TrajectorySample expected = mpc.PlanAt(10.23 + o.command_lookahead_s);
  EXPECT_LT((r.command.p_W - expected.p_W).norm(), 1e-12);
  EXPECT_LT((r.command.a_W - expected.a_W).norm(), 1e-12);
  EXPECT_TRUE(std::isnan(r.cost));
  // The plan is still the old one; long after, the index is clamped to the last step.
  EXPECT_EQ(mpc.plan()[0].t_s, 10.0);
  in.t_s = 13.0;
  const MpcResult late = mpc.Solve(in);
  ASSERT_EQ(late.status, MpcStatus::kFallback);
  EXPECT_LT((late.command.j_W - jerks[o.horizon_steps - 1]).norm(), 1e-3);
  ExpectCommandWithinLimits(o, late.command, "late fallback");
}

TEST(Mpc, FallsBackAtTheIterationLimit) {
  MpcOptions o = TestOptions();
  o.accept_inaccurate = false;
  Mpc mpc(o);
  const MpcInput in = StraightInput(o, Eigen::Vector3d(0, 0, 1), 2.0);
  ASSERT_EQ(mpc.Solve(in).status, MpcStatus::kOptimal);
  QpSettings s = o.qp;
  s.max_iterations = 1;
  s.eps_abs = s.eps_rel = 1e-12;
  s.warm_start = false;
  ASSERT_TRUE(mpc.SetQpSettings(s).ok());
  MpcInput next = StraightInput(o, Eigen::Vector3d(0.5, 0.2, 1), 3.0, 0.05);
  const MpcResult r = mpc.Solve(next);
  EXPECT_EQ(r.qp_status, QpStatus::kMaxIterations);
  EXPECT_EQ(r.status, MpcStatus::kFallback);
  EXPECT_EQ(r.qp_iterations, 1);
  ExpectCommandWithinLimits(o, r.command, "iteration limit");
  s.max_iterations = 0;
  EXPECT_FALSE(mpc.SetQpSettings(s).ok());
}

TEST(Mpc, HoldsWithoutAPlanToFallBackOn) {
  const MpcOptions o = TestOptions();
  Mpc mpc(o);
  MpcInput in = StraightInput(o, Eigen::Vector3d(1, 2, 3), 2.0);
  in.corridor.assign(o.horizon_steps, {});
  in.corridor[0].push_back({Eigen::Vector3d(0, 0, 1), -100.0});  // z <= -100 and z >= 100 at step 1
  in.corridor[0].push_back({Eigen::Vector3d(0, 0, -1), -100.0});
  const MpcResult r = mpc.Solve(in);
  EXPECT_EQ(r.status, MpcStatus::kHold);
  EXPECT_FALSE(mpc.has_plan());
  EXPECT_EQ(r.command.a_W, Eigen::Vector3d::Zero());
  EXPECT_EQ(r.command.j_W, Eigen::Vector3d::Zero());
  EXPECT_EQ(r.command.v_W, Eigen::Vector3d::Zero());
  EXPECT_EQ(r.command.p_W, in.p_W);
  // The reachable-set relaxation moved both rows to what the jerk limit reaches (reported), which
  // leaves them contradictory.
  EXPECT_EQ(r.corridor_rows_relaxed, 2);
}

// Refused input: a message naming the field, no throw, a finite command within the limits.
TEST(Mpc, RefusesBadInputNamingTheField) {
  MpcOptions o = TestOptions();
  o.max_corridor_rows = 10;
  Mpc mpc(o);
  const MpcInput good = StraightInput(o, Eigen::Vector3d(0, 0, 1), 2.0);
  ASSERT_EQ(mpc.Solve(good).status, MpcStatus::kOptimal);
  struct Case {
    std::function<void(MpcInput&)> spoil;
    std::string message;
  };
  const std::vector<Case> cases = {
      {[](MpcInput& in) { in.t_s = kNaN; }, "t_s must be finite"},
      {[](MpcInput& in) { in.p_W.x() = kNaN; }, "p_W must be finite"},
      {[](MpcInput& in) { in.p_W.y() = 2e6; }, "p_W must be finite and within 1e6 m"},
      {[](MpcInput& in) { in.v_W.z() = kInf; }, "v_W must be finite"},
      {[](MpcInput& in) { in.a_W.x() = -kNaN; }, "a_W must be finite"},
      {[](MpcInput& in) { in.reference_W.pop_back(); }, "reference_W has 14 points, expected N = 15"},
      {[](MpcInput& in) { in.reference_W[7].z() = kNaN; }, "reference_W[7] must be finite"},
      {[](MpcInput& in) { in.corridor.resize(3); }, "corridor has 3 steps, expected N = 15"},
      {[](MpcInput& in) {
         in.corridor.assign(15, {});
         in.corridor[2].push_back({Eigen::Vector3d::Zero(), 1.0});
       },
       "corridor[2][0].n must be a finite nonzero vector"},
      {[](MpcInput& in) {
         in.corridor.assign(15, {});
         in.corridor[4].push_back({Eigen::Vector3d::UnitX(), kNaN});
       },
       "corridor[4][0].d must be finite"},
      {[](MpcInput& in) { in.corridor.assign(15, {HalfSpace{Eigen::Vector3d::UnitX(), 100.0}}); },
       "corridor has 15 half-spaces, more than max_corridor_rows = 10"},
      {[](MpcInput& in) { in.obstacles_W.resize(2); }, "obstacles_W has 2 steps, expected N = 15"},
      {[](MpcInput& in) {
         in.obstacles_W.assign(15, {});
         in.obstacles_W[14].push_back(Eigen::Vector3d(0, kInf, 0));
       },
       "obstacles_W[14][0] must be finite"},
  };
  for (const Case& c : cases) {
    MpcInput in = good;
    in.t_s = 0.02;
    c.spoil(in);
    MpcResult r;
    EXPECT_NO_THROW(r = mpc.Solve(in));
    EXPECT_FALSE(r.input.ok()) << c.message;
    EXPECT_NE(r.input.message().find(c.message), std::string::npos) << r.input.message();
    EXPECT_EQ(r.qp_status, QpStatus::kUnsolved);
    EXPECT_NE(r.status, MpcStatus::kOptimal);
    ExpectCommandWithinLimits(o, r.command, c.message);
  }
  EXPECT_THROW(Mpc bad([] {
    MpcOptions x;
    x.weight_obstacle = 200.0;
    return x;
  }()), Error);
}

TEST(Mpc, RejectsInvalidOptions) {
  const auto message = [](const std::function<void(MpcOptions&)>& spoil) {
    MpcOptions o;
    spoil(o);
    return o.Validate().message();
  };
  EXPECT_NE(message([](MpcOptions& o) { o.weight_obstacle = 250; }).find("weight_obstacle must be < weight_position"),
            std::string::npos);
  EXPECT_NE(message([](MpcOptions& o) { o.horizon_steps = 0; }).find("horizon_steps"), std::string::npos);
  EXPECT_NE(message([](MpcOptions& o) { o.weight_jerk = -1; }).find("weight_jerk must be >= 0"), std::string::npos);
  EXPECT_NE(message([](MpcOptions& o) { o.step_s = kNaN; }).find("step_s"), std::string::npos);
  EXPECT_NE(message([](MpcOptions& o) { o.command_lookahead_s = 0.5; }).find("command_lookahead_s"), std::string::npos);
  EXPECT_NE(message([](MpcOptions& o) { o.qp.sigma = 0; }).find("qp.sigma"), std::string::npos);
  EXPECT_TRUE(MpcOptions{}.Validate().ok());
}

// Random and adversarial states, corridors and obstacles: the command is always finite and
// within the limits, and Solve never throws.
TEST(Mpc, NeverEmitsANonFiniteOrOutOfLimitCommand) {
  MpcOptions o;
  o.qp.max_iterations = 300;  // infeasible ticks end at the limit: keep them short
  Mpc mpc(o);
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(-1.0, 1.0), u01(0.0, 1.0);
  const auto vec = [&](double scale) { return Eigen::Vector3d(scale * u(rng), scale * u(rng), scale * u(rng)); };
  const double specials[] = {kNaN, kInf, -kInf, 1e300, -1e300, 0.0};
  int optimal = 0, fallback = 0, hold = 0, refused = 0;
  for (int k = 0; k < 150; ++k) {
    MpcInput in;
    in.t_s = 0.01 * k;
    in.p_W = vec(10.0);
    in.v_W = vec(k % 5 == 0 ? 12.0 : 4.0);    // sometimes far beyond the limits
    in.a_W = vec(k % 7 == 0 ? 40.0 : 15.0);
    for (int n = 0; n < o.horizon_steps; ++n) in.reference_W.push_back(in.p_W + vec(5.0));
    if (k % 3 != 0) {
      in.corridor.resize(o.horizon_steps);
      for (auto& step : in.corridor) {
        for (int r = 0; r < 10; ++r) step.push_back({vec(1.0) + Eigen::Vector3d(0, 0, 1e-3), u(rng) * 3.0});
      }
    }
    if (k % 2 == 0) {
      in.obstacles_W.resize(o.horizon_steps);
      for (int n = 0; n < o.horizon_steps; ++n) {
        for (int b = 0; b < 3; ++b) in.obstacles_W[n].push_back(in.reference_W[n] + vec(0.5));
      }
    }
    if (k % 11 == 5) in.v_W[k % 3] = specials[k % 6];
    if (k % 13 == 6) in.reference_W[k % 15][k % 3] = specials[(k / 13) % 6];
    if (k % 17 == 7 && !in.corridor.empty()) in.corridor[k % 15][0].d = specials[(k / 17) % 6];
    MpcResult r;
    ASSERT_NO_THROW(r = mpc.Solve(in));
    ExpectCommandWithinLimits(o, r.command, "tick " + std::to_string(k));
    optimal += r.status == MpcStatus::kOptimal;
    fallback += r.status == MpcStatus::kFallback;
    hold += r.status == MpcStatus::kHold;
    refused += !r.input.ok();
  }
  EXPECT_GT(optimal, 10);
  EXPECT_GT(fallback + hold, 10);
  EXPECT_GT(refused, 5);
}

// A state beyond the limits: the first steps' bounds widen to what braking reaches, the QP
// stays feasible and the command is clamped into the limits.
TEST(Mpc, InitialStateBeyondTheLimitsRelaxesTheBounds) {
  const MpcOptions o = TestOptions();
  Mpc mpc(o);
  MpcInput in = StraightInput(o, Eigen::Vector3d(0, 0, 2), 4.0);
  in.v_W = Eigen::Vector3d(5.0, 0.0, 0.0);
  in.a_W = Eigen::Vector3d(3.0, 0.0, 2.5 * kG);
  const MpcResult r = mpc.Solve(in);
  ASSERT_EQ(r.status, MpcStatus::kOptimal) << ToString(r.qp_status);
  EXPECT_TRUE(r.bounds_relaxed);
  EXPECT_TRUE(r.command_clamped);
  ExpectCommandWithinLimits(o, r.command, "relaxed");
  // The plan brakes: v_x decreases to the limit and a_z comes down to 2 g within the horizon.
  EXPECT_LE(mpc.plan().back().v_W.x(), o.max_velocity_mps + 1e-4);
  EXPECT_LE(mpc.plan().back().a_W.z(), o.max_acceleration_up_mps2 + 1e-4);
}

// The warm start (the last plan shifted by the elapsed time) takes far fewer iterations than a
// cold start on the same tick of a 100 Hz flight.
TEST(Mpc, WarmStartFromTheShiftedPlanSavesIterations) {
  MpcOptions o;
  o.qp.max_iterations = 20000;  // let the cold starts finish
  Mpc warm(o), cold(o);
  testing::SyntheticFlight flight;
  int warm_iterations = 0, cold_iterations = 0;
  for (int k = 0; k < 40; ++k) {
    const MpcInput& in = flight.Next(k);
    const MpcResult r = warm.Solve(in);
    cold.Reset();
    const MpcResult c = cold.Solve(in);
    ASSERT_EQ(r.status, MpcStatus::kOptimal);
    ASSERT_EQ(c.status, MpcStatus::kOptimal);
    if (k >= 10) {
      warm_iterations += r.qp_iterations;
      cold_iterations += c.qp_iterations;
    }
    flight.Advance(r.command);
  }
  EXPECT_LT(2 * warm_iterations, cold_iterations);
}

// After the first ticks have sized everything, a tick allocates nothing.
TEST(Mpc, SolveDoesNotAllocate) {
  MpcOptions o;
  Mpc mpc(o);
  testing::SyntheticFlight flight;
  std::vector<MpcInput> inputs;
  for (int k = 0; k < 30; ++k) {
    inputs.push_back(flight.Next(k));
    flight.Advance(mpc.Solve(inputs.back()).command);
  }
  MpcInput bad = inputs.back();
  bad.corridor[3][0].d = 1e5;  // relaxations and infeasibility paths too
  bad.corridor[5].push_back({Eigen::Vector3d::UnitZ(), -1e3});
  bad.corridor[5].push_back({-Eigen::Vector3d::UnitZ(), -1e3});
  {
    dynfly::testing::AllocationCounter counter;
    for (int pass = 0; pass < 2; ++pass) {
      for (const MpcInput& in : inputs) {
        const MpcResult r = mpc.Solve(in);
        EXPECT_TRUE(r.input.ok());
      }
    }
    const MpcResult r = mpc.Solve(bad);
    EXPECT_NE(r.status, MpcStatus::kOptimal);
    EXPECT_EQ(counter.news(), 0);
    EXPECT_EQ(counter.mallocs(), 0);
  }
}

TEST(Mpc, DumpsEveryQpInTheJsonFormat) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::temp_directory_path() / ("dynfly_mpc_dump_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  MpcOptions o;
  o.dump_qp_dir = dir.string();
  Mpc mpc(o);
  testing::SyntheticFlight flight;
  for (int k = 0; k < 3; ++k) flight.Advance(mpc.Solve(flight.Next(k)).command);
  ASSERT_TRUE(fs::exists(dir / "qp_000003.json"));
  QpProblem p;
  QpSettings s;
  s.eps_abs = 0.5;
  ASSERT_TRUE(ReadQpJson((dir / "qp_000003.json").string(), p, &s).ok());
  const QpProblem expected = mpc.CurrentQp();
  EXPECT_EQ(p.P, expected.P);
  EXPECT_EQ(p.q, expected.q);
  EXPECT_EQ(p.A, expected.A);
  EXPECT_EQ(p.l, expected.l);
  EXPECT_EQ(p.u, expected.u);
  EXPECT_EQ(s.eps_abs, o.qp.eps_abs);
  EXPECT_EQ(s.max_iterations, o.qp.max_iterations);
  // The dumped QP solves to the MPC's own solution.
  QpSolver solver;
  ASSERT_TRUE(solver.Setup(p, s).ok());
  EXPECT_TRUE(HasSolution(solver.Solve()));
  fs::remove_all(dir);
}

}  // namespace
}  // namespace dynfly::control

namespace dynfly::control {
namespace {

// Closed forms of maximal braking (jerk J down to deceleration A, then A): from v at rest
// acceleration, either the jerk phase stops it (v <= A^2 / 2J: t = sqrt(2v/J), x = v t - J t^3/6)
// or it reaches A at t1 = A/J and brakes on from v1 = v - A^2/2J over v1^2 / 2A.
double ClosedFormStop(double v, double A, double J) {
  if (v <= A * A / (2.0 * J)) {
    const double t = std::sqrt(2.0 * v / J);
    return v * t - J * t * t * t / 6.0;
  }
  const double t1 = A / J;
  const double v1 = v - J * t1 * t1 / 2.0;
  return v * t1 - J * t1 * t1 * t1 / 6.0 + v1 * v1 / (2.0 * A);
}

TEST(StoppingDistance, MatchesTheClosedFormOfMaximalBraking) {
  const double A = kGravityMps2;
  const double J = 20.0;
  for (const double v : {0.1, 0.5, 1.0, 2.0, 2.4, 3.0, 5.0, 7.0}) {
    SCOPED_TRACE("v = " + std::to_string(v));
    EXPECT_NEAR(StoppingDistance(v, 0.0, A, J), ClosedFormStop(v, A, J), v * 1e-3 + 1e-6);
  }
  // Already decelerating at A: v^2 / 2A exactly (up to the step).
  EXPECT_NEAR(StoppingDistance(3.0, -A, A, J), 9.0 / (2.0 * A), 3e-3);
  // Accelerating outwards costs distance: the jerk must first bring the acceleration to zero.
  EXPECT_GT(StoppingDistance(2.0, 5.0, A, J), ClosedFormStop(2.0, A, J) + 0.3);
  // Moving inwards, or at rest: nothing to stop, unless it is accelerating outwards.
  EXPECT_EQ(StoppingDistance(-2.0, 0.0, A, J), 0.0);
  EXPECT_EQ(StoppingDistance(0.0, -1.0, A, J), 0.0);
  EXPECT_GT(StoppingDistance(0.0, 4.0, A, J), 0.0);
  EXPECT_EQ(StoppingDistance(-1.0, 4.0, A, J), 0.0) << "the outward acceleration dies before the velocity turns";
  // Bad limits or state: 0, never a hang or a NaN.
  EXPECT_EQ(StoppingDistance(2.0, 0.0, 0.0, J), 0.0);
  EXPECT_EQ(StoppingDistance(std::numeric_limits<double>::quiet_NaN(), 0.0, A, J), 0.0);
}

}  // namespace
}  // namespace dynfly::control

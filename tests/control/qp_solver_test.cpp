// QpSolver against its contract (qp_solver.hpp): KKT residuals computed here from the problem
// data, known solutions, infeasibility certificates, the refusals of bad input one case each,
// and a solve that must not allocate. The comparison with an independent solver (cvxopt) is in
// qp_reference_test.cpp.
#include "dynfly/control/qp_solver.hpp"

#include <gtest/gtest.h>

#include <random>
#include <string>

#include "../../src/control/dense_kernels.hpp"
#include "allocation_counter.hpp"
#include "random_qp.hpp"

namespace dynfly::control {
namespace {

using testing::CheckKkt;
using testing::kInf;
using testing::QpKind;
using testing::RandomFeasibleQp;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// OSQP's documentation example: the solution is x = (0.3, 0.7), objective 1.88.
QpProblem OsqpExample() {
  QpProblem p;
  p.P.resize(2, 2);
  p.P << 4, 1, 1, 2;
  p.q = Eigen::Vector2d(1, 1);
  p.A.resize(3, 2);
  p.A << 1, 1, 1, 0, 0, 1;
  p.l = Eigen::Vector3d(1, 0, 0);
  p.u = Eigen::Vector3d(1, 0.7, 0.7);
  return p;
}

QpSettings Tight() {
  QpSettings s;
  s.eps_abs = s.eps_rel = 1e-8;
  s.max_iterations = 100000;
  return s;
}

TEST(QpSolver, SolvesOsqpExample) {
  for (bool polish : {false, true}) {
    QpSettings s = Tight();
    s.polish = polish;
    QpSolver solver;
    ASSERT_TRUE(solver.Setup(OsqpExample(), s).ok());
    ASSERT_EQ(solver.Solve(), QpStatus::kSolved);
    EXPECT_NEAR(solver.x()[0], 0.3, 1e-6);
    EXPECT_NEAR(solver.x()[1], 0.7, 1e-6);
    EXPECT_NEAR(solver.summary().objective, 1.88, 1e-6);
    EXPECT_EQ(solver.summary().polished, polish);
    EXPECT_GT(solver.summary().iterations, 0);
    EXPECT_GE(solver.summary().solve_time_us, 0.0);
    // z = Ax projected on [l, u]; y: the equality row and the upper bound of x_2 are active.
    EXPECT_NEAR(solver.z()[0], 1.0, 1e-6);
    EXPECT_GT(solver.y()[2], 0.0);
  }
}

TEST(QpSolver, UnconstrainedQpIsTheLinearSolve) {
  QpProblem p;
  p.P = Eigen::Matrix2d{{3, 1}, {1, 2}};
  p.q = Eigen::Vector2d(-1, 4);
  p.A.resize(0, 2);
  p.l.resize(0);
  p.u.resize(0);
  QpSolver solver;
  ASSERT_TRUE(solver.Setup(p, Tight()).ok());
  ASSERT_EQ(solver.Solve(), QpStatus::kSolved);
  const Eigen::Vector2d expected = -p.P.ldlt().solve(p.q);
  EXPECT_LT((solver.x() - expected).norm(), 1e-6);
}

// KKT residuals of the three kinds of random problems, at tight tolerances and with polishing,
// for several scaling settings.
TEST(QpSolver, RandomProblemsSatisfyKkt) {
  std::mt19937_64 rng(1);
  std::uniform_int_distribution<int> dn(2, 20), dm(0, 40);
  int solved = 0, polished = 0;
  for (int trial = 0; trial < 60; ++trial) {
    const QpKind kind = static_cast<QpKind>(trial % 3);
    const QpProblem p = RandomFeasibleQp(rng, dn(rng), dm(rng), kind);
    QpSettings s = Tight();
    s.polish = trial % 2 == 0;
    s.scaling_iterations = trial % 4 == 1 ? 0 : 10;
    QpSolver solver;
    ASSERT_TRUE(solver.Setup(p, s).ok());
    const QpStatus status = solver.Solve();
    ASSERT_EQ(status, QpStatus::kSolved) << "trial " << trial << ": " << ToString(status);
    ++solved;
    polished += solver.summary().polished;
    const testing::Kkt k = CheckKkt(p, solver.x(), solver.y());
    const double scale = 1.0 + p.q.cwiseAbs().maxCoeff() + p.P.cwiseAbs().maxCoeff();
    EXPECT_LT(k.stationarity, 1e-5 * scale) << "trial " << trial;
    EXPECT_LT(k.infeasibility, 1e-5) << "trial " << trial;
    EXPECT_LT(k.complementarity, 1e-4 * scale) << "trial " << trial;
    EXPECT_LT(k.dual_sign, 1e-5 * scale) << "trial " << trial;
    EXPECT_NEAR(solver.summary().objective, testing::Objective(p, solver.x()), 1e-9 * (1 + std::abs(solver.summary().objective)));
    EXPECT_LE(solver.summary().primal_residual, 1e-6);
  }
  EXPECT_EQ(solved, 60);
  EXPECT_GT(polished, 10);
}

TEST(QpSolver, ScalingDoesNotChangeTheSolution) {
  std::mt19937_64 rng(2);
  QpProblem p = RandomFeasibleQp(rng, 12, 25, QpKind::kStrictlyConvex);
  // Badly scaled rows and columns.
  p.A.row(3) *= 100;
  p.l[3] *= 100;
  p.u[3] *= 100;
  p.P.col(2) *= 10;
  p.P.row(2) *= 10;
  Eigen::VectorXd reference;
  for (int iterations : {0, 1, 10, 25}) {
    QpSettings s = Tight();
    s.eps_abs = s.eps_rel = 1e-6;  // unscaled, 1e-8 takes more than 1e5 iterations here
    s.scaling_iterations = iterations;
    s.polish = true;
    QpSolver solver;
    ASSERT_TRUE(solver.Setup(p, s).ok());
    ASSERT_EQ(solver.Solve(), QpStatus::kSolved) << iterations;
    if (reference.size() == 0) reference = solver.x();
    EXPECT_LT((solver.x() - reference).cwiseAbs().maxCoeff(), 1e-4) << iterations;
  }
}

TEST(QpSolver, EqualityConstrainedLeastSquares) {
  // min |x - c|^2 s.t. sum x = 1: x = c + (1 - sum c) / n.
  const int n = 6;
  QpProblem p;
  p.P = 2.0 * Eigen::MatrixXd::Identity(n, n);
  const Eigen::VectorXd c = Eigen::VectorXd::LinSpaced(n, -1.0, 2.0);
  p.q = -2.0 * c;
  p.A = Eigen::MatrixXd::Ones(1, n);
  p.l = p.u = Eigen::VectorXd::Ones(1);
  QpSolver solver;
  ASSERT_TRUE(solver.Setup(p, Tight()).ok());
  ASSERT_EQ(solver.Solve(), QpStatus::kSolved);
  const Eigen::VectorXd expected = c.array() + (1.0 - c.sum()) / n;
  EXPECT_LT((solver.x() - expected).cwiseAbs().maxCoeff(), 1e-6);
}

TEST(QpSolver, InfiniteBoundsAsHugeNumbers) {
  QpProblem p = OsqpExample();
  p.A.conservativeResize(4, 2);
  p.A.row(3) = Eigen::RowVector2d(1, -1);
  p.l.conservativeResize(4);
  p.u.conservativeResize(4);
  p.l[3] = -1e25;  // both infinite: a loose row
  p.u[3] = kInf;
  QpSolver solver;
  ASSERT_TRUE(solver.Setup(p, Tight()).ok());
  ASSERT_EQ(solver.Solve(), QpStatus::kSolved);
  EXPECT_NEAR(solver.x()[0], 0.3, 1e-6);
  EXPECT_EQ(solver.y()[3], 0.0);
}

TEST(QpSolver, DetectsPrimalInfeasibility) {
  // x1 + x2 = 1 and x1, x2 <= 0.2.
  QpProblem p = OsqpExample();
  p.u = Eigen::Vector3d(1, 0.2, 0.2);
  QpSolver solver;
  ASSERT_TRUE(solver.Setup(p).ok());
  ASSERT_EQ(solver.Solve(), QpStatus::kPrimalInfeasible);
  EXPECT_EQ(solver.summary().objective, kInf);
  // The certificate: A'dy = 0 and u'dy+ + l'dy- < 0.
  const Eigen::VectorXd dy = solver.primal_certificate();
  EXPECT_NEAR(dy.cwiseAbs().maxCoeff(), 1.0, 1e-12);
  EXPECT_LT((p.A.transpose() * dy).cwiseAbs().maxCoeff(), 1e-3);
  double support = 0.0;
  for (int i = 0; i < 3; ++i) support += dy[i] > 0 ? p.u[i] * dy[i] : p.l[i] * dy[i];
  EXPECT_LT(support, 0.0);
}

TEST(QpSolver, DetectsPrimalInfeasibilityOfRandomConflicts) {
  std::mt19937_64 rng(3);
  for (int trial = 0; trial < 10; ++trial) {
    QpProblem p = RandomFeasibleQp(rng, 8, 12, QpKind::kStrictlyConvex);
    // A row and its negation with disjoint ranges.
    p.A.row(0) = p.A.row(1) = Eigen::RowVectorXd::Random(8);
    p.l[0] = 1.0;
    p.u[0] = kInf;
    p.l[1] = -kInf;
    p.u[1] = 0.5;
    QpSolver solver;
    ASSERT_TRUE(solver.Setup(p).ok());
    EXPECT_EQ(solver.Solve(), QpStatus::kPrimalInfeasible) << trial;
  }
}

TEST(QpSolver, DetectsDualInfeasibility) {
  // min -x1 with x1 >= 0 unbounded above, x2 in [0, 1]: unbounded below.
  QpProblem p;
  p.P = Eigen::Matrix2d::Zero();
  p.q = Eigen::Vector2d(-1, 0);
  p.A = Eigen::Matrix2d::Identity();
  p.l = Eigen::Vector2d(0, 0);
  p.u = Eigen::Vector2d(kInf, 1);
  QpSolver solver;
  ASSERT_TRUE(solver.Setup(p).ok());
  ASSERT_EQ(solver.Solve(), QpStatus::kDualInfeasible);
  EXPECT_EQ(solver.summary().objective, -kInf);
  const Eigen::VectorXd dx = solver.dual_certificate();
  EXPECT_LT(p.q.dot(dx), 0.0);
  EXPECT_GT(dx[0], 0.9);
  EXPECT_LT(std::abs(dx[1]), 1e-3);
}

TEST(QpSolver, RejectsNonConvexP) {
  QpProblem p = OsqpExample();
  p.P << 1, 0, 0, -1;
  QpSolver solver;
  ASSERT_TRUE(solver.Setup(p).ok());  // an outcome, not an error
  EXPECT_EQ(solver.Solve(), QpStatus::kNonConvex);
  EXPECT_TRUE(std::isnan(solver.summary().objective));
  // And back to convex through UpdateP.
  ASSERT_TRUE(solver.UpdateP(OsqpExample().P).ok());
  EXPECT_EQ(solver.Solve(), QpStatus::kSolved);
  ASSERT_TRUE(solver.UpdateP(p.P).ok());
  EXPECT_EQ(solver.Solve(), QpStatus::kNonConvex);
}

TEST(QpSolver, PositiveSemidefiniteIsConvex) {
  QpProblem p = OsqpExample();
  p.P << 1, 1, 1, 1;  // rank 1
  QpSolver solver;
  ASSERT_TRUE(solver.Setup(p, Tight()).ok());
  EXPECT_EQ(solver.Solve(), QpStatus::kSolved);
}

TEST(QpSolver, StopsAtTheIterationLimit) {
  std::mt19937_64 rng(4);
  const QpProblem p = RandomFeasibleQp(rng, 20, 40, QpKind::kStrictlyConvex);
  QpSettings s;
  s.max_iterations = 1;
  s.eps_abs = s.eps_rel = 1e-12;
  s.inaccurate_factor = 1.0;
  QpSolver solver;
  ASSERT_TRUE(solver.Setup(p, s).ok());
  EXPECT_EQ(solver.Solve(), QpStatus::kMaxIterations);
  EXPECT_EQ(solver.summary().iterations, 1);
  // With a looser "inaccurate" band the same stop counts as an approximate solution.
  s.max_iterations = 200;
  s.eps_abs = s.eps_rel = 1e-5;
  s.inaccurate_factor = 1e6;
  ASSERT_TRUE(solver.UpdateSettings(s).ok());
  ASSERT_TRUE(solver.WarmStart(Eigen::VectorXd::Zero(20), Eigen::VectorXd::Zero(40)).ok());
  const QpStatus status = solver.Solve();
  EXPECT_TRUE(status == QpStatus::kSolved || status == QpStatus::kSolvedInaccurate) << ToString(status);
}

TEST(QpSolver, StopsAtTheTimeLimit) {
  std::mt19937_64 rng(5);
  const QpProblem p = RandomFeasibleQp(rng, 20, 40, QpKind::kStrictlyConvex);
  QpSettings s;
  s.time_limit_s = 1e-12;  // over at the first check
  s.eps_abs = s.eps_rel = 1e-14;
  s.inaccurate_factor = 1.0;
  QpSolver solver;
  ASSERT_TRUE(solver.Setup(p, s).ok());
  EXPECT_EQ(solver.Solve(), QpStatus::kTimeLimit);
  EXPECT_EQ(solver.summary().iterations, s.check_interval);
}

TEST(QpSolver, WarmStartFromTheSolutionConvergesAtOnce) {
  std::mt19937_64 rng(6);
  const QpProblem p = RandomFeasibleQp(rng, 15, 30, QpKind::kStrictlyConvex);
  QpSettings s;
  s.eps_abs = s.eps_rel = 1e-6;
  QpSolver solver;
  ASSERT_TRUE(solver.Setup(p, s).ok());
  ASSERT_EQ(solver.Solve(), QpStatus::kSolved);
  const int cold = solver.summary().iterations;
  const Eigen::VectorXd x = solver.x(), y = solver.y();
  ASSERT_TRUE(solver.WarmStart(x, y).ok());
  ASSERT_EQ(solver.Solve(), QpStatus::kSolved);
  const int warm = solver.summary().iterations;
  EXPECT_LE(warm, 2 * s.check_interval);
  EXPECT_LT(warm, cold);
  EXPECT_LT((solver.x() - x).cwiseAbs().maxCoeff(), 1e-4);
  // Without warm starting every solve starts from zero (rho, adapted, carries over).
  s.warm_start = false;
  QpSolver cold_solver;
  ASSERT_TRUE(cold_solver.Setup(p, s).ok());
  ASSERT_EQ(cold_solver.Solve(), QpStatus::kSolved);
  ASSERT_EQ(cold_solver.Solve(), QpStatus::kSolved);
  EXPECT_GT(cold_solver.summary().iterations, warm);
  EXPECT_LT((cold_solver.x() - x).cwiseAbs().maxCoeff(), 1e-4);
}

// Updates give the same solution as a fresh setup with the new data (with and without scaling).
TEST(QpSolver, UpdatesMatchAFreshSetup) {
  std::mt19937_64 rng(7);
  for (int scaling : {0, 10}) {
    for (bool rescale : {true, false}) {
      const QpProblem a = RandomFeasibleQp(rng, 10, 20, QpKind::kStrictlyConvex);
      const QpProblem b = RandomFeasibleQp(rng, 10, 20, QpKind::kStrictlyConvex);
      QpSettings s = Tight();
      s.scaling_iterations = scaling;
      s.rescale_on_update = rescale;
      s.polish = true;
      QpSolver updated, fresh;
      ASSERT_TRUE(updated.Setup(a, s).ok());
      ASSERT_EQ(updated.Solve(), QpStatus::kSolved);
      if (scaling == 0) {
        ASSERT_TRUE(updated.UpdateP(b.P).ok());
        ASSERT_TRUE(updated.UpdateA(b.A).ok());
      } else {
        ASSERT_TRUE(updated.UpdatePA(b.P, b.A).ok());
      }
      ASSERT_TRUE(updated.UpdateQ(b.q).ok());
      ASSERT_TRUE(updated.UpdateBounds(b.l, b.u).ok());
      ASSERT_EQ(updated.Solve(), QpStatus::kSolved);
      ASSERT_TRUE(fresh.Setup(b, s).ok());
      ASSERT_EQ(fresh.Solve(), QpStatus::kSolved);
      EXPECT_LT((updated.x() - fresh.x()).cwiseAbs().maxCoeff(), 1e-5) << scaling << " " << rescale;
      EXPECT_LT(CheckKkt(b, updated.x(), updated.y()).Max(), 1e-4);
    }
  }
}

// Every refusal names the field (and the entry), and leaves the solver as it was.
TEST(QpSolver, RefusesBadInputNamingTheField) {
  const QpProblem good = OsqpExample();
  const auto setup_error = [&](const QpProblem& p, const QpSettings& s = {}) {
    QpSolver solver;
    const Status st = solver.Setup(p, s);
    EXPECT_FALSE(st.ok());
    EXPECT_FALSE(solver.is_setup());
    return st.message();
  };
  QpProblem p = good;
  p.P.resize(3, 3);
  EXPECT_NE(setup_error(p).find("P is 3 x 3, expected 2 x 2"), std::string::npos);
  p = good;
  p.P(0, 1) = 5;
  EXPECT_NE(setup_error(p).find("P must be symmetric: P[1][0] = 1 but P[0][1] = 5"), std::string::npos);
  p = good;
  p.P(1, 1) = kNaN;
  EXPECT_NE(setup_error(p).find("P[1][1] must be finite"), std::string::npos);
  p = good;
  p.q[1] = kInf;
  EXPECT_NE(setup_error(p).find("q[1] must be finite"), std::string::npos);
  p = good;
  p.A.resize(3, 3);
  EXPECT_NE(setup_error(p).find("A is 3 x 3, expected 3 x 2"), std::string::npos);
  p = good;
  p.A(2, 0) = kNaN;
  EXPECT_NE(setup_error(p).find("A[2][0] must be finite"), std::string::npos);
  p = good;
  p.l.resize(2);
  EXPECT_NE(setup_error(p).find("l has 2 entries, expected 3"), std::string::npos);
  p = good;
  p.u[1] = kNaN;
  EXPECT_NE(setup_error(p).find("u[1] must not be NaN"), std::string::npos);
  p = good;
  p.l[2] = 0.8;
  EXPECT_NE(setup_error(p).find("l[2] = 0.8 > u[2] = 0.7"), std::string::npos);
  p = good;
  p.l[0] = kInf;
  EXPECT_NE(setup_error(p).find("l[0] must not be +infinite"), std::string::npos);
  p = good;
  p.q.resize(0);
  EXPECT_NE(setup_error(p).find("n >= 1"), std::string::npos);
  QpSettings s;
  s.alpha = 2.5;
  EXPECT_NE(setup_error(good, s).find("settings: alpha must be in"), std::string::npos);
  s = QpSettings{};
  s.eps_abs = s.eps_rel = 0.0;
  EXPECT_NE(setup_error(good, s).find("eps_abs and eps_rel"), std::string::npos);
  s = QpSettings{};
  s.max_iterations = 0;
  EXPECT_NE(setup_error(good, s).find("max_iterations"), std::string::npos);

  // Updates: refused with a message, nothing changed.
  QpSolver solver;
  ASSERT_FALSE(solver.UpdateQ(good.q).ok());  // before Setup
  ASSERT_TRUE(solver.Setup(good, Tight()).ok());
  ASSERT_EQ(solver.Solve(), QpStatus::kSolved);
  const Eigen::VectorXd x = solver.x();
  EXPECT_NE(solver.UpdateQ(Eigen::Vector3d(1, 2, 3)).message().find("q has 3 entries, expected 2"), std::string::npos);
  EXPECT_NE(solver.UpdateQ(Eigen::Vector2d(kNaN, 0)).message().find("q[0]"), std::string::npos);
  EXPECT_NE(solver.UpdateBounds(Eigen::Vector3d(0, 0, 2), Eigen::Vector3d(1, 1, 1)).message().find("l[2] = 2 > u[2] = 1"),
            std::string::npos);
  Eigen::MatrixXd A = good.A;
  A(1, 1) = kInf;
  EXPECT_NE(solver.UpdateA(A).message().find("A[1][1] must be finite"), std::string::npos);
  EXPECT_NE(solver.UpdateA(Eigen::MatrixXd::Zero(2, 2)).message().find("A is 2 x 2"), std::string::npos);
  Eigen::MatrixXd P = good.P;
  P(0, 1) = -3;
  EXPECT_NE(solver.UpdateP(P).message().find("symmetric"), std::string::npos);
  EXPECT_NE(solver.WarmStart(Eigen::Vector3d::Zero()).message().find("x has 3 entries"), std::string::npos);
  EXPECT_NE(solver.WarmStart(Eigen::Vector2d::Zero(), Eigen::Vector2d::Zero()).message().find("y has 2 entries"),
            std::string::npos);
  s = Tight();
  s.polish = true;
  EXPECT_NE(solver.UpdateSettings(s).message().find("needs a new Setup"), std::string::npos);
  s = Tight();
  s.rho = -1;
  EXPECT_NE(solver.UpdateSettings(s).message().find("rho"), std::string::npos);
  ASSERT_TRUE(solver.WarmStart(Eigen::Vector2d::Zero(), Eigen::Vector3d::Zero()).ok());
  ASSERT_EQ(solver.Solve(), QpStatus::kSolved);
  EXPECT_LT((solver.x() - x).cwiseAbs().maxCoeff(), 1e-6);
}

// The counter itself sees both kinds of allocation (or the no-allocation tests prove nothing).
TEST(AllocationCounter, SeesNewAndMalloc) {
  dynfly::testing::AllocationCounter counter;
  auto* p = new std::string(100, 'x');
  Eigen::VectorXd v(1000);
  v.setZero();
  EXPECT_GE(counter.news(), 1);
  EXPECT_GE(counter.mallocs(), 2);  // the string's buffer and Eigen's storage
  delete p;
}

// After Setup, the whole per-tick cycle (updates, warm start, solve; with scaling, polishing
// and a time limit) allocates nothing.
TEST(QpSolver, SolveDoesNotAllocate) {
  std::mt19937_64 rng(8);
  for (int scaling : {0, 10}) {
    const QpProblem a = RandomFeasibleQp(rng, 30, 60, QpKind::kStrictlyConvex);
    const QpProblem b = RandomFeasibleQp(rng, 30, 60, QpKind::kStrictlyConvex);
    QpSettings s;
    s.scaling_iterations = scaling;
    s.polish = true;
    s.time_limit_s = 10.0;
    QpSolver solver;
    ASSERT_TRUE(solver.Setup(a, s).ok());
    ASSERT_EQ(solver.Solve(), QpStatus::kSolved);
    const Eigen::VectorXd x0 = Eigen::VectorXd::Zero(30), y0 = Eigen::VectorXd::Zero(60);
    QpStatus status = QpStatus::kUnsolved;
    bool polished = false;
    {
      dynfly::testing::AllocationCounter counter;
      for (const QpProblem* p : {&b, &a}) {
        (void)solver.UpdateP(p->P);
        (void)solver.UpdateA(p->A);
        (void)solver.UpdatePA(p->P, p->A);
        (void)solver.UpdateQ(p->q);
        (void)solver.UpdateBounds(p->l, p->u);
        (void)solver.WarmStart(x0, y0);
        status = solver.Solve();
        polished = polished || solver.summary().polished;
        (void)solver.WarmStart(x0);
        status = solver.Solve();
        polished = polished || solver.summary().polished;
      }
      EXPECT_EQ(counter.news(), 0) << "scaling " << scaling;
      EXPECT_EQ(counter.mallocs(), 0) << "scaling " << scaling;
    }
    EXPECT_EQ(status, QpStatus::kSolved);
    EXPECT_TRUE(polished);  // the polishing path ran without allocating too
  }
}

TEST(QpSolver, CountsSetupsSolvesAndFactorizations) {
  QpSolver solver;
  ASSERT_TRUE(solver.Setup(OsqpExample()).ok());
  EXPECT_EQ(solver.summary().setups, 1);
  EXPECT_EQ(solver.summary().total_factorizations, 1);
  ASSERT_EQ(solver.Solve(), QpStatus::kSolved);
  ASSERT_TRUE(solver.UpdateA(OsqpExample().A * 2.0).ok());
  ASSERT_EQ(solver.Solve(), QpStatus::kSolved);
  EXPECT_EQ(solver.summary().total_solves, 2);
  EXPECT_GE(solver.summary().factorizations, 1);  // the new A
  EXPECT_GE(solver.summary().total_factorizations, 2);
}

// The AVX2 kernels (when this CPU has them) against the portable ones, on every shape the
// masked tails meet.
TEST(QpSolver, KernelsAgree) {
  const kernels::DenseKernels& best = kernels::Best();
  const kernels::DenseKernels& portable = kernels::Portable();
  std::mt19937_64 rng(9);
  std::normal_distribution<double> g;
  for (int rows = 1; rows <= 37; rows += 3) {
    for (int cols = 1; cols <= 11; ++cols) {
      const int lda = rows + 3;
      Eigen::VectorXd A(lda * cols), x(cols), v(rows);
      for (auto* w : {&A, &x, &v})
        for (Eigen::Index i = 0; i < w->size(); ++i) (*w)[i] = g(rng);
      for (int k = 0; k < cols; ++k) A[k * lda + rows - 1] = 0.0;  // a zero row end
      Eigen::VectorXd y1(rows), y2(rows), t1 = Eigen::VectorXd::Ones(cols), t2 = t1;
      best.mat_vec(A.data(), lda, rows, cols, x.data(), y1.data());
      portable.mat_vec(A.data(), lda, rows, cols, x.data(), y2.data());
      EXPECT_LT((y1 - y2).cwiseAbs().maxCoeff(), 1e-12) << best.name << " " << rows << "x" << cols;
      best.mat_t_vec(A.data(), lda, rows, cols, v.data(), t1.data());
      portable.mat_t_vec(A.data(), lda, rows, cols, v.data(), t2.data());
      EXPECT_LT((t1 - t2).cwiseAbs().maxCoeff(), 1e-12) << best.name << " " << rows << "x" << cols;
      Eigen::VectorXd d1(rows * cols), d2(rows * cols), e1(rows), e2(rows), f1(rows), f2(rows);
      Eigen::VectorXd r1(rows), r2(rows), c1(cols), c2(cols);
      EXPECT_TRUE(best.scan_copy(A.data(), lda, rows, cols, d1.data(), e1.data(), f1.data(), r1.data(), c1.data()));
      EXPECT_TRUE(portable.scan_copy(A.data(), lda, rows, cols, d2.data(), e2.data(), f2.data(), r2.data(), c2.data()));
      EXPECT_EQ(r1, r2);
      EXPECT_EQ(c1, c2);
      const Eigen::Map<const Eigen::MatrixXd, 0, Eigen::OuterStride<>> block(A.data(), rows, cols, Eigen::OuterStride<>(lda));
      EXPECT_EQ(r1, block.cwiseAbs().rowwise().maxCoeff());
      EXPECT_EQ(c1, block.cwiseAbs().colwise().maxCoeff().transpose());
      if (cols > 1) A[lda + (1 % rows)] = kNaN;  // a NaN in column 1
      const bool ok1 = best.scan_copy(A.data(), lda, rows, cols, d1.data(), e1.data(), f1.data(), r1.data(), c1.data());
      const bool ok2 = portable.scan_copy(A.data(), lda, rows, cols, d2.data(), e2.data(), f2.data(), r2.data(), c2.data());
      EXPECT_EQ(ok1, ok2);
      EXPECT_EQ(ok1, cols <= 1);
      EXPECT_EQ(e1, e2);
      for (int k = 0; k < rows * cols; ++k) EXPECT_TRUE(d1[k] == d2[k] || (std::isnan(d1[k]) && std::isnan(d2[k])));
    }
  }
}

}  // namespace
}  // namespace dynfly::control

// Random feasible QPs and an independent KKT check for the solver's tests (style.md item 9).
#pragma once

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>

#include "dynfly/control/qp_solver.hpp"

namespace dynfly::control::testing {

constexpr double kInf = std::numeric_limits<double>::infinity();

enum class QpKind { kStrictlyConvex = 0, kSemidefiniteBoxed = 1, kLinearBoxed = 2 };

// x_f in [-1, 1]^n is feasible by construction. Rows are equalities (10 %, at most n / 2),
// two-sided, one-sided either way, or loose; the boxed kinds add -2 <= x <= 2 so that the
// minimum exists without a positive definite P.
inline QpProblem RandomFeasibleQp(std::mt19937_64& rng, int n, int m, QpKind kind) {
  std::normal_distribution<double> g(0.0, 1.0);
  std::uniform_real_distribution<double> u01(0.0, 1.0), slack(0.05, 1.0);
  QpProblem p;
  Eigen::MatrixXd M(n, n);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) M(i, j) = g(rng);
  if (kind == QpKind::kStrictlyConvex) {
    p.P = M * M.transpose() / n + 0.1 * Eigen::MatrixXd::Identity(n, n);
  } else if (kind == QpKind::kSemidefiniteBoxed) {
    const Eigen::MatrixXd L = M.leftCols(std::max(1, n / 2));
    p.P = L * L.transpose() / n;
  } else {
    p.P = Eigen::MatrixXd::Zero(n, n);
  }
  p.q.resize(n);
  for (int j = 0; j < n; ++j) p.q[j] = g(rng);
  const int box = kind == QpKind::kStrictlyConvex ? 0 : n;
  p.A.setZero(m + box, n);
  p.l.resize(m + box);
  p.u.resize(m + box);
  Eigen::VectorXd x_f(n);
  for (int j = 0; j < n; ++j) x_f[j] = 2.0 * u01(rng) - 1.0;
  int equalities = 0;
  for (int i = 0; i < m; ++i) {
    const double r = u01(rng);
    const bool equality = r < 0.1 && equalities < n / 2;
    const bool sparse = !equality && u01(rng) < 0.3;  // equalities dense: independent w.p. 1
    for (int j = 0; j < n; ++j) p.A(i, j) = (sparse && u01(rng) < 0.7) ? 0.0 : g(rng);
    if (p.A.row(i).cwiseAbs().maxCoeff() == 0.0) p.A(i, static_cast<int>(u01(rng) * n) % n) = 1.0;
    const double ax = p.A.row(i).dot(x_f);
    if (equality) {
      p.l[i] = p.u[i] = ax;
      ++equalities;
    } else if (r < 0.55) {
      p.l[i] = ax - slack(rng);
      p.u[i] = ax + slack(rng);
    } else if (r < 0.75) {
      p.l[i] = -kInf;
      p.u[i] = ax + slack(rng);
    } else if (r < 0.95) {
      p.l[i] = ax - slack(rng);
      p.u[i] = kInf;
    } else {
      p.l[i] = -kInf;
      p.u[i] = kInf;
    }
  }
  for (int j = 0; j < box; ++j) {
    p.A(m + j, j) = 1.0;
    p.l[m + j] = -2.0;
    p.u[m + j] = 2.0;
  }
  return p;
}

struct Kkt {
  double stationarity = 0.0;     // ||Px + q + A'y||_inf
  double infeasibility = 0.0;    // max_i of the violation of l_i <= a_i x <= u_i
  double complementarity = 0.0;  // max_i |y_i| times the distance to the (finite) bound its sign selects
  double dual_sign = 0.0;        // max_i |y_i| where its sign selects an infinite bound (y_i > 0 with u_i = inf)
  double Max() const { return std::max({stationarity, infeasibility, complementarity, dual_sign}); }
};

inline double Violation(const QpProblem& p, const Eigen::VectorXd& x) {
  double v = 0.0;
  if (p.m() == 0) return v;
  const Eigen::VectorXd ax = p.A * x;
  for (int i = 0; i < p.m(); ++i) v = std::max({v, p.l[i] - ax[i], ax[i] - p.u[i]});
  return v;
}

inline Kkt CheckKkt(const QpProblem& p, const Eigen::VectorXd& x, const Eigen::VectorXd& y) {
  Kkt k;
  Eigen::VectorXd r = p.P * x + p.q;
  if (p.m() > 0) r += p.A.transpose() * y;
  k.stationarity = r.cwiseAbs().maxCoeff();
  k.infeasibility = Violation(p, x);
  if (p.m() == 0) return k;
  const Eigen::VectorXd ax = p.A * x;
  for (int i = 0; i < p.m(); ++i) {
    const double bound = y[i] > 0.0 ? p.u[i] : p.l[i];
    if (y[i] == 0.0) continue;
    if (std::isfinite(bound)) {
      k.complementarity = std::max(k.complementarity, std::abs(y[i] * (bound - ax[i])));
    } else {
      k.dual_sign = std::max(k.dual_sign, std::abs(y[i]));
    }
  }
  return k;
}

inline double Objective(const QpProblem& p, const Eigen::VectorXd& x) { return 0.5 * x.dot(p.P * x) + p.q.dot(x); }

}  // namespace dynfly::control::testing

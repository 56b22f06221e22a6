#include "dynfly/track/hungarian.hpp"

#include <cmath>
#include <limits>

#include "dynfly/core/status.hpp"

namespace dynfly::track {

const Assignment& HungarianSolver::Solve(const Eigen::MatrixXd& cost, double gate) {
  if (!(std::isfinite(gate) && gate > 0.0)) throw Error("assignment gate must be finite and > 0");
  const int n = static_cast<int>(cost.rows());
  const int m = static_cast<int>(cost.cols());
  const int N = n + m;
  result_.row_to_col.assign(n, -1);
  result_.col_to_row.assign(m, -1);
  result_.cost = 0.5 * gate * N;
  result_.matched = 0;
  if (n == 0 || m == 0) return result_;

  // Augmented square matrix: [C | diag(g/2)] over [diag(g/2) | 0]; forbidden entries get a
  // cost larger than any feasible total (all unmatched costs g/2 * N).
  const double forbidden = gate * (N + 1) * 4.0;
  const double half = 0.5 * gate;
  a_.setConstant(N, N, forbidden);
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < m; ++j) {
      const double c = cost(i, j);
      if (std::isnan(c)) throw Error("assignment cost (" + std::to_string(i) + ", " + std::to_string(j) + ") is NaN");
      if (c <= gate) a_(i, j) = c;
    }
    a_(i, m + i) = half;  // row i unmatched
  }
  for (int j = 0; j < m; ++j) {
    a_(n + j, j) = half;  // column j unmatched
    for (int i = 0; i < n; ++i) a_(n + j, m + i) = 0.0;  // dummy pairs cost nothing
  }

  // Shortest augmenting paths with potentials (1-based arrays, index 0 is the virtual start).
  const double inf = std::numeric_limits<double>::infinity();
  u_.assign(N + 1, 0.0);
  v_.assign(N + 1, 0.0);
  p_.assign(N + 1, 0);
  way_.assign(N + 1, 0);
  for (int i = 1; i <= N; ++i) {
    p_[0] = i;
    int j0 = 0;
    minv_.assign(N + 1, inf);
    used_.assign(N + 1, 0);
    do {
      used_[j0] = 1;
      const int i0 = p_[j0];
      double delta = inf;
      int j1 = 0;
      for (int j = 1; j <= N; ++j) {
        if (used_[j]) continue;
        const double cur = a_(i0 - 1, j - 1) - u_[i0] - v_[j];
        if (cur < minv_[j]) {
          minv_[j] = cur;
          way_[j] = j0;
        }
        if (minv_[j] < delta) {
          delta = minv_[j];
          j1 = j;
        }
      }
      for (int j = 0; j <= N; ++j) {
        if (used_[j]) {
          u_[p_[j]] += delta;
          v_[j] -= delta;
        } else {
          minv_[j] -= delta;
        }
      }
      j0 = j1;
    } while (p_[j0] != 0);
    do {
      const int j1 = way_[j0];
      p_[j0] = p_[j1];
      j0 = j1;
    } while (j0 != 0);
  }

  result_.cost = 0.0;
  for (int j = 1; j <= N; ++j) {
    const int i = p_[j] - 1;
    const int c = j - 1;
    result_.cost += a_(i, c);
    if (i < n && c < m) {
      result_.row_to_col[i] = c;
      result_.col_to_row[c] = i;
      ++result_.matched;
    }
  }
  return result_;
}

}  // namespace dynfly::track

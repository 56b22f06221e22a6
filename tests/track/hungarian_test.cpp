// HungarianSolver against exhaustive enumeration of partial matchings (style.md item 9), plus
// its failure modes (item 10). The oracle minimizes the objective stated in hungarian.hpp:
//   sum_{(i,j) in M} C(i,j) + (g / 2) * (#rows unmatched + #columns unmatched),
// over every partial matching M whose pairs all satisfy C(i,j) <= g.
#include "dynfly/track/hungarian.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "dynfly/core/status.hpp"

namespace dynfly::track {
namespace {

constexpr double kTol = 1e-9;

// The documented objective of a matching given as row -> column (-1 unmatched).
double Objective(const Eigen::MatrixXd& c, double gate, const std::vector<int>& row_to_col) {
  const int n = static_cast<int>(c.rows());
  const int m = static_cast<int>(c.cols());
  double sum = 0.0;
  int matched = 0;
  for (int i = 0; i < n; ++i) {
    if (row_to_col[i] < 0) continue;
    sum += c(i, row_to_col[i]);
    ++matched;
  }
  return sum + 0.5 * gate * ((n - matched) + (m - matched));
}

// Exhaustive search: each row is unmatched or takes an unused column whose cost is <= gate.
void Enumerate(const Eigen::MatrixXd& c, double gate, int row, std::vector<char>& used, double pair_sum, int matched,
               double& best) {
  const int n = static_cast<int>(c.rows());
  const int m = static_cast<int>(c.cols());
  if (row == n) {
    best = std::min(best, pair_sum + 0.5 * gate * ((n - matched) + (m - matched)));
    return;
  }
  Enumerate(c, gate, row + 1, used, pair_sum, matched, best);
  for (int j = 0; j < m; ++j) {
    if (used[j] || !(c(row, j) <= gate)) continue;
    used[j] = 1;
    Enumerate(c, gate, row + 1, used, pair_sum + c(row, j), matched + 1, best);
    used[j] = 0;
  }
}

double BruteForceOptimum(const Eigen::MatrixXd& c, double gate) {
  std::vector<char> used(static_cast<std::size_t>(c.cols()), 0);
  double best = std::numeric_limits<double>::infinity();
  Enumerate(c, gate, 0, used, 0.0, 0, best);
  return best;
}

// Invariants every returned assignment must satisfy, whatever the optimum.
void ExpectConsistent(const Assignment& a, const Eigen::MatrixXd& c, double gate, const std::string& where) {
  SCOPED_TRACE(where);
  const int n = static_cast<int>(c.rows());
  const int m = static_cast<int>(c.cols());
  ASSERT_EQ(a.row_to_col.size(), static_cast<std::size_t>(n));
  ASSERT_EQ(a.col_to_row.size(), static_cast<std::size_t>(m));
  int matched_rows = 0;
  for (int i = 0; i < n; ++i) {
    const int j = a.row_to_col[i];
    ASSERT_GE(j, -1);
    ASSERT_LT(j, m);
    if (j < 0) continue;
    ++matched_rows;
    EXPECT_EQ(a.col_to_row[j], i) << "row_to_col and col_to_row are not inverse at row " << i;
    EXPECT_LE(c(i, j), gate) << "pair (" << i << ", " << j << ") above the gate was matched";
  }
  int matched_cols = 0;
  for (int j = 0; j < m; ++j) {
    const int i = a.col_to_row[j];
    ASSERT_GE(i, -1);
    ASSERT_LT(i, n);
    if (i < 0) continue;
    ++matched_cols;
    EXPECT_EQ(a.row_to_col[i], j) << "col_to_row and row_to_col are not inverse at column " << j;
  }
  EXPECT_EQ(matched_rows, matched_cols);
  EXPECT_EQ(a.matched, matched_rows);
  EXPECT_NEAR(a.cost, Objective(c, gate, a.row_to_col), kTol) << "reported cost is not the objective of the matching";
}

Eigen::MatrixXd RandomMatrix(std::mt19937_64& rng, int n, int m, double lo, double hi) {
  std::uniform_real_distribution<double> u(lo, hi);
  Eigen::MatrixXd c(n, m);
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < m; ++j) c(i, j) = u(rng);
  }
  return c;
}

// Every size from 0x0 to 8x8 (square, tall, wide, and the 0xN / Nx0 edges), several draws each.
void CheckAgainstBruteForce(std::uint64_t seed, double lo, double hi, double gate, bool integer_costs, int trials) {
  std::mt19937_64 rng(seed);
  HungarianSolver solver;  // reused across sizes on purpose: the solver keeps its buffers
  int nontrivial = 0;
  for (int n = 0; n <= 8; ++n) {
    for (int m = 0; m <= 8; ++m) {
      for (int trial = 0; trial < trials; ++trial) {
        Eigen::MatrixXd c = RandomMatrix(rng, n, m, lo, hi);
        if (integer_costs) c = c.array().floor().matrix();
        const Assignment& a = solver.Solve(c, gate);
        const std::string where = std::to_string(n) + "x" + std::to_string(m) + " trial " + std::to_string(trial) +
                                  " gate " + std::to_string(gate);
        ExpectConsistent(a, c, gate, where);
        const double best = BruteForceOptimum(c, gate);
        EXPECT_NEAR(a.cost, best, kTol) << where;
        if (a.matched > 0 && a.matched < std::min(n, m)) ++nontrivial;
      }
    }
  }
  // With a cutting gate the optimum must sometimes leave matchable rows unmatched.
  if (gate < hi) {
    EXPECT_GT(nontrivial, 0) << "the gate never cut a matching: the test is not exercising it";
  }
}

TEST(Hungarian, MatchesBruteForceWithLargeGate) {
  // Gate far above every cost: every optimal matching has maximum cardinality.
  CheckAgainstBruteForce(1, 0.0, 1.0, 1000.0, false, 3);
}

TEST(Hungarian, LargeGateGivesMaximumCardinality) {
  std::mt19937_64 rng(2);
  HungarianSolver solver;
  for (int n = 0; n <= 8; ++n) {
    for (int m = 0; m <= 8; ++m) {
      const Eigen::MatrixXd c = RandomMatrix(rng, n, m, 0.0, 1.0);
      EXPECT_EQ(solver.Solve(c, 1000.0).matched, std::min(n, m)) << n << "x" << m;
    }
  }
}

TEST(Hungarian, MatchesBruteForceWithGateCuttingEntries) {
  CheckAgainstBruteForce(3, 0.0, 1.0, 0.6, false, 3);   // about 40% of the pairs forbidden
  CheckAgainstBruteForce(4, 0.0, 1.0, 0.25, false, 3);  // most pairs forbidden
  CheckAgainstBruteForce(5, 0.0, 3.0, 1.0, false, 2);   // pairs between g/2 and g: matched only if it pays
}

TEST(Hungarian, MatchesBruteForceWithTiedIntegerCosts) {
  // Costs in {0, 1, 2, 3} and gate 2: many ties, and entries exactly at the gate (allowed, and
  // then indifferent to leaving both unmatched).
  CheckAgainstBruteForce(6, 0.0, 4.0, 2.0, true, 3);
  CheckAgainstBruteForce(7, 0.0, 2.0, 1.0, true, 3);
}

TEST(Hungarian, MatchesBruteForceWithNegativeCosts) {
  // Nothing in the contract requires non-negative costs.
  CheckAgainstBruteForce(8, -1.0, 1.0, 0.5, false, 2);
}

TEST(Hungarian, EmptyMatricesLeaveEverythingUnmatched) {
  HungarianSolver solver;
  for (const auto& [n, m] : std::vector<std::pair<int, int>>{{0, 0}, {0, 1}, {0, 5}, {1, 0}, {6, 0}}) {
    const Eigen::MatrixXd c(n, m);
    const Assignment& a = solver.Solve(c, 2.0);
    EXPECT_EQ(a.row_to_col, std::vector<int>(static_cast<std::size_t>(n), -1));
    EXPECT_EQ(a.col_to_row, std::vector<int>(static_cast<std::size_t>(m), -1));
    EXPECT_EQ(a.matched, 0);
    EXPECT_NEAR(a.cost, 1.0 * (n + m), kTol) << n << "x" << m;
  }
}

TEST(Hungarian, OneByOneMatchesExactlyWhenItPays) {
  HungarianSolver solver;
  Eigen::MatrixXd c(1, 1);
  c(0, 0) = 0.9;
  EXPECT_EQ(solver.Solve(c, 1.0).matched, 1);
  EXPECT_NEAR(solver.Solve(c, 1.0).cost, 0.9, kTol);
  c(0, 0) = 1.1;  // above the gate: forbidden
  EXPECT_EQ(solver.Solve(c, 1.0).matched, 0);
  EXPECT_NEAR(solver.Solve(c, 1.0).cost, 1.0, kTol);
  c(0, 0) = 1.0;  // at the gate: both choices cost 1
  const Assignment& a = solver.Solve(c, 1.0);
  EXPECT_NEAR(a.cost, 1.0, kTol);
  ExpectConsistent(a, c, 1.0, "at the gate");
}

TEST(Hungarian, OptimalWhereGreedyFails) {
  // Greedy takes (0,0) = 1 and then (1,1) = 10, total 11; the optimum crosses: 2 + 2 = 4.
  Eigen::MatrixXd c(2, 2);
  c << 1.0, 2.0, 2.0, 10.0;
  HungarianSolver solver;
  const Assignment& a = solver.Solve(c, 100.0);
  EXPECT_EQ(a.row_to_col, (std::vector<int>{1, 0}));
  EXPECT_EQ(a.col_to_row, (std::vector<int>{1, 0}));
  EXPECT_NEAR(a.cost, 4.0, kTol);
  // With gate 3, (1,1) is forbidden and the crossing matching is still optimal.
  EXPECT_NEAR(solver.Solve(c, 3.0).cost, 4.0, kTol);
}

TEST(Hungarian, AllEqualCostsTie) {
  HungarianSolver solver;
  for (int n = 1; n <= 6; ++n) {
    for (int m = 1; m <= 6; ++m) {
      const Eigen::MatrixXd c = Eigen::MatrixXd::Constant(n, m, 0.5);
      const Assignment& a = solver.Solve(c, 1.0);
      ExpectConsistent(a, c, 1.0, std::to_string(n) + "x" + std::to_string(m));
      EXPECT_EQ(a.matched, std::min(n, m));
      EXPECT_NEAR(a.cost, 0.5 * std::min(n, m) + 0.5 * std::abs(n - m), kTol);
    }
  }
}

TEST(Hungarian, InfiniteCostIsNeverMatched) {
  const double inf = std::numeric_limits<double>::infinity();
  Eigen::MatrixXd c(3, 3);
  c << inf, 0.1, inf, 0.2, inf, inf, inf, inf, inf;
  HungarianSolver solver;
  const Assignment& a = solver.Solve(c, 5.0);
  ExpectConsistent(a, c, 5.0, "infinite entries");
  EXPECT_EQ(a.row_to_col, (std::vector<int>{1, 0, -1}));
  EXPECT_NEAR(a.cost, 0.3 + 5.0, kTol);
}

TEST(Hungarian, NanCostThrows) {
  HungarianSolver solver;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 4; ++j) {
      Eigen::MatrixXd c = Eigen::MatrixXd::Constant(3, 4, 0.5);
      c(i, j) = std::numeric_limits<double>::quiet_NaN();
      EXPECT_THROW(solver.Solve(c, 1.0), dynfly::Error) << "NaN at (" << i << ", " << j << ")";
    }
  }
  // The solver is still usable after refusing an input.
  Eigen::MatrixXd c(2, 2);
  c << 0.1, 0.9, 0.9, 0.1;
  const Assignment& a = solver.Solve(c, 1.0);
  EXPECT_EQ(a.row_to_col, (std::vector<int>{0, 1}));
  EXPECT_NEAR(a.cost, 0.2, kTol);
}

TEST(Hungarian, NonPositiveOrNonFiniteGateThrows) {
  HungarianSolver solver;
  const Eigen::MatrixXd c = Eigen::MatrixXd::Constant(2, 2, 0.5);
  for (const double gate : {0.0, -0.0, -1.0, std::numeric_limits<double>::quiet_NaN(),
                            std::numeric_limits<double>::infinity()}) {
    EXPECT_THROW(solver.Solve(c, gate), dynfly::Error) << "gate " << gate;
    EXPECT_THROW(solver.Solve(Eigen::MatrixXd(0, 3), gate), dynfly::Error) << "empty matrix, gate " << gate;
  }
}

}  // namespace
}  // namespace dynfly::track

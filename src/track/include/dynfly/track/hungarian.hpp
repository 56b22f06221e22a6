// Optimal assignment with gating (the Hungarian algorithm, spec 20 section 2.3).
//
// Given an n x m cost matrix C and a gate g, finds the partial matching M that minimizes
//   sum_{(i,j) in M} C(i,j)  +  (g / 2) * (#rows unmatched + #columns unmatched),
// with C(i,j) <= g for every matched pair (pairs above the gate are never matched). A pair is
// thus matched exactly when that pays off against leaving both unmatched at cost g.
// Solved as a square (n+m) assignment by the shortest-augmenting-path Hungarian method with
// potentials: O((n+m)^3) time, O((n+m)^2) memory held in the solver and reused.
#pragma once

#include <vector>

#include <Eigen/Core>

namespace dynfly::track {

struct Assignment {
  std::vector<int> row_to_col;  // -1: unmatched
  std::vector<int> col_to_row;  // -1: unmatched
  double cost = 0.0;            // the objective above
  int matched = 0;
};

class HungarianSolver {
 public:
  // Throws dynfly::Error if a cost is NaN or the gate is not finite and positive.
  const Assignment& Solve(const Eigen::MatrixXd& cost, double gate);

 private:
  Eigen::MatrixXd a_;
  std::vector<double> u_, v_, minv_;
  std::vector<int> p_, way_;
  std::vector<char> used_;
  Assignment result_;
};

}  // namespace dynfly::track

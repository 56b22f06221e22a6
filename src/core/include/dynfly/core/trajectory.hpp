// Trajectory types: per-axis polynomials in time (track predictions) and sampled trajectories
// (reference paths, MPC predictions, flown trajectories).
#pragma once

#include <array>
#include <vector>

#include "dynfly/core/geometry.hpp"

namespace dynfly {

// p(t) = sum_k c[k] * (t - t0)^k per axis, degree <= 2 (constant velocity or free fall, spec 20).
struct PolynomialTrajectory {
  static constexpr int kMaxDegree = 2;
  double t0_s = 0.0;
  // coeffs[k] is the vector coefficient of (t - t0)^k.
  std::array<Eigen::Vector3d, kMaxDegree + 1> coeffs{Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero(),
                                                     Eigen::Vector3d::Zero()};

  Eigen::Vector3d Position(double t_s) const {
    const double tau = t_s - t0_s;
    return coeffs[0] + tau * (coeffs[1] + tau * coeffs[2]);
  }
  Eigen::Vector3d Velocity(double t_s) const { return coeffs[1] + 2.0 * (t_s - t0_s) * coeffs[2]; }
  Eigen::Vector3d Acceleration(double /*t_s*/) const { return 2.0 * coeffs[2]; }
};

// One sample of a trajectory.
struct TrajectorySample {
  double t_s = 0.0;
  Eigen::Vector3d p_W = Eigen::Vector3d::Zero();
  Eigen::Vector3d v_W = Eigen::Vector3d::Zero();
  Eigen::Vector3d a_W = Eigen::Vector3d::Zero();
};

using SampledTrajectory = std::vector<TrajectorySample>;

}  // namespace dynfly

// Rigid transforms and frame conventions (docs/frames.md).
//
// World W: x forward (start to goal), y left, z up; gravity -9.81 m/s^2 along z.
// Body B: FLU (x forward, y left, z up). Sensor S: FLU too, x along the optical or central axis.
// A pose T_AB maps coordinates in B to coordinates in A: p_A = T_AB * p_B.
#pragma once

#include <cmath>
#include <string>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "dynfly/core/status.hpp"

namespace dynfly {

inline constexpr double kGravityMps2 = 9.81;  // spec 00
inline const Eigen::Vector3d kGravityW{0.0, 0.0, -kGravityMps2};

// An element of SE(3): rotation q (unit quaternion) and translation p. T_AB: B in A.
struct Pose {
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
  Eigen::Vector3d p = Eigen::Vector3d::Zero();

  Pose() = default;
  Pose(const Eigen::Quaterniond& rotation, const Eigen::Vector3d& translation)
      : q(rotation.normalized()), p(translation) {}

  static Pose Identity() { return Pose(); }
  // Pose from translation and Z-Y-X Euler angles (yaw about z, then pitch about y, roll about x).
  static Pose FromXyzRpy(const Eigen::Vector3d& xyz, double roll, double pitch, double yaw);

  Eigen::Matrix3d R() const { return q.toRotationMatrix(); }
  Pose Inverse() const {
    const Eigen::Quaterniond qi = q.conjugate();
    return Pose(qi, -(qi * p));
  }
  // T_AC = T_AB * T_BC.
  Pose operator*(const Pose& other) const { return Pose(q * other.q, p + q * other.p); }
  Eigen::Vector3d operator*(const Eigen::Vector3d& x) const { return q * x + p; }

  // Row-major 3x4 [R | p], the KITTI poses.txt layout.
  Eigen::Matrix<double, 3, 4> Matrix3x4() const;
  bool AllFinite() const { return p.allFinite() && q.coeffs().allFinite(); }
  // q is a rotation: its norm is 1 within tolerance. The constructors normalize; a q set
  // directly (the members are public) may not be, and q.toRotationMatrix() would then scale.
  bool HasUnitRotation(double tolerance = 1e-6) const { return std::abs(q.norm() - 1.0) <= tolerance; }
  // Yaw of the body x axis projected on the world xy plane [rad].
  double Yaw() const;
};

// Ok when T.HasUnitRotation(); otherwise an invalid Status "<what>: its quaternion has norm N,
// not 1 (not a unit quaternion, so not a rotation)", the refusal every stage that takes a pose
// gives.
Status CheckUnitRotation(const Pose& T, const std::string& what);

// Linear interpolation of translation and slerp of rotation; alpha in [0, 1].
Pose Interpolate(const Pose& a, const Pose& b, double alpha);

}  // namespace dynfly

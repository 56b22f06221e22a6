#include "dynfly/core/geometry.hpp"

#include <cmath>

#include "dynfly/core/options.hpp"

namespace dynfly {

Pose Pose::FromXyzRpy(const Eigen::Vector3d& xyz, double roll, double pitch, double yaw) {
  const Eigen::Quaterniond q = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) *
                               Eigen::AngleAxisd(pitch, Eigen::Vector3d::UnitY()) *
                               Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitX());
  return Pose(q, xyz);
}

Eigen::Matrix<double, 3, 4> Pose::Matrix3x4() const {
  Eigen::Matrix<double, 3, 4> m;
  m.leftCols<3>() = R();
  m.col(3) = p;
  return m;
}

double Pose::Yaw() const {
  const Eigen::Vector3d x = q * Eigen::Vector3d::UnitX();
  return std::atan2(x.y(), x.x());
}

Pose Interpolate(const Pose& a, const Pose& b, double alpha) {
  return Pose(a.q.slerp(alpha, b.q), (1.0 - alpha) * a.p + alpha * b.p);
}

Status CheckUnitRotation(const Pose& T, const std::string& what) {
  if (T.HasUnitRotation()) return Status::Ok();
  return Status::Invalid(what + ": its quaternion has norm " + FormatFieldValue(T.q.norm()) +
                         ", not 1 (not a unit quaternion, so not a rotation)");
}

}  // namespace dynfly

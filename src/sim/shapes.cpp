#include "dynfly/sim/shapes.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace dynfly::sim {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// Entry/exit interval of a slab |o + t d| <= h along one axis.
bool Slab(double o, double d, double h, double& t0, double& t1) {
  if (std::abs(d) < 1e-300) {
    if (std::abs(o) > h) return false;
    t0 = -kInf;
    t1 = kInf;
    return true;
  }
  const double inv = 1.0 / d;
  double a = (-h - o) * inv;
  double b = (h - o) * inv;
  if (a > b) std::swap(a, b);
  t0 = a;
  t1 = b;
  return true;
}

// The first surface crossing inside [t_min, t_max] of the interval [enter, leave] of a convex
// solid along the ray: the entry if it is in range, else the exit (origin inside the solid).
std::optional<double> FirstCrossing(double enter, double leave, double t_min, double t_max) {
  if (enter > leave) return std::nullopt;
  if (enter >= t_min && enter <= t_max) return enter;
  if (enter < t_min && leave >= t_min && leave <= t_max) return leave;
  return std::nullopt;
}

}  // namespace

const char* ShapeName(ShapeType type) {
  switch (type) {
    case ShapeType::kBox:
      return "box";
    case ShapeType::kCylinder:
      return "cylinder";
    case ShapeType::kSphere:
      return "sphere";
  }
  return "unknown";
}

Eigen::Vector3d Shape::HalfExtent() const {
  switch (type) {
    case ShapeType::kBox: {
      const double c = std::abs(std::cos(yaw_rad));
      const double s = std::abs(std::sin(yaw_rad));
      const Eigen::Vector3d h = 0.5 * size;
      return {c * h.x() + s * h.y(), s * h.x() + c * h.y(), h.z()};
    }
    case ShapeType::kCylinder:
      return {radius_m, radius_m, 0.5 * height_m};
    case ShapeType::kSphere:
      return Eigen::Vector3d::Constant(radius_m);
  }
  return Eigen::Vector3d::Zero();
}

double Primitive::SignedDistance(const Eigen::Vector3d& p_W) const {
  const Eigen::Vector3d r = p_W - center_W;
  switch (shape.type) {
    case ShapeType::kSphere:
      return r.norm() - shape.radius_m;
    case ShapeType::kBox: {
      const double c = std::cos(shape.yaw_rad);
      const double s = std::sin(shape.yaw_rad);
      const Eigen::Vector3d local(c * r.x() + s * r.y(), -s * r.x() + c * r.y(), r.z());
      const Eigen::Vector3d q = local.cwiseAbs() - 0.5 * shape.size;
      return q.cwiseMax(0.0).norm() + std::min(q.maxCoeff(), 0.0);
    }
    case ShapeType::kCylinder: {
      const double dr = std::hypot(r.x(), r.y()) - shape.radius_m;
      const double dz = std::abs(r.z()) - 0.5 * shape.height_m;
      return std::min(std::max(dr, dz), 0.0) + std::hypot(std::max(dr, 0.0), std::max(dz, 0.0));
    }
  }
  return kInf;
}

std::optional<double> Primitive::Intersect(const Eigen::Vector3d& o, const Eigen::Vector3d& d,
                                           double t_min, double t_max) const {
  return Intersect(o, d, t_min, t_max, std::cos(shape.yaw_rad), std::sin(shape.yaw_rad));
}

std::optional<double> Primitive::Intersect(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double t_min,
                                           double t_max, double c, double s) const {
  const Eigen::Vector3d r = o - center_W;
  switch (shape.type) {
    case ShapeType::kSphere: {
      const double a = d.squaredNorm();
      const double b = r.dot(d);
      const double c = r.squaredNorm() - shape.radius_m * shape.radius_m;
      const double disc = b * b - a * c;
      if (disc < 0.0 || a <= 0.0) return std::nullopt;
      const double sq = std::sqrt(disc);
      return FirstCrossing((-b - sq) / a, (-b + sq) / a, t_min, t_max);
    }
    case ShapeType::kBox: {
      const Eigen::Vector3d lo(c * r.x() + s * r.y(), -s * r.x() + c * r.y(), r.z());
      const Eigen::Vector3d ld(c * d.x() + s * d.y(), -s * d.x() + c * d.y(), d.z());
      double enter = -kInf;
      double leave = kInf;
      for (int i = 0; i < 3; ++i) {
        double t0 = 0.0;
        double t1 = 0.0;
        if (!Slab(lo[i], ld[i], 0.5 * shape.size[i], t0, t1)) return std::nullopt;
        enter = std::max(enter, t0);
        leave = std::min(leave, t1);
      }
      return FirstCrossing(enter, leave, t_min, t_max);
    }
    case ShapeType::kCylinder: {
      double enter = -kInf;
      double leave = kInf;
      const double a = d.x() * d.x() + d.y() * d.y();
      const double cc = r.x() * r.x() + r.y() * r.y() - shape.radius_m * shape.radius_m;
      if (a < 1e-300) {
        if (cc > 0.0) return std::nullopt;
      } else {
        const double b = r.x() * d.x() + r.y() * d.y();
        const double disc = b * b - a * cc;
        if (disc < 0.0) return std::nullopt;
        const double sq = std::sqrt(disc);
        enter = (-b - sq) / a;
        leave = (-b + sq) / a;
      }
      double t0 = 0.0;
      double t1 = 0.0;
      if (!Slab(r.z(), d.z(), 0.5 * shape.height_m, t0, t1)) return std::nullopt;
      return FirstCrossing(std::max(enter, t0), std::min(leave, t1), t_min, t_max);
    }
  }
  return std::nullopt;
}

}  // namespace dynfly::sim

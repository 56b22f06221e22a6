// Analytic primitives of the simulated world: exact ray intersection, signed distance, bounds.
//
// Boxes (center, full size, yaw about z), vertical cylinders (center at mid-height, radius,
// height) and spheres (center, radius). The ground is the plane z = 0, handled by World.
// Ray intersection is O(1) per primitive; World puts the primitives in Embree BVHs.
#pragma once

#include <cstdint>
#include <optional>

#include <Eigen/Core>

namespace dynfly::sim {

enum class ShapeType : std::uint8_t { kBox = 0, kCylinder = 1, kSphere = 2 };

const char* ShapeName(ShapeType type);

struct Shape {
  ShapeType type = ShapeType::kSphere;
  Eigen::Vector3d size = Eigen::Vector3d::Ones();  // box: full extents [m]
  double radius_m = 0.5;                           // cylinder, sphere
  double height_m = 1.0;                           // cylinder
  double yaw_rad = 0.0;                            // box: rotation about world z

  // Half extents of the shape's axis-aligned bounding box [m].
  Eigen::Vector3d HalfExtent() const;
};

// A shape placed in the world.
struct Primitive {
  Shape shape;
  Eigen::Vector3d center_W = Eigen::Vector3d::Zero();  // center of the shape [m]

  // Signed distance from p_W to the surface [m]: negative inside.
  double SignedDistance(const Eigen::Vector3d& p_W) const;
  // Smallest ray parameter t in [t_min, t_max] at which o + t d meets the surface, if any.
  // d need not be unit length; t is then in units of |d|.
  std::optional<double> Intersect(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double t_min,
                                  double t_max) const;
  // The same with cos and sin of the box yaw precomputed (the ray caster's hot path).
  std::optional<double> Intersect(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double t_min, double t_max,
                                  double cos_yaw, double sin_yaw) const;
  Eigen::Vector3d AabbMin() const { return center_W - shape.HalfExtent(); }
  Eigen::Vector3d AabbMax() const { return center_W + shape.HalfExtent(); }
};

}  // namespace dynfly::sim

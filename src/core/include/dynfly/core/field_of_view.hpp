// A sensor's field of view in its own frame S, and a fast test of how close to its border a
// direction lies (for telling objects cut by the border of the view from whole ones).
#pragma once

#include <Eigen/Core>

#include "dynfly/core/status.hpp"

namespace dynfly {

struct FieldOfView {
  enum class Kind {
    kUnbounded,  // nothing known: no direction is near a border
    kPinhole,    // a camera looking along +x of S: |y/x| <= tan(hfov/2), |z/x| <= tan(vfov/2)
    kSpherical,  // all azimuths (a spinning or Livox LiDAR), elevations [el_min, el_max]
  };
  Kind kind = Kind::kUnbounded;
  double hfov_rad = 0.0;  // pinhole: full horizontal field
  double vfov_rad = 0.0;  // pinhole: full vertical field
  double el_min_rad = 0.0;  // spherical: elevation range
  double el_max_rad = 0.0;

  static FieldOfView Pinhole(double hfov_rad, double vfov_rad);
  static FieldOfView Spherical(double el_min_rad, double el_max_rad);
  // Finite angles; a pinhole's in (0, pi); a spherical range -pi/2 <= el_min < el_max <= pi/2.
  // The message names what is wrong ("field of view ...", "pinhole field of view ...").
  Status Validate() const;
};

// "Within margin_rad of the border of the view, or outside it" for many directions, with the
// trigonometry done once at construction: a pinhole test is two multiplications and two
// comparisons, a spherical one a square root more.
class ViewBorderTest {
 public:
  // Which borders a direction is near (or beyond), as bits: for a pinhole the sides of the
  // image (+y, -y, +z, -z of S) and "behind the camera"; for a spherical view the elevation
  // limits (kBelow, kAbove). 0: well inside the view.
  enum Border : unsigned {
    kPlusY = 1,
    kMinusY = 2,
    kPlusZ = 4,
    kMinusZ = 8,
    kBehind = 16,
    kBelow = 32,
    kAbove = 64,
  };
  ViewBorderTest(const FieldOfView& fov, double margin_rad);
  unsigned Borders(const Eigen::Vector3d& d_S) const;
  bool NearBorder(const Eigen::Vector3d& d_S) const { return Borders(d_S) != 0; }

 private:
  FieldOfView::Kind kind_;
  double tan_h_ = 0.0, tan_v_ = 0.0;    // pinhole: inner border
  double sin_lo_ = 0.0, sin_hi_ = 0.0;  // spherical: inner border
};

}  // namespace dynfly

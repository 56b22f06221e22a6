#include "dynfly/core/field_of_view.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "dynfly/core/options.hpp"

namespace dynfly {

FieldOfView FieldOfView::Pinhole(double hfov_rad, double vfov_rad) {
  FieldOfView f;
  f.kind = Kind::kPinhole;
  f.hfov_rad = hfov_rad;
  f.vfov_rad = vfov_rad;
  return f;
}

FieldOfView FieldOfView::Spherical(double el_min_rad, double el_max_rad) {
  FieldOfView f;
  f.kind = Kind::kSpherical;
  f.el_min_rad = el_min_rad;
  f.el_max_rad = el_max_rad;
  return f;
}

Status FieldOfView::Validate() const {
  if (!std::isfinite(hfov_rad) || !std::isfinite(vfov_rad) || !std::isfinite(el_min_rad) || !std::isfinite(el_max_rad)) {
    return Status::Invalid("field of view is not finite");
  }
  constexpr double kPi = std::numbers::pi;
  if (kind == Kind::kPinhole && !(hfov_rad > 0.0 && hfov_rad < kPi && vfov_rad > 0.0 && vfov_rad < kPi)) {
    return Status::Invalid("pinhole field of view needs angles in (0, pi), got " + FormatFieldValue(hfov_rad) + " x " +
                           FormatFieldValue(vfov_rad) + " rad");
  }
  if (kind == Kind::kSpherical && !(el_min_rad >= -0.5 * kPi && el_min_rad < el_max_rad && el_max_rad <= 0.5 * kPi)) {
    return Status::Invalid("spherical field of view needs -pi/2 <= el_min < el_max <= pi/2, got " + FormatFieldValue(el_min_rad) +
                           " .. " + FormatFieldValue(el_max_rad) + " rad");
  }
  return Status::Ok();
}

ViewBorderTest::ViewBorderTest(const FieldOfView& fov, double margin_rad) : kind_(fov.kind) {
  constexpr double kHalfPi = 0.5 * std::numbers::pi;
  if (kind_ == FieldOfView::Kind::kPinhole) {
    // A field narrower than twice the margin has no inside: every direction is near the border.
    tan_h_ = std::tan(std::clamp(0.5 * fov.hfov_rad - margin_rad, 0.0, kHalfPi - 1e-9));
    tan_v_ = std::tan(std::clamp(0.5 * fov.vfov_rad - margin_rad, 0.0, kHalfPi - 1e-9));
  } else if (kind_ == FieldOfView::Kind::kSpherical) {
    // An elevation limit at +-90 degrees is no border (the pole is inside the view).
    sin_lo_ = fov.el_min_rad <= -kHalfPi ? -2.0 : std::sin(std::clamp(fov.el_min_rad + margin_rad, -kHalfPi, kHalfPi));
    sin_hi_ = fov.el_max_rad >= kHalfPi ? 2.0 : std::sin(std::clamp(fov.el_max_rad - margin_rad, -kHalfPi, kHalfPi));
  }
}

unsigned ViewBorderTest::Borders(const Eigen::Vector3d& d) const {
  switch (kind_) {
    case FieldOfView::Kind::kPinhole: {
      if (!(d.x() > 0.0)) return kBehind;
      unsigned b = 0;
      if (d.y() >= tan_h_ * d.x()) b |= kPlusY;
      if (d.y() <= -tan_h_ * d.x()) b |= kMinusY;
      if (d.z() >= tan_v_ * d.x()) b |= kPlusZ;
      if (d.z() <= -tan_v_ * d.x()) b |= kMinusZ;
      return b;
    }
    case FieldOfView::Kind::kSpherical: {
      const double r = d.norm();
      if (!(r > 0.0)) return kBelow | kAbove;
      return (d.z() <= sin_lo_ * r ? kBelow : 0U) | (d.z() >= sin_hi_ * r ? kAbove : 0U);
    }
    case FieldOfView::Kind::kUnbounded:
      break;
  }
  return 0;
}

}  // namespace dynfly

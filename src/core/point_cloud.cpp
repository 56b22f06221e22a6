#include "dynfly/core/point_cloud.hpp"

#include <cmath>
#include <string>

namespace dynfly {

Status PointCloud::Check() const {
  if (!std::isfinite(stamp_s)) return Status::Invalid("point cloud stamp is not finite");
  if (!labels.empty() && labels.size() != points.size()) {
    return Status::Invalid("point cloud has " + std::to_string(points.size()) + " points but " +
                           std::to_string(labels.size()) + " labels");
  }
  for (std::size_t i = 0; i < points.size(); ++i) {
    const Point& p = points[i];
    if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z) ||
        !std::isfinite(p.dt_s) || p.dt_s < 0.0F) {
      return Status::Invalid("point " + std::to_string(i) + " is not finite or has a negative time offset");
    }
  }
  return Status::Ok();
}

}  // namespace dynfly

// Point clouds with per-point time offset and label (spec 00, spec 20).
#pragma once

#include <cstdint>
#include <vector>

#include "dynfly/core/geometry.hpp"
#include "dynfly/core/status.hpp"

namespace dynfly {

// One measured point: position in the cloud's frame and time offset from the frame stamp.
struct Point {
  float x = 0.0F;
  float y = 0.0F;
  float z = 0.0F;
  float dt_s = 0.0F;  // capture time minus the frame stamp [s], >= 0

  Eigen::Vector3f xyz() const { return {x, y, z}; }
};
static_assert(sizeof(Point) == 16, "Point is written to disk as 4 float32");

// What the navigation stack believes about a point.
enum class PointLabel : std::uint8_t { kUnknown = 0, kStatic = 1, kDynamic = 2 };

// SemanticKITTI-MOS class ids (spec 20): the low 16 bits of a .label word.
inline constexpr std::uint32_t kKittiStatic = 9;
inline constexpr std::uint32_t kKittiMoving = 251;

// Ground truth about a point, known only to the simulator; used for scoring, never by the stack.
struct PointTruth {
  std::uint32_t object_id = 0;  // 0: ground; moving objects 1..M; static objects after them
  bool moving = false;          // on a moving object, in motion then (sim::kInMotionMps)
};

// The SemanticKITTI label word: class id in the low 16 bits, instance (object) id in the high.
inline std::uint32_t KittiLabelWord(const PointTruth& t) {
  return ((t.object_id & 0xFFFFu) << 16) | (t.moving ? kKittiMoving : kKittiStatic);
}

// A frame of points in one frame of reference (the sensor frame S at `stamp_s` unless the
// producer says otherwise). `labels` is empty or has one entry per point.
struct PointCloud {
  double stamp_s = 0.0;
  std::vector<Point> points;
  std::vector<PointLabel> labels;

  std::size_t size() const { return points.size(); }
  bool empty() const { return points.empty(); }
  void clear() {
    points.clear();
    labels.clear();
  }
  // Ok if every coordinate is finite, time offsets are >= 0 and labels are empty or aligned.
  Status Check() const;
};

}  // namespace dynfly

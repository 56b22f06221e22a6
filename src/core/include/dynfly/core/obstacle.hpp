// Obstacles as the perception stack sees them: cuboids and tracks with predictions (spec 20).
#pragma once

#include <cstdint>

#include "dynfly/core/trajectory.hpp"

namespace dynfly {

// Axis-aligned cuboid in W: center and half size per axis [m].
struct Cuboid {
  Eigen::Vector3d center_W = Eigen::Vector3d::Zero();
  Eigen::Vector3d half_size = Eigen::Vector3d::Zero();

  bool Contains(const Eigen::Vector3d& p_W) const {
    return ((p_W - center_W).cwiseAbs().array() <= half_size.array()).all();
  }
};

// How a track's motion is modelled for prediction.
enum class MotionClass : std::uint8_t { kUnknown = 0, kConstantVelocity = 1, kFreeFall = 2 };

// A tracked dynamic obstacle: the output of `track` for the map and the MPC.
struct TrackedObstacle {
  std::uint32_t id = 0;
  Cuboid box;                                       // current estimate
  Eigen::Vector3d v_W = Eigen::Vector3d::Zero();    // current velocity estimate [m/s]
  MotionClass motion = MotionClass::kUnknown;
  PolynomialTrajectory prediction;                  // center position over the horizon
  double last_seen_s = 0.0;                         // time of its last detection (the map trails unseen tracks)
  int detections = 0;

  double Speed() const { return v_W.norm(); }
};

}  // namespace dynfly

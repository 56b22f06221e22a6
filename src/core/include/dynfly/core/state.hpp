// Vehicle state, odometry and the command the stack sends to the vehicle (spec 00, spec 10).
#pragma once

#include <cmath>

#include "dynfly/core/geometry.hpp"

namespace dynfly {

// Full rigid-body state of the vehicle, all in W except the body rates.
struct VehicleState {
  double t_s = 0.0;
  Pose T_WB;                                          // body pose in the world
  Eigen::Vector3d v_WB_W = Eigen::Vector3d::Zero();   // velocity [m/s], world frame
  Eigen::Vector3d w_WB_B = Eigen::Vector3d::Zero();   // body rates [rad/s], body frame
  Eigen::Vector3d a_WB_W = Eigen::Vector3d::Zero();   // acceleration [m/s^2], world frame
  bool AllFinite() const {
    return std::isfinite(t_s) && T_WB.AllFinite() && v_WB_W.allFinite() && w_WB_B.allFinite() &&
           a_WB_W.allFinite();
  }
};

// What a localization source (LIO, or the simulator) reports: pose and velocity at a time.
struct Odometry {
  double t_s = 0.0;     // the time the measurement refers to
  Pose T_WB;
  Eigen::Vector3d v_WB_W = Eigen::Vector3d::Zero();
  Eigen::Vector3d w_WB_B = Eigen::Vector3d::Zero();
};

// The autopilot's rate-mode input: collective thrust along body z and body rates.
struct RateThrustCommand {
  double t_s = 0.0;                                      // time the command was issued
  double thrust_n = 0.0;                                 // collective thrust [N]
  Eigen::Vector3d w_cmd_B = Eigen::Vector3d::Zero();     // commanded body rates [rad/s]
  bool AllFinite() const { return std::isfinite(t_s) && std::isfinite(thrust_n) && w_cmd_B.allFinite(); }
};

}  // namespace dynfly

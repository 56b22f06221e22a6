// Motion models of moving objects (spec 10): the object's center as a function of time.
//
// Each model is evaluated on the object's own clock tau = t - t_clock0, where t_clock0 is 0,
// or the trigger time for objects that appear when the vehicle comes near (sudden appearance).
// Evaluation is O(1) except `waypoints` (O(n) in the number of vertices).
#pragma once

#include <variant>
#include <vector>

#include <Eigen/Core>

namespace dynfly::sim {

struct MotionState {
  Eigen::Vector3d p_W = Eigen::Vector3d::Zero();
  Eigen::Vector3d v_W = Eigen::Vector3d::Zero();
  bool exists = true;  // false: removed (a ball that landed with remove_on_ground)
};

// Back and forth between a and b at constant speed; instantaneous reversals at a and b.
// phase in [0, 1) places the object along its cycle at tau = 0: 0 at a heading to b, 0.5 at b.
struct Reciprocating {
  Eigen::Vector3d a_W = Eigen::Vector3d::Zero();
  Eigen::Vector3d b_W = Eigen::Vector3d::UnitY();
  double speed_mps = 1.0;
  double phase = 0.0;
  double PeriodS() const { return 2.0 * (b_W - a_W).norm() / speed_mps; }
};

// A ball on a massless string of length L about a pivot, exact (non-linear) pendulum motion,
// swinging in the vertical plane with azimuth plane_yaw_rad, amplitude theta0 < pi.
// phase in [0, 1): fraction of a period at tau = 0; 0 starts at +theta0 at rest.
struct Pendulum {
  Eigen::Vector3d pivot_W = Eigen::Vector3d(0, 0, 4);
  double length_m = 2.0;
  double amplitude_rad = 0.6;
  double plane_yaw_rad = 0.0;
  double phase = 0.0;
  // Exact period 4 K(sin(theta0/2)) sqrt(L/g) [s].
  double PeriodS() const;
  // Swing angle from the downward vertical and its rate at tau.
  void Angle(double tau_s, double& theta, double& theta_dot) const;
};

// A thrown ball: held at p0 until release, then free fall under gravity until its center
// reaches ground_contact_z_m (the radius above the ground); then it rests there, or is removed.
struct Ballistic {
  double release_time_s = 0.0;
  Eigen::Vector3d p0_W = Eigen::Vector3d(0, 0, 1);
  Eigen::Vector3d v0_W = Eigen::Vector3d::Zero();
  bool remove_on_ground = false;
  double ground_contact_z_m = 0.0;
  double LandingTimeS() const;  // release time + time of flight
};

// Constant speed along a polyline; with loop, the last vertex connects back to the first and
// the walk repeats, otherwise the object stops at the last vertex. phase in [0, 1): fraction
// of the path length covered at tau = 0.
struct Waypoints {
  std::vector<Eigen::Vector3d> points_W;
  double speed_mps = 1.0;
  bool loop = false;
  double phase = 0.0;
};

// Constant velocity from start, beginning to move at start_time_s (held at start before).
struct Linear {
  Eigen::Vector3d start_W = Eigen::Vector3d::Zero();
  Eigen::Vector3d velocity_W = Eigen::Vector3d::Zero();
  double start_time_s = 0.0;
};

using MotionModel = std::variant<Reciprocating, Pendulum, Ballistic, Waypoints, Linear>;

const char* MotionModelName(const MotionModel& model);
MotionState Evaluate(const MotionModel& model, double tau_s);

// Jacobi elliptic functions sn, cn, dn of argument u and modulus k (0 <= k < 1), by the
// arithmetic-geometric mean; and the complete elliptic integral of the first kind K(k).
void JacobiSnCnDn(double u, double k, double& sn, double& cn, double& dn);
double EllipticK(double k);

}  // namespace dynfly::sim

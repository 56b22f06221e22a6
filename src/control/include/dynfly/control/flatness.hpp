// Differential flatness of the quadrotor (spec 40 section 5; Mellinger and Kumar, ICRA 2011;
// Faessler, Franchi, Scaramuzza, RA-L 2018): from the MPC's acceleration a, jerk j and a yaw
// reference (psi, psi') to the collective thrust and body rates of an autopilot in rate mode
// (what dynfly::sim::Quadrotor takes).
//
//   t   = a + g e_z + c_d v          thrust acceleration (c_d: linear drag, 0 unless compensated)
//   z_B = t / |t|,  x_C = (cos psi, sin psi, 0),  y_B = (z_B x x_C) / |z_B x x_C|,  x_B = y_B x z_B
//   t'  = j + c_d a,  h = (t' - (z_B . t') z_B) / |t|      (= dz_B/dt)
//   p = -h . y_B,  q = h . x_B
//   r = (psi' (y_B . y_C) - (x_C x x_B) . h) / |z_B x x_C|,  y_C = (-sin psi, cos psi, 0)
//   thrust f = m t . z_B,now  (projected on the vehicle's current body z, not the desired one)
// r is exact for this heading parametrization (psi is the heading of x_B's horizontal
// projection); at small tilt it is psi' z_B . e_z, the spec's form.
// Degenerate cases: |t| below min_thrust_accel_mps2 (free fall has no attitude) keeps |t| at
// that value along t, or along e_z when t = 0; z_B parallel to x_C (90 degrees of pitch) takes
// y_B from y_C instead. Both are reported.
//
// HoverThrottleEstimator: IPC's scalar Kalman estimate for a normalized-throttle autopilot. The
// state is k, the thrust acceleration per unit throttle [m/s^2], with hover throttle g / k; each
// measurement is the specific thrust s measured along body z while throttle c was applied,
// s = k c + noise, so the filter is linear in k. Throttle(s) = s / k, clamped.
#pragma once

#include "dynfly/core/options.hpp"
#include "dynfly/core/state.hpp"

namespace dynfly::control {

struct FlatnessOptions {
  double mass_kg = 1.5;                 // vehicle mass; the simulator's default (spec 10)
  double drag_per_s = 0.0;              // linear drag compensated in t (c_d); 0: none, as IPC
  double min_thrust_accel_mps2 = 0.5;   // |t| is kept at least this; ours

  template <class Self, class V>
  static void VisitFields(Self& s, V& v) {
    v("mass_kg", s.mass_kg, "kg", "vehicle mass: thrust = mass * thrust acceleration");
    v("drag_per_s", s.drag_per_s, "1/s", "linear drag compensated in the thrust acceleration (0: none)");
    v("min_thrust_accel_mps2", s.min_thrust_accel_mps2, "m/s^2", "lower limit of |t| (commanded free fall)");
  }
  Status Validate() const;
};

// The flat outputs and their derivatives at one time.
struct FlatInput {
  Eigen::Vector3d a_W = Eigen::Vector3d::Zero();  // acceleration [m/s^2]
  Eigen::Vector3d j_W = Eigen::Vector3d::Zero();  // jerk [m/s^3]
  Eigen::Vector3d v_W = Eigen::Vector3d::Zero();  // velocity, for drag compensation [m/s]
  double yaw_rad = 0.0;
  double yaw_rate_radps = 0.0;
};

struct FlatOutput {
  double thrust_n = 0.0;                                  // m t . z_B,now
  double thrust_accel_mps2 = 0.0;                         // |t|
  Eigen::Quaterniond q_WB = Eigen::Quaterniond::Identity();  // desired attitude [x_B y_B z_B]
  Eigen::Vector3d w_B = Eigen::Vector3d::Zero();          // body rates p, q, r [rad/s]
  bool degenerate = false;                                // |t| was raised, or z_B was parallel to x_C
};

// Never throws; a non-finite input gives a hover output (thrust m g along the current z, no
// rates) with degenerate set.
FlatOutput Flatness(const FlatInput& in, const Eigen::Quaterniond& q_WB_now, const FlatnessOptions& options);
RateThrustCommand ToRateThrustCommand(const FlatOutput& out, double t_s);

// Yaw pointing along the path: the heading of direction_W's horizontal part, approached from
// previous_yaw_rad at most max_yaw_rate_radps; below min_horizontal_m of horizontal length the
// yaw is held. yaw_rate is the step taken over dt_s.
struct YawReference {
  double yaw_rad = 0.0;
  double yaw_rate_radps = 0.0;
};
YawReference YawAlongPath(const Eigen::Vector3d& direction_W, double previous_yaw_rad, double dt_s,
                          double max_yaw_rate_radps, double min_horizontal_m = 0.05);
// Wraps an angle to (-pi, pi].
double WrapAngle(double a_rad);

struct HoverThrottleOptions {
  double initial_hover_throttle = 0.3;     // prior; a typical racing quadrotor, ours
  double initial_std = 0.1;                // prior std of the hover throttle; ours
  double process_std_per_update = 1e-3;    // random walk of the hover throttle per update (battery sag); ours
  double measurement_std_mps2 = 0.5;       // noise of the specific-thrust measurement; ours
  double min_throttle = 0.02;              // output range, and the smallest throttle that informs the filter
  double max_throttle = 1.0;

  template <class Self, class V>
  static void VisitFields(Self& s, V& v) {
    v("initial_hover_throttle", s.initial_hover_throttle, "-", "prior hover throttle");
    v("initial_std", s.initial_std, "-", "prior standard deviation of the hover throttle");
    v("process_std_per_update", s.process_std_per_update, "-", "random-walk standard deviation of the hover throttle per update");
    v("measurement_std_mps2", s.measurement_std_mps2, "m/s^2", "standard deviation of the specific-thrust measurement");
    v("min_throttle", s.min_throttle, "-", "lower throttle limit; smaller throttles do not update the filter");
    v("max_throttle", s.max_throttle, "-", "upper throttle limit");
  }
  Status Validate() const;
};

class HoverThrottleEstimator {
 public:
  explicit HoverThrottleEstimator(const HoverThrottleOptions& options = {});  // throws dynfly::Error on invalid options

  // One measurement: throttle c was applied and the specific thrust s (accelerometer z, or
  // (a_W - g_W) . z_B) was measured. Ignored (false) if not finite or c < min_throttle.
  bool Update(double throttle, double specific_thrust_mps2);
  // The throttle for a thrust acceleration, s / k clamped to [min_throttle, max_throttle].
  double Throttle(double thrust_accel_mps2) const;
  double hover_throttle() const;
  double hover_throttle_std() const;  // first-order: std(k) g / k^2
  void Reset();

 private:
  HoverThrottleOptions options_;
  double k_ = 0.0;    // thrust acceleration per unit throttle [m/s^2]
  double var_ = 0.0;  // its variance
};

}  // namespace dynfly::control

// Rigid-body quadrotor driven by collective thrust and body rates, as an autopilot in rate
// mode takes them (spec 10).
//
// State x = (p_W, v_W, q_WB, w_B, f) with f the actual collective thrust [N]. Dynamics:
//   p' = v
//   v' = (f / m) R(q) e_z + g - c_d v            (g = -9.81 e_z, linear drag c_d [1/s])
//   q' = 1/2 q (x) (0, w)
//   w' = (sat(w_cmd) - w) / tau_w                (first-order rate loop, |w_cmd| <= w_max per axis)
//   f' = (clamp(f_cmd, 0, f_max) - f) / tau_f    (first-order thrust loop)
// integrated with classical RK4 (default 1 kHz); q is renormalized after each step.
#pragma once

#include "dynfly/core/options.hpp"
#include "dynfly/core/state.hpp"

namespace dynfly::sim {

struct VehicleOptions {
  double mass_kg = 1.5;               // spec 10 default
  double thrust_to_weight = 4.0;      // max thrust / (m g); the IPC vehicle, spec 10
  double drag_per_s = 0.1;            // linear drag coefficient c_d; spec 10
  double collision_radius_m = 0.25;   // body with propellers; spec 10 (planner d_rad 0.3 m is larger)
  double rate_tau_s = 0.03;           // body-rate loop time constant; spec 10
  double thrust_tau_s = 0.02;         // thrust loop time constant; spec 10
  double max_body_rate_radps = 10.0;  // per-axis command saturation; our choice (racing autopilots allow ~15)
  double physics_dt_s = 0.001;        // RK4 step, 1 kHz; spec 10

  double MaxThrustN() const { return thrust_to_weight * mass_kg * kGravityMps2; }
  double HoverThrustN() const { return mass_kg * kGravityMps2; }

  template <class Self, class V>
  static void VisitFields(Self& s, V& v) {
    v("mass_kg", s.mass_kg, "kg", "vehicle mass");
    v("thrust_to_weight", s.thrust_to_weight, "-", "maximum collective thrust over weight");
    v("drag_per_s", s.drag_per_s, "1/s", "linear drag: acceleration -drag * velocity");
    v("collision_radius_m", s.collision_radius_m, "m", "a trial fails when an obstacle comes closer to the center");
    v("rate_tau_s", s.rate_tau_s, "s", "first-order time constant of the body-rate loop");
    v("thrust_tau_s", s.thrust_tau_s, "s", "first-order time constant of the thrust loop");
    v("max_body_rate_radps", s.max_body_rate_radps, "rad/s", "per-axis limit of the commanded body rates");
    v("physics_dt_s", s.physics_dt_s, "s", "RK4 integration step");
  }
  Status Validate() const;
};

class Quadrotor {
 public:
  explicit Quadrotor(const VehicleOptions& options);

  // Places the vehicle at rest (or at the given state); actual thrust starts at hover.
  void Reset(const VehicleState& state);
  // Advances by dt_s (<= a few physics steps) under the held command. Non-finite command
  // entries are treated as zero rates / hover thrust: the simulator never propagates NaN.
  void Step(double dt_s, const RateThrustCommand& cmd);
  // Advances to t_s in steps of at most physics_dt_s.
  void AdvanceTo(double t_s, const RateThrustCommand& cmd);

  const VehicleState& state() const { return state_; }
  double thrust_n() const { return thrust_n_; }
  const VehicleOptions& options() const { return options_; }

 private:
  struct X {
    Eigen::Vector3d p, v;
    Eigen::Quaterniond q;
    Eigen::Vector3d w;
    double f;
  };
  struct Dx {
    Eigen::Vector3d dp, dv;
    Eigen::Vector4d dq;  // (x, y, z, w) coefficient rates
    Eigen::Vector3d dw;
    double df;
  };
  Dx Derivative(const X& x, double f_cmd, const Eigen::Vector3d& w_cmd) const;
  static X Add(const X& x, const Dx& d, double h);

  VehicleOptions options_;
  VehicleState state_;
  double thrust_n_ = 0.0;
};

}  // namespace dynfly::sim

// The DynIPC model predictive controller (spec 40 section 3; the paper's eq. 3 and 4, after
// IPC, Liu et al. RA-L 2023).
//
// Model, per axis i: triple integrator, state [p, v, a], input u = jerk, held constant over
// each step of dt (exact zero-order hold):
//   x_{n+1} = [1 dt dt^2/2; 0 1 dt; 0 0 1] x_n + [dt^3/6; dt^2/2; dt] u_n.
// Condensed: with U = [u_0; ...; u_{N-1}] in R^{3N} (time-major: U[3k + i] = u_k on axis i) and
// t_n = n dt, every state of steps n = 1..N is affine in U:
//   p_n = p_0 + v_0 t_n + a_0 t_n^2/2 + sum_{k<n} gp_{n-k} u_k,  gp_s = dt^3 (s^3 - (s-1)^3) / 6
//   v_n = v_0 + a_0 t_n + sum_{k<n} gv_{n-k} u_k,                  gv_s = dt^2 (s^2 - (s-1)^2) / 2
//   a_n = a_0 + sum_{k<n} dt u_k.
// Cost (eq. 4), weights scalar per axis:
//   J = sum_{n=1..N} [ Rp |p_n - pref_n|^2 - s_n Ro sum_{k in K_n} |p_n - pobs_{n,k}|^2 ]
//       + Ru sum_{k<N} |u_k|^2 + Rc sum_{k<N-1} |u_{k+1} - u_k|^2 + RvN |v_N|^2 + RaN |a_N|^2,
//   K_n = the predicted obstacle positions of step n within d_dyn of pref_n.
// Per step the positional weight is W_n = Rp - s_n Ro |K_n|. With s_n = 1 this needs
// Ro |K_n| < Rp; we keep W_n >= (1 - f) Rp > 0 by scaling the step's obstacle weights with
// s_n = min(1, f Rp / (Ro |K_n|)), f = max_obstacle_weight_fraction (so with the paper's weights
// up to 7 obstacles at one step count in full). Then the Hessian is positive definite for any
// Ru, Rc, RvN, RaN >= 0 (the positions p_1..p_N determine U: the map is triangular with
// gp_1 != 0), and the QP is convex. The QP is J = 1/2 U'PU + q'U + const with
//   P = 2 (Gp' diag(W) Gp + RvN gv_N gv_N' + RaN ga_N ga_N' + Ru I + Rc D'D)   per axis,
// D the (N-1) x N first difference; D'D is written in full (both off-diagonals), so the
// smoothness term survives a solver that reads one triangle (IPC's bug).
// Constraints, as QP rows grouped by step (sized once for 9N + max_corridor_rows rows): for
// n = 1..N the jerks u_{n-1} (3 rows), then v_n and a_n (3 each), then the step's half-spaces:
//   |u_k,i| <= max_jerk,  |v_n,i| <= max_velocity,
//   -a_xy <= a_n,x, a_n,y <= a_xy,  -a_down <= a_n,z <= a_up,
//   c_r' p_n <= d_r for every half-space r of step n (normalized to |c_r| = 1);
// unused rows are loose (zero, infinite bounds). Every row of step n is zero from column 3n on
// (causality), which the solver exploits as one dense block per step.
// An initial state beyond the velocity or acceleration limits would make the QP infeasible for
// a while whatever U is: the bounds of the steps concerned are widened to what maximal braking
// reaches (exact per axis: the greedy jerk sequence that is optimal step by step), and the
// result says so. Likewise a half-space that no jerk sequence within the jerk limit can satisfy
// at its step (c'p_n >= c'(free response) - max_jerk |c|_1 t_n^3 / 6 > d, e.g. the current
// position outside it) is moved out to that reachable value; several such rows may still
// contradict each other, which the fallback below handles.
// Per tick (Solve): build P (only when the obstacle weights change), q, the corridor rows and
// the bounds in preallocated storage; warm start from the last good solution shifted by the
// elapsed time (by one step when the ticks are dt apart: U'[k] = U[k + s] interpolated, the last
// held; the duals likewise); solve. On a failed solve (any status but solved, or
// solved_inaccurate with accept_inaccurate), IPC's fallback: the command comes from the last good
// plan at the elapsed time (jerk u at index floor(elapsed / dt), clamped to N - 1), and the
// result reports it. With no good plan yet the command is a hover (zero acceleration and jerk).
// The command is the plan's state at command_lookahead_s after the input state, its jerk u_0;
// it is always finite and within the limits (clamped, and reported when clamping changed it).
// Solve never throws and never allocates, but for the message of a refused input and when
// dump_qp_dir is set.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "dynfly/control/qp_solver.hpp"
#include "dynfly/core/trajectory.hpp"

namespace dynfly::control {

// The half-space n'p <= d (n need not be unit: the MPC normalizes it).
struct HalfSpace {
  Eigen::Vector3d n = Eigen::Vector3d::UnitX();
  double d = 0.0;
};

// The QP settings the MPC starts from: OSQP's defaults but scaling_iterations = 1 and
// max_iterations = 2000 (measured choices, docs/control.md).
QpSettings MpcQpSettings();

struct MpcOptions {
  int horizon_steps = 15;                         // N; spec 40 / the paper
  double step_s = 0.1;                            // dt; spec 40
  double weight_position = 200.0;                 // Rp; the paper
  double weight_jerk = 0.0;                       // Ru; the paper
  double weight_jerk_change = 0.0;                // Rc; the paper
  double weight_obstacle = 20.0;                  // Ro; the paper
  double weight_terminal_velocity = 30.0;         // RvN; the paper
  double weight_terminal_acceleration = 30.0;     // RaN; the paper
  double obstacle_range_m = 0.8;                  // d_dyn; the paper
  double max_obstacle_weight_fraction = 0.75;     // f: one step's obstacle weights sum to at most f Rp; ours
  double max_velocity_mps = 4.0;                  // per axis; spec 40
  double max_jerk_mps3 = 20.0;                    // per axis; spec 40
  double max_acceleration_xy_mps2 = 2.0 * kGravityMps2;    // |a_x|, |a_y|; spec 40
  double max_acceleration_up_mps2 = 2.0 * kGravityMps2;    // a_z upper bound; spec 40
  double max_acceleration_down_mps2 = kGravityMps2;        // -a_z upper bound; spec 40
  int max_corridor_rows = 400;                    // preallocated corridor rows over the horizon; ours (IPC: 2 polytopes)
  double command_lookahead_s = 0.01;              // the command is the plan at this time; one 100 Hz tick, ours
  bool accept_inaccurate = true;                  // solved_inaccurate counts as a solution; ours
  std::string dump_qp_dir;                        // if set, every QP is written there as JSON (allocates)
  QpSettings qp = MpcQpSettings();                // documented in docs/control.md

  template <class Self, class V>
  static void VisitFields(Self& s, V& v) {
    v("horizon_steps", s.horizon_steps, "-", "N, the number of MPC steps");
    v("step_s", s.step_s, "s", "dt, the duration of one MPC step");
    v("weight_position", s.weight_position, "-", "Rp, weight of the distance to the reference");
    v("weight_jerk", s.weight_jerk, "-", "Ru, weight of the jerk");
    v("weight_jerk_change", s.weight_jerk_change, "-", "Rc, weight of the jerk difference between steps");
    v("weight_obstacle", s.weight_obstacle, "-", "Ro, weight of the distance to each near predicted obstacle (subtracted)");
    v("weight_terminal_velocity", s.weight_terminal_velocity, "-", "RvN, weight of the final velocity");
    v("weight_terminal_acceleration", s.weight_terminal_acceleration, "-", "RaN, weight of the final acceleration");
    v("obstacle_range_m", s.obstacle_range_m, "m", "d_dyn: obstacles within this of the step's reference count");
    v("max_obstacle_weight_fraction", s.max_obstacle_weight_fraction, "-",
      "one step's obstacle weights sum to at most this fraction of Rp");
    v("max_velocity_mps", s.max_velocity_mps, "m/s", "velocity limit per axis");
    v("max_jerk_mps3", s.max_jerk_mps3, "m/s^3", "jerk limit per axis");
    v("max_acceleration_xy_mps2", s.max_acceleration_xy_mps2, "m/s^2", "limit of |a_x| and |a_y|");
    v("max_acceleration_up_mps2", s.max_acceleration_up_mps2, "m/s^2", "upper limit of a_z");
    v("max_acceleration_down_mps2", s.max_acceleration_down_mps2, "m/s^2", "upper limit of -a_z");
    v("max_corridor_rows", s.max_corridor_rows, "-", "corridor half-spaces over the horizon, preallocated");
    v("command_lookahead_s", s.command_lookahead_s, "s", "the command is the plan's state this long after the input state");
    v("accept_inaccurate", s.accept_inaccurate, "-", "a solved_inaccurate QP counts as a solution");
    v("dump_qp_dir", s.dump_qp_dir, "-", "write every QP to this folder in the dynfly qp JSON format (empty: no)");
  }
  Status Validate() const;
};

// The inputs of one tick. Steps are n = 1..N, stored at index n - 1.
struct MpcInput {
  double t_s = 0.0;                                       // time of the state
  Eigen::Vector3d p_W = Eigen::Vector3d::Zero();          // x0: position (odometry)
  Eigen::Vector3d v_W = Eigen::Vector3d::Zero();          // velocity (odometry)
  Eigen::Vector3d a_W = Eigen::Vector3d::Zero();          // acceleration (last command or an estimate)
  std::vector<Eigen::Vector3d> reference_W;               // N reference points
  std::vector<std::vector<HalfSpace>> corridor;           // N lists of half-spaces, or none at all
  std::vector<std::vector<Eigen::Vector3d>> obstacles_W;  // N lists of predicted obstacle positions, or none
};

enum class MpcStatus : std::uint8_t {
  kOptimal = 0,  // the command comes from this tick's QP solution
  kFallback,     // the QP failed (or the input was refused): the command comes from the last good plan
  kHold,         // no good plan to fall back on: hover command
};
const char* ToString(MpcStatus s);

// The reference for the flatness stage: the plan's state at the command time and its jerk.
struct MpcCommand {
  double t_s = 0.0;
  Eigen::Vector3d p_W = Eigen::Vector3d::Zero();
  Eigen::Vector3d v_W = Eigen::Vector3d::Zero();
  Eigen::Vector3d a_W = Eigen::Vector3d::Zero();
  Eigen::Vector3d j_W = Eigen::Vector3d::Zero();
};

struct MpcResult {
  MpcStatus status = MpcStatus::kHold;
  QpStatus qp_status = QpStatus::kUnsolved;
  Status input;                     // not ok: the input refused, naming the field (then no QP ran)
  MpcCommand command;
  bool command_clamped = false;     // the command was outside the limits (or not finite) and was clamped
  bool bounds_relaxed = false;      // the initial state needed wider velocity/acceleration bounds
  int corridor_rows = 0;
  int corridor_rows_relaxed = 0;    // half-spaces moved out to the current position
  int obstacle_terms = 0;           // (step, obstacle) pairs in the cost
  bool obstacle_weights_scaled = false;
  int qp_iterations = 0;
  double qp_solve_us = 0.0;
  double build_us = 0.0;            // building the QP data and the warm start
  double total_us = 0.0;
  double fallback_age_s = 0.0;      // age of the plan the command comes from (0 when kOptimal)
  double cost = 0.0;                // J of this tick's plan (QP objective + constant); NaN if no solution
};

// How far a point moving at v (m/s) with acceleration a along one direction still travels
// along it under maximal braking: jerk -max_jerk until the deceleration is max_acc, then held
// until it stops (the MPC's model with its jerk and acceleration limits); 0 when it does not
// move that way. Integrated in 1 ms steps, O((v + a) / max_acc / 1 ms); within v * 1 ms of the
// closed form.
double StoppingDistance(double v, double a, double max_acc, double max_jerk);

class Mpc {
 public:
  explicit Mpc(const MpcOptions& options = {});  // throws dynfly::Error on invalid options

  // One tick. Never throws; allocates only for the message of a refused input or to dump QPs.
  MpcResult Solve(const MpcInput& input);
  // Forgets the warm start and the last good plan.
  void Reset();
  // Replaces the QP settings (e.g. a tighter tolerance); refused without change if invalid.
  Status SetQpSettings(const QpSettings& settings);

  // The last good plan: N + 1 samples from its input state (t_s of the input), and its N jerks.
  bool has_plan() const { return has_plan_; }
  const SampledTrajectory& plan() const { return plan_; }
  const std::vector<Eigen::Vector3d>& plan_jerks() const { return plan_jerks_; }
  // The state of the last good plan at time t_s (clamped to its horizon).
  TrajectorySample PlanAt(double t_s) const;

  // The QP data of the last tick (tests, dumps): P, q, A, l, u; and the cost's constant term.
  const Eigen::MatrixXd& P() const { return P_; }
  const Eigen::VectorXd& q() const { return q_; }
  const Eigen::MatrixXd& A() const { return A_; }
  const Eigen::VectorXd& l() const { return l_; }
  const Eigen::VectorXd& u() const { return u_; }
  double cost_constant() const { return cost_constant_; }
  int rows_used() const { return rows_last_; }
  QpProblem CurrentQp() const;  // a copy (allocates)
  const QpSolver& solver() const { return solver_; }
  const MpcOptions& options() const { return options_; }

 private:
  Status CheckInput(const MpcInput& in) const;
  void BuildCost(const MpcInput& in, MpcResult& r);
  void BuildConstraints(const MpcInput& in, MpcResult& r);
  void BuildWarmStart(double t_s);
  void StorePlan(const MpcInput& in);
  void Fallback(const MpcInput& in, MpcResult& r);
  void FinishCommand(const MpcInput& in, MpcResult& r);
  void Dump();

  MpcOptions options_;
  int N_ = 15;
  int n_ = 45;
  int box_rows_ = 135;
  double a_lo_[3], a_hi_[3];
  // gp_s, gv_s for s = 1..N (index s - 1).
  std::vector<double> gp_, gv_;
  // Per-axis Hessian blocks: the base without the position term, and its last W.
  Eigen::MatrixXd H_base_, H_axis_;
  Eigen::MatrixXd Gp_;  // N x N: row n-1 = step n, Gp(n-1, k) = gp_{n-k}
  std::vector<double> W_, W_last_;
  // Per-tick scratch.
  Eigen::MatrixXd b_;   // N x 3: Rp pref - s Ro sum pobs
  Eigen::MatrixXd fp_, fv_, fa_;  // N x 3 free response
  Eigen::VectorXd tmp_n_;

  // QP data.
  Eigen::MatrixXd P_, A_;
  Eigen::VectorXd q_, l_, u_;
  double cost_constant_ = 0.0;
  bool p_changed_ = false, a_changed_ = false;  // this tick changed P / A
  bool resync_ = false;                          // a solver update was refused: resend P and A
  int corridor_rows_ = 0, rows_last_ = 0;  // corridor rows and all rows used, this tick
  std::vector<int> step_row_begin_, step_row_count_;  // first row of each step's block, its corridor rows
  std::vector<Eigen::Vector3d> normals_;  // unit normals of this tick's corridor rows
  double lo_v_[3], hi_v_[3], lo_a_[3], hi_a_[3];
  QpSolver solver_;

  // Last good solution and its warm-start data.
  bool has_plan_ = false;
  double plan_t_s_ = 0.0;
  Eigen::VectorXd U_good_, y_good_;
  std::vector<int> good_row_begin_, good_row_count_;
  SampledTrajectory plan_;
  std::vector<Eigen::Vector3d> plan_jerks_;
  Eigen::VectorXd x_ws_, y_ws_;
  long long dump_index_ = 0;
};

}  // namespace dynfly::control

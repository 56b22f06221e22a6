#include "dynfly/control/mpc.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

#include "dynfly/control/qp_json.hpp"
#include "dynfly/core/time.hpp"

namespace dynfly::control {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

std::string Str(int v) { return std::to_string(v); }

}  // namespace

// OSQP's defaults but: one round of Ruiz scaling per tick instead of ten (it removes the long
// tails of the unscaled problem; more rounds cost more than they save at 100 Hz,
// docs/control.md), and an iteration limit of 2000 (about 10 ms) instead of a wall-time limit,
// so that runs stay reproducible.
QpSettings MpcQpSettings() {
  QpSettings s;
  s.scaling_iterations = 1;
  s.max_iterations = 2000;
  return s;
}

const char* ToString(MpcStatus s) {
  switch (s) {
    case MpcStatus::kOptimal: return "optimal";
    case MpcStatus::kFallback: return "fallback";
    case MpcStatus::kHold: return "hold";
  }
  return "unknown";
}

Status MpcOptions::Validate() const {
  if (horizon_steps < 1 || horizon_steps > 100) {
    return Status::Invalid("horizon_steps must be in [1, 100], got " + Str(horizon_steps));
  }
  if (max_corridor_rows < 0 || max_corridor_rows > 100000) {
    return Status::Invalid("max_corridor_rows must be in [0, 100000], got " + Str(max_corridor_rows));
  }
  Status s = check::First({check::InRange("step_s", step_s, 1e-4, 10.0), check::Positive("weight_position", weight_position),
                           check::NonNegative("weight_jerk", weight_jerk),
                           check::NonNegative("weight_jerk_change", weight_jerk_change),
                           check::NonNegative("weight_obstacle", weight_obstacle),
                           check::NonNegative("weight_terminal_velocity", weight_terminal_velocity),
                           check::NonNegative("weight_terminal_acceleration", weight_terminal_acceleration),
                           check::NonNegative("obstacle_range_m", obstacle_range_m),
                           check::InRange("max_obstacle_weight_fraction", max_obstacle_weight_fraction, 0.01, 0.99),
                           check::Positive("max_velocity_mps", max_velocity_mps), check::Positive("max_jerk_mps3", max_jerk_mps3),
                           check::Positive("max_acceleration_xy_mps2", max_acceleration_xy_mps2),
                           check::Positive("max_acceleration_up_mps2", max_acceleration_up_mps2),
                           check::Positive("max_acceleration_down_mps2", max_acceleration_down_mps2),
                           check::InRange("command_lookahead_s", command_lookahead_s, 0.0, step_s)});
  if (!s.ok()) return s;
  if (!(weight_obstacle < weight_position)) {
    return Status::Invalid("weight_obstacle must be < weight_position (Ro < Rp keeps the QP convex), got " +
                           FormatFieldValue(weight_obstacle) + " >= " + FormatFieldValue(weight_position));
  }
  s = qp.Validate();
  if (!s.ok()) return Status::Invalid("qp." + s.message());
  return Status::Ok();
}

Mpc::Mpc(const MpcOptions& options) : options_(options) {
  options_.Validate().ThrowIfError("mpc");
  const MpcOptions& o = options_;
  N_ = o.horizon_steps;
  n_ = 3 * N_;
  box_rows_ = 9 * N_;
  const int m = box_rows_ + o.max_corridor_rows;
  const double dt = o.step_s;
  a_lo_[0] = a_lo_[1] = -o.max_acceleration_xy_mps2;
  a_hi_[0] = a_hi_[1] = o.max_acceleration_xy_mps2;
  a_lo_[2] = -o.max_acceleration_down_mps2;
  a_hi_[2] = o.max_acceleration_up_mps2;

  gp_.resize(N_);
  gv_.resize(N_);
  for (int s = 1; s <= N_; ++s) {
    gp_[s - 1] = dt * dt * dt * (std::pow(s, 3) - std::pow(s - 1, 3)) / 6.0;
    gv_[s - 1] = dt * dt * (std::pow(s, 2) - std::pow(s - 1, 2)) / 2.0;
  }
  Gp_.setZero(N_, N_);
  for (int n = 1; n <= N_; ++n) {
    for (int k = 0; k < n; ++k) Gp_(n - 1, k) = gp_[n - k - 1];
  }
  // H_base = 2 (RvN gv_N gv_N' + RaN ga_N ga_N' + Ru I + Rc D'D), D'D tridiagonal in full.
  H_base_.setZero(N_, N_);
  for (int k = 0; k < N_; ++k) {
    for (int j = 0; j < N_; ++j) {
      H_base_(k, j) = 2.0 * (o.weight_terminal_velocity * gv_[N_ - k - 1] * gv_[N_ - j - 1] +
                             o.weight_terminal_acceleration * dt * dt);
    }
    H_base_(k, k) += 2.0 * o.weight_jerk;
  }
  for (int k = 0; k + 1 < N_; ++k) {
    const double rc2 = 2.0 * o.weight_jerk_change;
    H_base_(k, k) += rc2;
    H_base_(k + 1, k + 1) += rc2;
    H_base_(k, k + 1) -= rc2;
    H_base_(k + 1, k) -= rc2;
  }
  H_axis_.setZero(N_, N_);
  W_.assign(N_, o.weight_position);
  W_last_.assign(N_, kNaN);
  b_.setZero(N_, 3);
  fp_.setZero(N_, 3);
  fv_.setZero(N_, 3);
  fa_.setZero(N_, 3);
  tmp_n_.setZero(N_);

  P_.setZero(n_, n_);
  q_.setZero(n_);
  A_.setZero(m, n_);
  l_.setConstant(m, -kInf);
  u_.setConstant(m, kInf);
  normals_.assign(o.max_corridor_rows, Eigen::Vector3d::Zero());
  step_row_begin_.assign(N_, 0);
  step_row_count_.assign(N_, 0);
  // The nominal problem (at rest, no obstacle, no corridor) for the setup.
  MpcResult unused;
  BuildCost(MpcInput{}, unused);
  BuildConstraints(MpcInput{}, unused);
  solver_.Setup(P_, q_, A_, l_, u_, o.qp).ThrowIfError("mpc: QP setup");

  good_row_begin_.assign(N_, 0);
  good_row_count_.assign(N_, 0);
  U_good_.setZero(n_);
  y_good_.setZero(m);
  x_ws_.setZero(n_);
  y_ws_.setZero(m);
  plan_.assign(N_ + 1, TrajectorySample{});
  plan_jerks_.assign(N_, Eigen::Vector3d::Zero());
}

void Mpc::Reset() {
  has_plan_ = false;
  U_good_.setZero();
  y_good_.setZero();
}

Status Mpc::SetQpSettings(const QpSettings& settings) {
  Status s = solver_.UpdateSettings(settings);
  if (s.ok()) options_.qp = settings;
  return s;
}

QpProblem Mpc::CurrentQp() const {
  const int m = rows_last_;
  QpProblem p;
  p.P = P_;
  p.q = q_;
  p.A = A_.topRows(m);
  p.l = l_.head(m);
  p.u = u_.head(m);
  return p;
}

Status Mpc::CheckInput(const MpcInput& in) const {
  if (!std::isfinite(in.t_s)) return Status::Invalid("t_s must be finite, got " + FormatFieldValue(in.t_s));
  if (!in.p_W.allFinite() || in.p_W.cwiseAbs().maxCoeff() > 1e6) {
    return Status::Invalid("p_W must be finite and within 1e6 m, got " + FormatFieldValue(in.p_W));
  }
  if (!in.v_W.allFinite() || in.v_W.cwiseAbs().maxCoeff() > 1e3) {
    return Status::Invalid("v_W must be finite and within 1e3 m/s, got " + FormatFieldValue(in.v_W));
  }
  if (!in.a_W.allFinite() || in.a_W.cwiseAbs().maxCoeff() > 1e3) {
    return Status::Invalid("a_W must be finite and within 1e3 m/s^2, got " + FormatFieldValue(in.a_W));
  }
  if (static_cast<int>(in.reference_W.size()) != N_) {
    return Status::Invalid("reference_W has " + Str(static_cast<int>(in.reference_W.size())) + " points, expected N = " +
                           Str(N_));
  }
  for (int n = 0; n < N_; ++n) {
    if (!in.reference_W[n].allFinite() || in.reference_W[n].cwiseAbs().maxCoeff() > 1e6) {
      return Status::Invalid("reference_W[" + Str(n) + "] must be finite and within 1e6 m, got " +
                             FormatFieldValue(in.reference_W[n]));
    }
  }
  if (!in.corridor.empty()) {
    if (static_cast<int>(in.corridor.size()) != N_) {
      return Status::Invalid("corridor has " + Str(static_cast<int>(in.corridor.size())) +
                             " steps, expected N = " + Str(N_) + " (or none)");
    }
    int rows = 0;
    for (int n = 0; n < N_; ++n) {
      for (std::size_t r = 0; r < in.corridor[n].size(); ++r) {
        const HalfSpace& h = in.corridor[n][r];
        const auto name = [&] { return "corridor[" + Str(n) + "][" + Str(static_cast<int>(r)) + "]"; };
        if (!h.n.allFinite() || !(h.n.norm() > 1e-9)) {
          return Status::Invalid(name() + ".n must be a finite nonzero vector, got " + FormatFieldValue(h.n));
        }
        if (!std::isfinite(h.d) || std::abs(h.d / h.n.norm()) > 1e6) {
          return Status::Invalid(name() + ".d must be finite (within 1e6 m), got " + FormatFieldValue(h.d));
        }
      }
      rows += static_cast<int>(in.corridor[n].size());
    }
    if (rows > options_.max_corridor_rows) {
      return Status::Invalid("corridor has " + Str(rows) + " half-spaces, more than max_corridor_rows = " +
                             Str(options_.max_corridor_rows));
    }
  }
  if (!in.obstacles_W.empty()) {
    if (static_cast<int>(in.obstacles_W.size()) != N_) {
      return Status::Invalid("obstacles_W has " + Str(static_cast<int>(in.obstacles_W.size())) +
                             " steps, expected N = " + Str(N_) + " (or none)");
    }
    for (int n = 0; n < N_; ++n) {
      for (std::size_t k = 0; k < in.obstacles_W[n].size(); ++k) {
        if (!in.obstacles_W[n][k].allFinite()) {
          return Status::Invalid("obstacles_W[" + Str(n) + "][" + Str(static_cast<int>(k)) + "] must be finite, got " +
                                 FormatFieldValue(in.obstacles_W[n][k]));
        }
      }
    }
  }
  return Status::Ok();
}

// Free response, weights, P (when W changed), q and the constant of J.
void Mpc::BuildCost(const MpcInput& in, MpcResult& r) {
  const MpcOptions& o = options_;
  const double dt = o.step_s;
  const double Rp = o.weight_position, Ro = o.weight_obstacle;
  const bool has_ref = static_cast<int>(in.reference_W.size()) == N_;
  const bool has_obs = static_cast<int>(in.obstacles_W.size()) == N_;
  double constant = 0.0;
  for (int n = 1; n <= N_; ++n) {
    const double t = n * dt;
    for (int i = 0; i < 3; ++i) {
      fp_(n - 1, i) = in.p_W[i] + in.v_W[i] * t + 0.5 * in.a_W[i] * t * t;
      fv_(n - 1, i) = in.v_W[i] + in.a_W[i] * t;
      fa_(n - 1, i) = in.a_W[i];
    }
    const Eigen::Vector3d ref = has_ref ? in.reference_W[n - 1] : Eigen::Vector3d::Zero();
    int count = 0;
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    double sum_sq = 0.0;
    if (has_obs) {
      for (const Eigen::Vector3d& obs : in.obstacles_W[n - 1]) {
        if ((obs - ref).norm() > o.obstacle_range_m) continue;
        ++count;
        sum += obs;
        sum_sq += obs.squaredNorm();
      }
    }
    double s = 1.0;
    if (count > 0 && Ro * count > o.max_obstacle_weight_fraction * Rp) {
      s = o.max_obstacle_weight_fraction * Rp / (Ro * count);
      r.obstacle_weights_scaled = true;
    }
    r.obstacle_terms += count;
    W_[n - 1] = Rp - s * Ro * count;
    b_.row(n - 1) = (Rp * ref - s * Ro * sum).transpose();
    constant += Rp * ref.squaredNorm() - s * Ro * sum_sq;
  }
  if (W_ != W_last_) {
    // H_axis = H_base + 2 Gp' diag(W) Gp; P repeats it on the three axes.
    for (int k = 0; k < N_; ++k) {
      for (int j = 0; j <= k; ++j) {
        double h = 0.0;
        for (int n = k; n < N_; ++n) h += W_[n] * Gp_(n, k) * Gp_(n, j);  // Gp(n, k) = 0 for k > n
        H_axis_(k, j) = H_axis_(j, k) = H_base_(k, j) + 2.0 * h;
      }
    }
    for (int k = 0; k < N_; ++k) {
      for (int j = 0; j < N_; ++j) {
        for (int i = 0; i < 3; ++i) P_(3 * k + i, 3 * j + i) = H_axis_(k, j);
      }
    }
    W_last_ = W_;
    p_changed_ = true;
  }
  // q = 2 [Gp' (W fp - b) + RvN gv_N fv_N + RaN ga_N fa_N] per axis.
  const double RvN = o.weight_terminal_velocity, RaN = o.weight_terminal_acceleration;
  for (int i = 0; i < 3; ++i) {
    for (int n = 0; n < N_; ++n) {
      tmp_n_[n] = W_[n] * fp_(n, i) - b_(n, i);
      constant += W_[n] * fp_(n, i) * fp_(n, i) - 2.0 * b_(n, i) * fp_(n, i);
    }
    const double fvN = fv_(N_ - 1, i), faN = fa_(N_ - 1, i);
    constant += RvN * fvN * fvN + RaN * faN * faN;
    for (int k = 0; k < N_; ++k) {
      double g = 0.0;
      for (int n = k; n < N_; ++n) g += Gp_(n, k) * tmp_n_[n];
      q_[3 * k + i] = 2.0 * (g + RvN * gv_[N_ - k - 1] * fvN + RaN * dt * faN);
    }
  }
  cost_constant_ = constant;
}

// The rows of every step n, in one block: the jerks u_{n-1} (3), v_n (3), a_n (3), then the
// corridor half-spaces of step n. All of them are zero from column 3n on, which the solver
// turns into one dense block per step. Bounds are the limits minus the free response, widened
// where the initial state cannot meet them whatever U is. A is written column by column (its
// storage order), noting whether anything changed.
void Mpc::BuildConstraints(const MpcInput& in, MpcResult& r) {
  const MpcOptions& o = options_;
  const double dt = o.step_s, J = o.max_jerk_mps3, V = o.max_velocity_mps;
  constexpr double kMargin = 1e-6;
  const bool has_corridor = !in.corridor.empty();
  double a_min[3], a_max[3], v_min[3], v_max[3];  // greedy braking sequences per axis
  for (int i = 0; i < 3; ++i) {
    a_min[i] = a_max[i] = in.a_W[i];
    v_min[i] = v_max[i] = in.v_W[i];
  }
  // Layout and bounds.
  int row = 0, corridor = 0;
  for (int n = 1; n <= N_; ++n) {
    step_row_begin_[n - 1] = row;
    step_row_count_[n - 1] = has_corridor ? static_cast<int>(in.corridor[n - 1].size()) : 0;
    for (int i = 0; i < 3; ++i, ++row) {  // jerk u_{n-1}
      l_[row] = -J;
      u_[row] = J;
    }
    for (int i = 0; i < 3; ++i) {
      double lo_a = a_lo_[i], hi_a = a_hi_[i];
      const double a0 = in.a_W[i];
      // a_n is within a0 -+ n J dt whatever U is.
      if (a0 - n * J * dt > hi_a) hi_a = a0 - n * J * dt + kMargin;
      if (a0 + n * J * dt < lo_a) lo_a = a0 + n * J * dt - kMargin;
      // The lowest (highest) v_n: the lowest (highest) admissible acceleration at every step,
      // optimal step by step; v changes by the mean acceleration of the step times dt.
      const double a_min_next = std::max(a_min[i] - J * dt, lo_a);
      const double a_max_next = std::min(a_max[i] + J * dt, hi_a);
      v_min[i] += 0.5 * (a_min[i] + a_min_next) * dt;
      v_max[i] += 0.5 * (a_max[i] + a_max_next) * dt;
      a_min[i] = a_min_next;
      a_max[i] = a_max_next;
      double lo_v = -V, hi_v = V;
      if (v_min[i] > hi_v) hi_v = v_min[i] + kMargin;
      if (v_max[i] < lo_v) lo_v = v_max[i] - kMargin;
      if (hi_a != a_hi_[i] || lo_a != a_lo_[i] || hi_v != V || lo_v != -V) r.bounds_relaxed = true;
      l_[row + i] = lo_v - fv_(n - 1, i);  // v_n
      u_[row + i] = hi_v - fv_(n - 1, i);
      l_[row + 3 + i] = lo_a - fa_(n - 1, i);  // a_n
      u_[row + 3 + i] = hi_a - fa_(n - 1, i);
    }
    row += 6;
    if (!has_corridor) continue;
    // n'p_n <= d: n'(fp_n + Gp_n U) <= d.
    const double t = n * dt;
    for (const HalfSpace& h : in.corridor[n - 1]) {
      const double norm = h.n.norm();
      const Eigen::Vector3d c = h.n / norm;
      double d = h.d / norm;
      const double free = c.dot(fp_.row(n - 1).transpose());
      // The lowest c'p_n any jerk sequence within the jerk limit reaches.
      const double reach = free - J * c.lpNorm<1>() * t * t * t / 6.0;
      if (reach > d) {
        d = reach + kMargin;
        ++r.corridor_rows_relaxed;
      }
      normals_[corridor++] = c;
      l_[row] = -kInf;
      u_[row] = d - free;
      ++row;
    }
  }
  const int used = row;
  for (row = used; row < rows_last_; ++row) {
    l_[row] = -kInf;
    u_[row] = kInf;
  }
  // A, column c = 3k + i (u_k on axis i): nonzero only in the blocks of steps n > k.
  bool changed = false;
  for (int c = 0; c < n_; ++c) {
    const int k = c / 3, i = c % 3;
    double* col = A_.col(c).data();
    const auto put = [&](int rw, double v) {
      changed = changed || col[rw] != v;
      col[rw] = v;
    };
    int normal = 0;
    for (int n = 1; n <= N_; ++n) {
      const int rb = step_row_begin_[n - 1], count = step_row_count_[n - 1];
      if (n <= k) {
        for (int rw = rb; rw < rb + 9 + count; ++rw) put(rw, 0.0);
        normal += count;
        continue;
      }
      const double gp = gp_[n - k - 1], gv = gv_[n - k - 1];
      for (int ii = 0; ii < 3; ++ii) {
        put(rb + ii, (ii == i && n - 1 == k) ? 1.0 : 0.0);
        put(rb + 3 + ii, ii == i ? gv : 0.0);
        put(rb + 6 + ii, ii == i ? dt : 0.0);
      }
      for (int q = 0; q < count; ++q) put(rb + 9 + q, normals_[normal++][i] * gp);
    }
    for (int rw = used; rw < rows_last_; ++rw) put(rw, 0.0);
  }
  a_changed_ = a_changed_ || changed;
  rows_last_ = used;
  corridor_rows_ = used - box_rows_;
  r.corridor_rows = corridor_rows_;
}

// The last good solution shifted by the elapsed time: s = elapsed / dt steps, U'[k] = U[k + s]
// interpolated (the last one held), the duals of the box rows of each step likewise, those of
// the corridor rows from the nearest step when its row count matches.
void Mpc::BuildWarmStart(double t_s) {
  x_ws_.setZero();
  y_ws_.setZero();
  if (!has_plan_) return;
  const double s = (t_s - plan_t_s_) / options_.step_s;
  if (!(s >= 0.0) || s > N_) return;
  const int ks = static_cast<int>(std::lround(s));
  for (int j = 0; j < N_; ++j) {
    const double pos = j + s;
    const int k0 = std::min(static_cast<int>(std::floor(pos)), N_ - 1);
    const int k1 = std::min(k0 + 1, N_ - 1);
    const double f = k0 == N_ - 1 ? 0.0 : pos - k0;
    for (int i = 0; i < 3; ++i) x_ws_[3 * j + i] = (1.0 - f) * U_good_[3 * k0 + i] + f * U_good_[3 * k1 + i];
    const int row = step_row_begin_[j], row0 = good_row_begin_[k0], row1 = good_row_begin_[k1];
    for (int r = 0; r < 9; ++r) y_ws_[row + r] = (1.0 - f) * y_good_[row0 + r] + f * y_good_[row1 + r];
    const int old = j + ks;
    if (old >= N_ || good_row_count_[old] != step_row_count_[j]) continue;
    for (int r = 0; r < step_row_count_[j]; ++r) y_ws_[row + 9 + r] = y_good_[good_row_begin_[old] + 9 + r];
  }
}

void Mpc::StorePlan(const MpcInput& in) {
  const double dt = options_.step_s;
  U_good_ = solver_.x();
  y_good_ = solver_.y();
  good_row_begin_ = step_row_begin_;
  good_row_count_ = step_row_count_;
  plan_t_s_ = in.t_s;
  has_plan_ = true;
  TrajectorySample x{in.t_s, in.p_W, in.v_W, in.a_W};
  plan_[0] = x;
  for (int k = 0; k < N_; ++k) {
    const Eigen::Vector3d u(U_good_[3 * k], U_good_[3 * k + 1], U_good_[3 * k + 2]);
    plan_jerks_[k] = u;
    x.p_W += x.v_W * dt + x.a_W * (dt * dt / 2.0) + u * (dt * dt * dt / 6.0);
    x.v_W += x.a_W * dt + u * (dt * dt / 2.0);
    x.a_W += u * dt;
    x.t_s = in.t_s + (k + 1) * dt;
    plan_[k + 1] = x;
  }
}

TrajectorySample Mpc::PlanAt(double t_s) const {
  const double dt = options_.step_s;
  const double tau = std::clamp(t_s - plan_t_s_, 0.0, N_ * dt);
  const int k = std::min(static_cast<int>(std::floor(tau / dt)), N_ - 1);
  const double h = tau - k * dt;
  const TrajectorySample& s = plan_[k];
  const Eigen::Vector3d& u = plan_jerks_[k];
  TrajectorySample out;
  out.t_s = plan_t_s_ + tau;
  out.p_W = s.p_W + s.v_W * h + s.a_W * (h * h / 2.0) + u * (h * h * h / 6.0);
  out.v_W = s.v_W + s.a_W * h + u * (h * h / 2.0);
  out.a_W = s.a_W + u * h;
  return out;
}

void Mpc::Fallback(const MpcInput& in, MpcResult& r) {
  if (!has_plan_ || !std::isfinite(in.t_s)) {
    r.status = MpcStatus::kHold;
    r.command = MpcCommand{};
    r.command.p_W = in.p_W.allFinite() ? in.p_W : (has_plan_ ? plan_[0].p_W : Eigen::Vector3d::Zero());
    return;
  }
  const double elapsed = in.t_s - plan_t_s_;
  const int k = std::clamp(static_cast<int>(std::floor(elapsed / options_.step_s)), 0, N_ - 1);
  const TrajectorySample s = PlanAt(in.t_s + options_.command_lookahead_s);
  r.status = MpcStatus::kFallback;
  r.fallback_age_s = elapsed;
  r.command.p_W = s.p_W;
  r.command.v_W = s.v_W;
  r.command.a_W = s.a_W;
  r.command.j_W = plan_jerks_[k];
}

// The command within the limits and finite, whatever happened before.
void Mpc::FinishCommand(const MpcInput& in, MpcResult& r) {
  const MpcOptions& o = options_;
  MpcCommand& c = r.command;
  c.t_s = (std::isfinite(in.t_s) ? in.t_s : 0.0) + o.command_lookahead_s;
  if (!(c.p_W.allFinite() && c.v_W.allFinite() && c.a_W.allFinite() && c.j_W.allFinite())) {
    const Eigen::Vector3d p = c.p_W.allFinite() ? c.p_W : Eigen::Vector3d::Zero();
    const double t = c.t_s;
    c = MpcCommand{};
    c.t_s = t;
    c.p_W = p;
    r.command_clamped = true;
  }
  constexpr double kReportTol = 1e-6;
  const auto clamp = [&](double& v, double lo, double hi) {
    const double clamped = std::clamp(v, lo, hi);
    if (std::abs(clamped - v) > kReportTol * (1.0 + std::abs(hi))) r.command_clamped = true;
    v = clamped;
  };
  for (int i = 0; i < 3; ++i) {
    clamp(c.v_W[i], -o.max_velocity_mps, o.max_velocity_mps);
    clamp(c.a_W[i], a_lo_[i], a_hi_[i]);
    clamp(c.j_W[i], -o.max_jerk_mps3, o.max_jerk_mps3);
  }
}

void Mpc::Dump() {
  char name[64];
  std::snprintf(name, sizeof(name), "/qp_%06lld.json", ++dump_index_);
  const QpProblem p = CurrentQp();
  (void)WriteQpJson(options_.dump_qp_dir + name, p, &options_.qp);
}

MpcResult Mpc::Solve(const MpcInput& in) {
  const SteadyTimer timer;
  MpcResult r;
  r.cost = kNaN;
  r.input = CheckInput(in);
  if (r.input.ok()) {
    p_changed_ = a_changed_ = resync_;  // after a refused update, send everything again
    resync_ = false;
    BuildCost(in, r);
    BuildConstraints(in, r);
    Status s;
    if (p_changed_ && a_changed_) {
      s = solver_.UpdatePA(P_, A_);
    } else if (p_changed_) {
      s = solver_.UpdateP(P_);
    } else if (a_changed_) {
      s = solver_.UpdateA(A_);
    }
    if (s.ok()) s = solver_.UpdateQ(q_);
    if (s.ok()) s = solver_.UpdateBounds(l_, u_);
    if (s.ok()) {
      BuildWarmStart(in.t_s);
      s = solver_.WarmStart(x_ws_, y_ws_);
    }
    if (!s.ok()) {
      r.input = Status::Invalid("the QP built from the input is invalid: " + s.message());
      resync_ = true;  // the solver may hold part of the old data
    }
    r.build_us = 1e3 * timer.ElapsedMs();
  }
  if (r.input.ok()) {
    r.qp_status = solver_.Solve();
    r.qp_iterations = solver_.summary().iterations;
    r.qp_solve_us = solver_.summary().solve_time_us;
    const bool ok = r.qp_status == QpStatus::kSolved ||
                    (r.qp_status == QpStatus::kSolvedInaccurate && options_.accept_inaccurate);
    if (ok && solver_.x().allFinite()) {
      StorePlan(in);
      r.status = MpcStatus::kOptimal;
      r.cost = solver_.summary().objective + cost_constant_;
      const TrajectorySample s = PlanAt(in.t_s + options_.command_lookahead_s);
      r.command.p_W = s.p_W;
      r.command.v_W = s.v_W;
      r.command.a_W = s.a_W;
      r.command.j_W = plan_jerks_[0];
    } else {
      Fallback(in, r);
    }
    if (!options_.dump_qp_dir.empty()) Dump();
  } else {
    Fallback(in, r);
  }
  FinishCommand(in, r);
  r.total_us = 1e3 * timer.ElapsedMs();
  return r;
}

double StoppingDistance(double v, double a, double max_acc, double max_jerk) {
  if (!(max_acc > 0.0) || !(max_jerk > 0.0) || !std::isfinite(v) || !std::isfinite(a)) return 0.0;
  constexpr double kDt = 1e-3;
  double x = 0.0;
  double farthest = 0.0;
  for (int i = 0; i < 1000000 && (v > 0.0 || a > 0.0); ++i) {
    a = std::max(a - max_jerk * kDt, -max_acc);
    v += a * kDt;
    x += v * kDt;
    farthest = std::max(farthest, x);
  }
  return farthest;
}

}  // namespace dynfly::control

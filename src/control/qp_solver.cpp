#include "dynfly/control/qp_solver.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <string>

#include "dense_kernels.hpp"

namespace dynfly::control {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kDivisionTol = 1e-30;
// Ruiz factors are kept within [1e-4, 1e4] (OSQP's MIN_SCALING / MAX_SCALING).
constexpr double kMinScaling = 1e-4;
constexpr double kMaxScaling = 1e4;
// Scaled bounds closer than this make an equality row (OSQP's RHO_TOL).
constexpr double kEqualityTol = 1e-4;

using Clock = std::chrono::steady_clock;

double LimitScaling(double v) {
  if (v < kMinScaling) return 1.0;
  return std::min(v, kMaxScaling);
}

// Infinite-magnitude bounds as +-inf.
double Bound(double v) {
  if (v >= kQpInfinity) return kInf;
  if (v <= -kQpInfinity) return -kInf;
  return v;
}

std::string Num(double v) { return FormatFieldValue(v); }
std::string Idx(Eigen::Index i) { return std::to_string(i); }

Status CheckFinite(const char* name, const Eigen::Ref<const Eigen::VectorXd>& v) {
  for (Eigen::Index i = 0; i < v.size(); ++i) {
    if (!std::isfinite(v[i])) return Status::Invalid(std::string(name) + "[" + Idx(i) + "] must be finite, got " + Num(v[i]));
  }
  return Status::Ok();
}

Status CheckSize(const char* name, Eigen::Index got, Eigen::Index want, const char* what) {
  if (got == want) return Status::Ok();
  return Status::Invalid(std::string(name) + " has " + Idx(got) + " " + what + ", expected " + Idx(want));
}

}  // namespace

const char* ToString(QpStatus s) {
  switch (s) {
    case QpStatus::kUnsolved: return "unsolved";
    case QpStatus::kSolved: return "solved";
    case QpStatus::kSolvedInaccurate: return "solved_inaccurate";
    case QpStatus::kPrimalInfeasible: return "primal_infeasible";
    case QpStatus::kDualInfeasible: return "dual_infeasible";
    case QpStatus::kMaxIterations: return "max_iterations";
    case QpStatus::kTimeLimit: return "time_limit";
    case QpStatus::kNonConvex: return "non_convex";
  }
  return "unknown";
}

Status QpSettings::Validate() const {
  Status s = check::First({check::Positive("rho", rho), check::Positive("sigma", sigma),
                           check::InRange("alpha", alpha, 1e-3, 2.0 - 1e-3),
                           check::InRange("rho_equality_factor", rho_equality_factor, 1.0, 1e9),
                           check::Positive("rho_min", rho_min), check::Positive("rho_max", rho_max),
                           check::NonNegative("eps_abs", eps_abs), check::NonNegative("eps_rel", eps_rel),
                           check::Positive("eps_primal_infeasible", eps_primal_infeasible),
                           check::Positive("eps_dual_infeasible", eps_dual_infeasible),
                           check::InRange("inaccurate_factor", inaccurate_factor, 1.0, 1e6),
                           check::InRange("adaptive_rho_tolerance", adaptive_rho_tolerance, 1.0, 1e6),
                           check::Positive("polish_delta", polish_delta), check::NonNegative("time_limit_s", time_limit_s)});
  if (!s.ok()) return s;
  if (eps_abs == 0.0 && eps_rel == 0.0) return Status::Invalid("eps_abs and eps_rel must not both be 0");
  if (!(rho_min <= rho && rho <= rho_max)) {
    return Status::Invalid("rho must be in [rho_min, rho_max] = [" + Num(rho_min) + ", " + Num(rho_max) + "], got " + Num(rho));
  }
  if (max_iterations < 1) return Status::Invalid("max_iterations must be >= 1, got " + std::to_string(max_iterations));
  if (check_interval < 1) return Status::Invalid("check_interval must be >= 1, got " + std::to_string(check_interval));
  if (scaling_iterations < 0 || scaling_iterations > 100) {
    return Status::Invalid("scaling_iterations must be in [0, 100], got " + std::to_string(scaling_iterations));
  }
  if (adaptive_rho_interval < 1) {
    return Status::Invalid("adaptive_rho_interval must be >= 1, got " + std::to_string(adaptive_rho_interval));
  }
  if (polish_refine_iterations < 0 || polish_refine_iterations > 100) {
    return Status::Invalid("polish_refine_iterations must be in [0, 100], got " + std::to_string(polish_refine_iterations));
  }
  return Status::Ok();
}

// ---------------------------------------------------------------------------------------------
// Input checks.

Status QpSolver::CheckP(const MatrixRef& P) const {
  if (P.rows() != n_ || P.cols() != n_) {
    return Status::Invalid("P is " + Idx(P.rows()) + " x " + Idx(P.cols()) + ", expected " + Idx(n_) + " x " + Idx(n_));
  }
  double scale = 1.0;
  for (Eigen::Index j = 0; j < n_; ++j) {
    for (Eigen::Index i = 0; i < n_; ++i) {
      if (!std::isfinite(P(i, j))) {
        return Status::Invalid("P[" + Idx(i) + "][" + Idx(j) + "] must be finite, got " + Num(P(i, j)));
      }
      scale = std::max(scale, std::abs(P(i, j)));
    }
  }
  for (Eigen::Index j = 0; j < n_; ++j) {
    for (Eigen::Index i = j + 1; i < n_; ++i) {
      if (std::abs(P(i, j) - P(j, i)) > 1e-9 * scale) {
        return Status::Invalid("P must be symmetric: P[" + Idx(i) + "][" + Idx(j) + "] = " + Num(P(i, j)) + " but P[" +
                               Idx(j) + "][" + Idx(i) + "] = " + Num(P(j, i)));
      }
    }
  }
  return Status::Ok();
}

Status QpSolver::CheckA(const MatrixRef& A) const {
  if (A.rows() != m_ || (m_ > 0 && A.cols() != n_)) {
    return Status::Invalid("A is " + Idx(A.rows()) + " x " + Idx(A.cols()) + ", expected " + Idx(m_) + " x " + Idx(n_));
  }
  // Fast path: 0 * a is 0 for every finite a and NaN otherwise (a vectorized sum).
  if (m_ == 0 || (A.array() * 0.0).sum() == 0.0) return Status::Ok();
  for (Eigen::Index j = 0; j < A.cols(); ++j) {
    for (Eigen::Index i = 0; i < A.rows(); ++i) {
      if (!std::isfinite(A(i, j))) {
        return Status::Invalid("A[" + Idx(i) + "][" + Idx(j) + "] must be finite, got " + Num(A(i, j)));
      }
    }
  }
  return Status::Ok();
}

Status QpSolver::CheckQ(const VectorRef& q) const {
  Status s = CheckSize("q", q.size(), n_, "entries");
  return s.ok() ? CheckFinite("q", q) : s;
}

Status QpSolver::CheckBounds(const VectorRef& l, const VectorRef& u) const {
  Status s = check::First({CheckSize("l", l.size(), m_, "entries"), CheckSize("u", u.size(), m_, "entries")});
  if (!s.ok()) return s;
  for (Eigen::Index i = 0; i < m_; ++i) {
    if (std::isnan(l[i])) return Status::Invalid("l[" + Idx(i) + "] must not be NaN");
    if (std::isnan(u[i])) return Status::Invalid("u[" + Idx(i) + "] must not be NaN");
    if (Bound(l[i]) == kInf) return Status::Invalid("l[" + Idx(i) + "] must not be +infinite, got " + Num(l[i]));
    if (Bound(u[i]) == -kInf) return Status::Invalid("u[" + Idx(i) + "] must not be -infinite, got " + Num(u[i]));
    if (Bound(l[i]) > Bound(u[i])) {
      return Status::Invalid("l[" + Idx(i) + "] = " + Num(l[i]) + " > u[" + Idx(i) + "] = " + Num(u[i]));
    }
  }
  return Status::Ok();
}

// ---------------------------------------------------------------------------------------------
// Setup and updates.

Status QpSolver::Setup(const QpProblem& p, const QpSettings& settings) { return Setup(p.P, p.q, p.A, p.l, p.u, settings); }

Status QpSolver::Setup(const MatrixRef& P, const VectorRef& q, const MatrixRef& A, const VectorRef& l, const VectorRef& u,
                       const QpSettings& settings) {
  Status s = settings.Validate();
  if (!s.ok()) return Status::Invalid("settings: " + s.message());
  if (q.size() < 1) return Status::Invalid("q must have at least one entry (n >= 1), got 0");
  const int n = static_cast<int>(q.size());
  const int m = static_cast<int>(A.rows());
  // Check against the new sizes without touching the current problem.
  const int old_n = n_, old_m = m_;
  n_ = n;
  m_ = m;
  s = check::First({CheckP(P), CheckQ(q), CheckA(A), CheckBounds(l, u)});
  if (!s.ok()) {
    n_ = old_n;
    m_ = old_m;
    return s;
  }

  settings_ = settings;
  kernels_ = &kernels::Best();
  P_raw_ = 0.5 * (P + P.transpose());
  A_raw_ = A;
  if (m == 0) A_raw_.resize(0, n);
  a_raw_stale_ = false;
  q_raw_ = q;
  l_raw_ = l.unaryExpr([](double v) { return Bound(v); });
  u_raw_ = u.unaryExpr([](double v) { return Bound(v); });

  D_.setOnes(n);
  Dinv_.setOnes(n);
  E_.setOnes(m);
  Einv_.setOnes(m);
  c_ = cinv_ = 1.0;
  P_.setZero(n, n);
  A_.setZero(m, n);
  Aw_.setZero(m, n);
  q_.setZero(n);
  l_.setZero(m);
  u_.setZero(m);
  row_type_.assign(m, kInequality);
  row_end_.assign(m, 0);
  blocks_.clear();
  blocks_.reserve(m);
  active_rows_ = -1;
  weight_.setZero(m);
  rho_vec_.setZero(m);
  rho_inv_vec_.setZero(m);
  G_.setZero(n, n);
  K_.setIdentity(n, n);
  llt_.compute(K_);  // sizes the factor's storage (LLT(n) would leave its info uninitialized)
  for (Eigen::VectorXd* v : {&x_, &xt_, &rhs_, &Atw_, &Aty_, &Atdy_, &dx_, &x_prev_, &Px_, &work_n_}) v->setZero(n);
  for (Eigen::VectorXd* v : {&z_, &y_, &Ax_, &dAx_, &dy_, &zt_, &w_, &dy_cap_lo_, &dy_cap_hi_, &end_scratch_, &finite_scratch_}) {
    v->setZero(m);
  }
  x_out_.setZero(n);
  y_out_.setZero(m);
  z_out_.setZero(m);
  primal_certificate_.setZero(m);
  dual_certificate_.setZero(n);
  scale_col_.setZero(n);
  scale_row_.setZero(m);
  raw_col_max_.setZero(n);
  raw_row_max_.setZero(m);

  polish_allocated_ = settings.polish;
  if (polish_allocated_) {
    const int size = n + m;
    kkt_.setZero(size, size);
    for (Eigen::VectorXd* v : {&kkt_rhs_, &kkt_sol_, &kkt_res_, &kkt_diag_}) v->setZero(size);
    for (Eigen::VectorXd* v : {&x_pol_, &Aty_pol_}) v->setZero(n);
    for (Eigen::VectorXd* v : {&y_pol_, &z_pol_, &Ax_pol_}) v->setZero(m);
    active_index_.assign(m, 0);
    active_bound_.assign(m, 0.0);
  } else {
    kkt_.resize(0, 0);
  }

  rho_ = settings.rho;
  weights_stale_ = true;
  setup_done_ = true;
  ComputeSpans();
  Rescale();
  ComputeActiveRows();
  CheckConvexity();
  ComputeGram();
  gram_dirty_ = false;
  factor_dirty_ = true;
  summary_ = QpSummary{};
  summary_.setups = 1;
  if (!non_convex_ && Factor()) {
    factor_dirty_ = false;
    ++summary_.total_factorizations;
  }
  ResetIterate();
  return Status::Ok();
}

// Ruiz equilibration. The first round takes the raw A's norms from the last scan; every round
// writes A^ = E A D in one pass that also measures the norms the next round needs.
void QpSolver::ComputeScaling() {
  const int n = n_, m = m_;
  D_.setOnes();
  E_.setOnes();
  c_ = 1.0;
  P_ = P_raw_;
  if (settings_.scaling_iterations == 0 || m == 0) A_ = A_raw_;
  scale_col_ = raw_col_max_;
  scale_row_ = raw_row_max_;
  for (int it = 0; it < settings_.scaling_iterations; ++it) {
    // Column norms of [P; A] and row norms of A, in the infinity norm.
    for (int j = 0; j < n; ++j) {
      const double c = std::max(scale_col_[j], P_.col(j).cwiseAbs().maxCoeff());
      scale_col_[j] = 1.0 / std::sqrt(LimitScaling(c));
    }
    for (int i = 0; i < m; ++i) scale_row_[i] = 1.0 / std::sqrt(LimitScaling(scale_row_[i]));
    P_ = scale_col_.asDiagonal() * P_ * scale_col_.asDiagonal();
    D_.array() *= scale_col_.array();
    E_.array() *= scale_row_.array();
    // Cost scale: the mean column norm of P and the norm of q to about 1.
    double mean_col = 0.0;
    for (int j = 0; j < n; ++j) mean_col += P_.col(j).cwiseAbs().maxCoeff();
    mean_col /= n;
    double q_norm = 0.0;
    for (int j = 0; j < n; ++j) q_norm = std::max(q_norm, std::abs(c_ * D_[j] * q_raw_[j]));
    const double gamma = 1.0 / LimitScaling(std::max(mean_col, q_norm));
    P_ *= gamma;
    c_ *= gamma;
    if (m == 0) continue;
    // A^ (the rows past the active ones are zero), and its norms if another round follows.
    const int a = std::max(active_rows_, 0);
    const bool last = it + 1 == settings_.scaling_iterations;
    if (!last) scale_row_.setZero();
    for (int j = 0; j < n; ++j) {
      auto col = A_.col(j);
      col.head(a) = D_[j] * E_.head(a).cwiseProduct(A_raw_.col(j).head(a));
      col.tail(m - a).setZero();
      if (last) continue;
      scale_col_[j] = a > 0 ? col.head(a).cwiseAbs().maxCoeff() : 0.0;
      scale_row_.head(a) = scale_row_.head(a).cwiseMax(col.head(a).cwiseAbs());
    }
  }
  Dinv_ = D_.cwiseInverse();
  Einv_ = E_.cwiseInverse();
  cinv_ = 1.0 / c_;
}

// A new scaling, and everything that depends on it (the iterate is kept through it).
void QpSolver::Rescale() {
  UnscaleIterate();
  ComputeScaling();
  ScaleVectors();
  ClassifyRows();
  RescaleIterate();
  gram_dirty_ = true;
  factor_dirty_ = true;
}

void QpSolver::UnscaleIterate() {
  x_.head(n_).array() *= D_.array();
  y_.array() *= E_.array() * cinv_;
  z_.array() *= Einv_.array();
}

void QpSolver::RescaleIterate() {
  x_.head(n_).array() *= Dinv_.array();
  y_.array() *= Einv_.array() * c_;
  z_.array() *= E_.array();
}

void QpSolver::ScaleVectors() {
  q_ = c_ * D_.cwiseProduct(q_raw_);
  for (int i = 0; i < m_; ++i) {
    l_[i] = E_[i] * l_raw_[i];
    u_[i] = E_[i] * u_raw_[i];
  }
}

void QpSolver::ClassifyRows() {
  bool changed = false;
  for (int i = 0; i < m_; ++i) {
    std::uint8_t type = kInequality;
    if (l_[i] == -kInf && u_[i] == kInf) {
      type = kLoose;
    } else if (u_[i] - l_[i] < kEqualityTol) {
      type = kEquality;
    }
    if (type != row_type_[i]) changed = true;
    row_type_[i] = type;
  }
  if (!changed && !weights_stale_) return;
  weights_stale_ = false;
  for (int i = 0; i < m_; ++i) {
    weight_[i] = row_type_[i] == kLoose ? 0.0 : row_type_[i] == kEquality ? settings_.rho_equality_factor : 1.0;
    if (row_type_[i] == kLoose) y_[i] = 0.0;
  }
  SetRho(rho_);
  gram_dirty_ = true;
}

// Row ends (scaling keeps zeros) and the raw norms of A_raw_, at Setup.
void QpSolver::ComputeSpans() {
  if (m_ > 0) {
    kernels_->scan_copy(A_raw_.data(), m_, m_, n_, nullptr, end_scratch_.data(), finite_scratch_.data(),
                        raw_row_max_.data(), raw_col_max_.data());
  }
  TakeRowEnds();
}

void QpSolver::TakeRowEnds() {
  for (int i = 0; i < m_; ++i) row_end_[i] = static_cast<int>(end_scratch_[i]);
  active_rows_ = -1;  // forces the blocks to be rebuilt
  ComputeActiveRows();
}

// Rows [active_rows_, m) are loose and zero: no pass visits them. Consecutive rows whose
// nonzero prefixes end within kBlockSlack columns of each other form one dense block
// (rows x max end): one matrix-vector product each instead of a dot product per row.
void QpSolver::ComputeActiveRows() {
  constexpr int kBlockSlack = 2;
  const int old = active_rows_;
  active_rows_ = m_;
  while (active_rows_ > 0 && row_end_[active_rows_ - 1] == 0 && row_type_[active_rows_ - 1] == kLoose) --active_rows_;
  if (active_rows_ == old) return;
  gram_dirty_ = true;
  blocks_.clear();
  for (int i = 0; i < active_rows_;) {
    int lo = row_end_[i], hi = row_end_[i], j = i + 1;
    while (j < active_rows_ && std::max(hi, row_end_[j]) - std::min(lo, row_end_[j]) <= kBlockSlack) {
      lo = std::min(lo, row_end_[j]);
      hi = std::max(hi, row_end_[j]);
      ++j;
    }
    blocks_.push_back({i, j - i, hi});
    i = j;
  }
}

void QpSolver::BlockProduct(const Eigen::VectorXd& x, Eigen::VectorXd& out) const {
  for (const RowBlock& b : blocks_) {
    if (b.cols == 0) {
      out.segment(b.row, b.rows).setZero();
    } else {
      kernels_->mat_vec(A_.data() + b.row, m_, b.rows, b.cols, x.data(), out.data() + b.row);
    }
  }
}

void QpSolver::BlockTransposeProduct(const Eigen::VectorXd& v, Eigen::VectorXd& out) const {
  out.setZero();
  for (const RowBlock& b : blocks_) {
    if (b.cols > 0) kernels_->mat_t_vec(A_.data() + b.row, m_, b.rows, b.cols, v.data() + b.row, out.data());
  }
}

// Upper triangle of G = sum_i w_i a_i a_i', block by block: column j of G gets A_b[:, 0..j]'
// (w_b * A_b[:, j]) for the rows b of each block.
void QpSolver::ComputeGram() {
  G_.setZero();
  for (const RowBlock& b : blocks_) {
    for (int j = 0; j < b.cols; ++j) {
      Aw_.col(j).segment(b.row, b.rows) = weight_.segment(b.row, b.rows).cwiseProduct(A_.col(j).segment(b.row, b.rows));
      kernels_->mat_t_vec(A_.data() + b.row, m_, b.rows, j + 1, Aw_.col(j).data() + b.row, G_.col(j).data());
    }
  }
}

bool QpSolver::Factor() {
  K_ = P_ + rho_ * G_;  // G holds its upper triangle only, which is all the LLT reads
  K_.diagonal().array() += settings_.sigma;
  llt_.compute(K_);
  ++summary_.factorizations;
  return llt_.info() == Eigen::Success;
}

void QpSolver::CheckConvexity() {
  K_ = P_;
  K_.diagonal().array() += settings_.sigma;
  llt_.compute(K_);
  non_convex_ = llt_.info() != Eigen::Success;
  factor_dirty_ = true;
}

void QpSolver::SetRho(double rho) {
  rho_ = std::clamp(rho, settings_.rho_min, settings_.rho_max);
  for (int i = 0; i < m_; ++i) {
    rho_vec_[i] = rho_ * weight_[i];
    rho_inv_vec_[i] = weight_[i] > 0.0 ? 1.0 / rho_vec_[i] : 0.0;
  }
}

void QpSolver::ResetIterate() {
  x_.setZero();
  z_.setZero();
  y_.setZero();
}

Status QpSolver::UpdateQ(const VectorRef& q) {
  if (!setup_done_) return Status::Invalid("UpdateQ before Setup");
  Status s = CheckQ(q);
  if (!s.ok()) return s;
  q_raw_ = q;
  q_ = c_ * D_.cwiseProduct(q_raw_);
  return Status::Ok();
}

Status QpSolver::UpdateBounds(const VectorRef& l, const VectorRef& u) {
  if (!setup_done_) return Status::Invalid("UpdateBounds before Setup");
  Status s = CheckBounds(l, u);
  if (!s.ok()) return s;
  for (int i = 0; i < m_; ++i) {
    l_raw_[i] = Bound(l[i]);
    u_raw_[i] = Bound(u[i]);
  }
  ScaleVectors();
  ClassifyRows();
  ComputeActiveRows();
  return Status::Ok();
}

// One pass over the new A (validated: the solver is unchanged on error): row ends, raw norms,
// and the copy into Aw_ (scratch), which then takes the place of the raw matrix, or of A_
// itself when the scaling is off (A_raw_ then lags behind and is not used).
Status QpSolver::IngestA(const MatrixRef& A) {
  if (A.rows() != m_ || (m_ > 0 && A.cols() != n_)) return CheckA(A);
  if (m_ == 0) return Status::Ok();
  if (!kernels_->scan_copy(A.data(), static_cast<int>(A.outerStride()), m_, n_, Aw_.data(), end_scratch_.data(),
                           finite_scratch_.data(), raw_row_max_.data(), raw_col_max_.data())) {
    // raw_*_max_ now describe the refused A: recompute them from the kept one.
    const Eigen::MatrixXd& kept = settings_.scaling_iterations == 0 ? A_ : A_raw_;
    kernels_->scan_copy(kept.data(), m_, m_, n_, nullptr, end_scratch_.data(), finite_scratch_.data(),
                        raw_row_max_.data(), raw_col_max_.data());
    return CheckA(A);  // names the entry
  }
  if (settings_.scaling_iterations == 0) {
    A_.swap(Aw_);
    a_raw_stale_ = true;
  } else {
    A_raw_.swap(Aw_);
  }
  TakeRowEnds();
  gram_dirty_ = true;
  factor_dirty_ = true;
  return Status::Ok();
}

// The scaled data after new raw P and/or A.
void QpSolver::ApplyMatrices(bool p_changed, bool a_changed) {
  if (settings_.scaling_iterations > 0 && settings_.rescale_on_update) {
    Rescale();  // P's scaling changes with A's; its definiteness does not (a congruence)
  } else {
    if (p_changed) P_ = c_ * (D_.asDiagonal() * P_raw_ * D_.asDiagonal());
    if (a_changed && settings_.scaling_iterations > 0) {
      for (int j = 0; j < n_; ++j) A_.col(j) = D_[j] * E_.cwiseProduct(A_raw_.col(j));
    }
  }
  if (p_changed) CheckConvexity();
}

Status QpSolver::UpdateP(const MatrixRef& P) {
  if (!setup_done_) return Status::Invalid("UpdateP before Setup");
  Status s = CheckP(P);
  if (!s.ok()) return s;
  P_raw_ = 0.5 * (P + P.transpose());
  ApplyMatrices(true, false);
  return Status::Ok();
}

Status QpSolver::UpdateA(const MatrixRef& A) {
  if (!setup_done_) return Status::Invalid("UpdateA before Setup");
  Status s = IngestA(A);
  if (!s.ok()) return s;
  ApplyMatrices(false, m_ > 0);
  return Status::Ok();
}

Status QpSolver::UpdatePA(const MatrixRef& P, const MatrixRef& A) {
  if (!setup_done_) return Status::Invalid("UpdatePA before Setup");
  Status s = CheckP(P);
  if (s.ok()) s = IngestA(A);
  if (!s.ok()) return s;
  P_raw_ = 0.5 * (P + P.transpose());
  ApplyMatrices(true, m_ > 0);
  return Status::Ok();
}

Status QpSolver::UpdateSettings(const QpSettings& settings) {
  if (!setup_done_) return Status::Invalid("UpdateSettings before Setup");
  Status s = settings.Validate();
  if (!s.ok()) return Status::Invalid("settings: " + s.message());
  if (settings.polish && !polish_allocated_) return Status::Invalid("polish: switching polishing on needs a new Setup");
  const QpSettings old = settings_;
  settings_ = settings;
  if (settings.scaling_iterations != old.scaling_iterations) {
    if (a_raw_stale_) A_raw_ = A_;  // the scaling was off: A_ is the raw matrix
    a_raw_stale_ = false;
    Rescale();
  }
  if (settings.rho_equality_factor != old.rho_equality_factor) weights_stale_ = true;
  ClassifyRows();
  if (settings.rho != old.rho || settings.rho_min != old.rho_min || settings.rho_max != old.rho_max) SetRho(settings.rho);
  if (settings.sigma != old.sigma || gram_dirty_) CheckConvexity();
  factor_dirty_ = true;
  return Status::Ok();
}

Status QpSolver::WarmStart(const VectorRef& x) {
  if (!setup_done_) return Status::Invalid("WarmStart before Setup");
  Status s = CheckSize("x", x.size(), n_, "entries");
  if (s.ok()) s = CheckFinite("x", x);
  if (!s.ok()) return s;
  x_.head(n_) = Dinv_.cwiseProduct(x);
  z_from_Ax_ = true;
  warm_started_ = true;
  return Status::Ok();
}

Status QpSolver::WarmStart(const VectorRef& x, const VectorRef& y) {
  if (!setup_done_) return Status::Invalid("WarmStart before Setup");
  Status s = check::First({CheckSize("x", x.size(), n_, "entries"), CheckSize("y", y.size(), m_, "entries")});
  if (s.ok()) s = check::First({CheckFinite("x", x), CheckFinite("y", y)});
  if (!s.ok()) return s;
  x_.head(n_) = Dinv_.cwiseProduct(x);
  for (int i = 0; i < m_; ++i) y_[i] = row_type_[i] == kLoose ? 0.0 : c_ * Einv_[i] * y[i];
  z_from_Ax_ = true;
  warm_started_ = true;
  return Status::Ok();
}

// ---------------------------------------------------------------------------------------------
// ADMM.

void QpSolver::InitialPass() {
  BlockProduct(x_, Ax_);
  for (int i = active_rows_; i < m_; ++i) Ax_[i] = z_[i] = y_[i] = dAx_[i] = dy_[i] = 0.0;
  for (int i = 0; i < m_; ++i) {
    if (z_from_Ax_) z_[i] = Ax_[i];
    if (row_type_[i] == kLoose) y_[i] = 0.0;
    w_[i] = rho_vec_[i] * z_[i] - y_[i];
    // dy is projected on the polar of the recession cone of [l, u] by these caps.
    dy_cap_hi_[i] = u_[i] == kInf ? 0.0 : kInf;
    dy_cap_lo_[i] = l_[i] == -kInf ? 0.0 : -kInf;
  }
  BlockTransposeProduct(w_, Atw_);
  z_from_Ax_ = false;
}

// Per row: z~_i = a_i x~; relaxed zr = alpha z~_i + (1 - alpha) z_i; z+ = clamp(zr + y_i / rho_i,
// l_i, u_i); y+ = y_i + rho_i (zr - z+); A x+ = alpha z~ + (1 - alpha) A x without a product.
// Loose rows need no case of their own: rho_i = 1/rho_i = 0 and infinite bounds keep y_i = 0.
// Then A'(rho z+ - y+) for the next x step, and at a check A'y+ and A'dy (dy projected on the
// polar of the recession cone of [l, u]) and A dx.
void QpSolver::RowPass(bool check) {
  const double alpha = settings_.alpha, beta = 1.0 - alpha;
  BlockProduct(xt_, zt_);
  const int rows = active_rows_;
  double* __restrict z = z_.data();
  double* __restrict y = y_.data();
  double* __restrict ax = Ax_.data();
  double* __restrict w = w_.data();
  const double* __restrict zt = zt_.data();
  const double* __restrict l = l_.data();
  const double* __restrict u = u_.data();
  const double* __restrict rho = rho_vec_.data();
  const double* __restrict rho_inv = rho_inv_vec_.data();
  if (check) {
    double* __restrict dax = dAx_.data();
    double* __restrict dy = dy_.data();
    const double* __restrict cap_hi = dy_cap_hi_.data();
    const double* __restrict cap_lo = dy_cap_lo_.data();
    for (int i = 0; i < rows; ++i) {
      const double zr = alpha * zt[i] + beta * z[i];
      const double ax_new = alpha * zt[i] + beta * ax[i];
      const double zn = std::min(std::max(zr + rho_inv[i] * y[i], l[i]), u[i]);
      const double yn = y[i] + rho[i] * (zr - zn);
      dax[i] = ax_new - ax[i];
      dy[i] = std::max(std::min(yn - y[i], cap_hi[i]), cap_lo[i]);
      ax[i] = ax_new;
      z[i] = zn;
      y[i] = yn;
      w[i] = rho[i] * zn - yn;
    }
    BlockTransposeProduct(y_, Aty_);
  } else {
    for (int i = 0; i < rows; ++i) {
      const double zr = alpha * zt[i] + beta * z[i];
      const double zn = std::min(std::max(zr + rho_inv[i] * y[i], l[i]), u[i]);
      const double yn = y[i] + rho[i] * (zr - zn);
      ax[i] = alpha * zt[i] + beta * ax[i];
      z[i] = zn;
      y[i] = yn;
      w[i] = rho[i] * zn - yn;
    }
  }
  BlockTransposeProduct(w_, Atw_);
}

QpSolver::Residuals QpSolver::ComputeResiduals(const Eigen::VectorXd& x, const Eigen::VectorXd& Ax,
                                               const Eigen::VectorXd& z, const Eigen::VectorXd& Aty, double eps_factor) {
  const int n = n_, a = active_rows_;  // rows beyond active_rows_ have Ax = z = 0
  const auto amax = [](const auto& e) { return e.size() > 0 ? e.cwiseAbs().maxCoeff() : 0.0; };
  Px_.head(n).noalias() = P_ * x.head(n);
  const auto r_prim = Ax.head(a) - z.head(a);
  const auto r_dual = Px_.head(n) + q_ + Aty.head(n);
  const auto s = (cinv_ * Dinv_.array()).matrix();
  // Scaled norms (for the rho estimate) and unscaled ones (for the test, unless scaled_termination).
  const double prim_s = amax(r_prim), ax_s = amax(Ax.head(a)), z_s = amax(z.head(a));
  const double dual_s = amax(r_dual), px_s = amax(Px_.head(n)), aty_s = amax(Aty.head(n)), q_s = amax(q_);
  Residuals r;
  const double ea = settings_.eps_abs * eps_factor, er = settings_.eps_rel * eps_factor;
  if (settings_.scaled_termination) {
    r.prim = prim_s;
    r.dual = dual_s;
    r.prim_tol = ea + er * std::max(ax_s, z_s);
    r.dual_tol = ea + er * std::max({px_s, aty_s, q_s});
  } else {
    const auto e = Einv_.head(a);
    r.prim = amax(r_prim.cwiseProduct(e));
    r.dual = amax(r_dual.cwiseProduct(s));
    r.prim_tol = ea + er * std::max(amax(Ax.head(a).cwiseProduct(e)), amax(z.head(a).cwiseProduct(e)));
    r.dual_tol = ea + er * std::max({amax(Px_.head(n).cwiseProduct(s)), amax(Aty.head(n).cwiseProduct(s)),
                                     amax(q_.cwiseProduct(s))});
  }
  // A non-finite iterate never passes (maxCoeff may skip NaN).
  if (!std::isfinite(x.head(n).sum() + z.head(a).sum() + Aty.head(n).sum())) r.prim = r.dual = kInf;
  r.prim_scaled_ratio = prim_s / (std::max(ax_s, z_s) + kDivisionTol);
  r.dual_scaled_ratio = dual_s / (std::max({px_s, aty_s, q_s}) + kDivisionTol);
  return r;
}

bool QpSolver::PrimalInfeasible() {
  // Unscaled dy = E dy^ / c and A'dy = D^-1 A^'dy^ / c; the common 1/c cancels.
  // Rows beyond active_rows_ are loose: their dy is 0.
  const int a = active_rows_;
  const double dy_norm = a > 0 ? E_.head(a).cwiseProduct(dy_.head(a)).cwiseAbs().maxCoeff() : 0.0;
  if (!(dy_norm > 1e-20)) return false;
  const double eps = settings_.eps_primal_infeasible * dy_norm;
  double support = 0.0;
  for (int i = 0; i < a; ++i) {
    if (dy_[i] > 0.0) support += u_[i] * dy_[i];
    if (dy_[i] < 0.0) support += l_[i] * dy_[i];
  }
  if (!(support < -eps)) return false;
  BlockTransposeProduct(dy_, Atdy_);
  for (int j = 0; j < n_; ++j) {
    if (std::abs(Dinv_[j] * Atdy_[j]) > eps) return false;
  }
  for (int i = 0; i < m_; ++i) primal_certificate_[i] = i < a ? E_[i] * dy_[i] / dy_norm : 0.0;
  return true;
}

bool QpSolver::DualInfeasible() {
  // Unscaled dx = D dx^; P dx = D^-1 P^ dx^ / c; q'dx = q^'dx^ / c; A dx = E^-1 A^ dx^.
  double dx_norm = 0.0;
  for (int j = 0; j < n_; ++j) {
    dx_[j] = x_[j] - x_prev_[j];
    dx_norm = std::max(dx_norm, std::abs(D_[j] * dx_[j]));
  }
  if (dx_norm < 1e-20) return false;
  const double eps = settings_.eps_dual_infeasible * dx_norm;
  if (!(cinv_ * q_.dot(dx_.head(n_)) < -eps)) return false;
  for (int i = 0; i < active_rows_; ++i) {
    const double adx = Einv_[i] * dAx_[i];
    if (u_[i] != kInf && adx > eps) return false;
    if (l_[i] != -kInf && adx < -eps) return false;
  }
  work_n_.head(n_).noalias() = P_ * dx_.head(n_);
  for (int j = 0; j < n_; ++j) {
    if (std::abs(cinv_ * Dinv_[j] * work_n_[j]) > eps) return false;
  }
  for (int j = 0; j < n_; ++j) dual_certificate_[j] = D_[j] * dx_[j] / dx_norm;
  return true;
}

double QpSolver::Objective(const Eigen::VectorXd& x_scaled) {
  work_n_.head(n_).noalias() = P_ * x_scaled.head(n_);
  return cinv_ * (0.5 * x_scaled.head(n_).dot(work_n_.head(n_)) + q_.dot(x_scaled.head(n_)));
}

void QpSolver::StoreSolution(QpStatus status) {
  summary_.status = status;
  x_out_ = D_.cwiseProduct(x_.head(n_));
  for (int i = 0; i < m_; ++i) {
    y_out_[i] = cinv_ * E_[i] * y_[i];
    z_out_[i] = Einv_[i] * z_[i];
  }
  switch (status) {
    case QpStatus::kPrimalInfeasible: summary_.objective = kInf; break;
    case QpStatus::kDualInfeasible: summary_.objective = -kInf; break;
    case QpStatus::kNonConvex:
    case QpStatus::kUnsolved: summary_.objective = kNaN; break;
    default: summary_.objective = Objective(x_);
  }
  summary_.rho = rho_;
}

QpStatus QpSolver::Solve() {
  const Clock::time_point start = Clock::now();
  summary_.iterations = 0;
  summary_.polished = false;
  summary_.rho_updates = 0;
  summary_.factorizations = 0;
  summary_.primal_residual = summary_.dual_residual = kNaN;
  const auto finish = [&](QpStatus status) {
    StoreSolution(status);
    summary_.total_factorizations += summary_.factorizations;
    ++summary_.total_solves;
    summary_.solve_time_us = std::chrono::duration<double, std::micro>(Clock::now() - start).count();
    return status;
  };
  if (!setup_done_) return finish(QpStatus::kUnsolved);
  if (non_convex_) return finish(QpStatus::kNonConvex);
  if (!settings_.warm_start && !warm_started_) ResetIterate();
  warm_started_ = false;
  if (gram_dirty_) {
    ComputeGram();
    gram_dirty_ = false;
    factor_dirty_ = true;
  }
  if (factor_dirty_) {
    if (!Factor()) return finish(QpStatus::kNonConvex);
    factor_dirty_ = false;
  }
  InitialPass();

  const double alpha = settings_.alpha, sigma = settings_.sigma;
  const int n = n_;
  const bool timed = settings_.time_limit_s > 0.0;
  int since_rho = 0, rho_interval = settings_.adaptive_rho_interval;
  QpStatus status = QpStatus::kMaxIterations;
  Residuals res{};
  for (int k = 1; k <= settings_.max_iterations; ++k) {
    const bool last = k == settings_.max_iterations;
    const bool check = last || k % settings_.check_interval == 0;
    rhs_.head(n) = sigma * x_.head(n) - q_ + Atw_.head(n);
    auto xt = xt_.head(n);
    xt = rhs_.head(n);
    llt_.solveInPlace(xt);
    if (check) x_prev_.head(n) = x_.head(n);
    RowPass(check);
    x_.head(n) = alpha * xt_.head(n) + (1.0 - alpha) * x_.head(n);
    summary_.iterations = k;
    since_rho += 1;
    if (!check) continue;

    res = ComputeResiduals(x_, Ax_, z_, Aty_, 1.0);
    summary_.primal_residual = res.prim;
    summary_.dual_residual = res.dual;
    if (res.prim <= res.prim_tol && res.dual <= res.dual_tol) {
      status = QpStatus::kSolved;
      break;
    }
    if (PrimalInfeasible()) {
      status = QpStatus::kPrimalInfeasible;
      break;
    }
    if (DualInfeasible()) {
      status = QpStatus::kDualInfeasible;
      break;
    }
    const bool out_of_time =
        timed && std::chrono::duration<double>(Clock::now() - start).count() > settings_.time_limit_s;
    if (last || out_of_time) {
      const double f = settings_.inaccurate_factor;
      const bool close = res.prim <= f * res.prim_tol && res.dual <= f * res.dual_tol;
      status = close ? QpStatus::kSolvedInaccurate : (last ? QpStatus::kMaxIterations : QpStatus::kTimeLimit);
      break;
    }
    if (settings_.adaptive_rho && since_rho >= rho_interval) {
      since_rho = 0;
      const double estimate =
          rho_ * std::sqrt(res.prim_scaled_ratio / (res.dual_scaled_ratio + kDivisionTol));
      const double rho_new = std::clamp(estimate, settings_.rho_min, settings_.rho_max);
      const double tol = settings_.adaptive_rho_tolerance;
      if (std::isfinite(rho_new) && (rho_new > rho_ * tol || rho_new < rho_ / tol)) {
        const double f = rho_new / rho_;
        SetRho(rho_new);
        // A'(rho' z - y) = f A'(rho z) - A'y = f (A'w + A'y) - A'y.
        Atw_.head(n) = f * (Atw_.head(n) + Aty_.head(n)) - Aty_.head(n);
        ++summary_.rho_updates;
        // Each change restarts part of the progress: the next estimate waits twice as long, so
        // an oscillating estimate cannot keep ADMM from converging.
        rho_interval *= 2;
        if (!Factor()) return finish(QpStatus::kNonConvex);
      }
    }
  }
  if (status == QpStatus::kSolved && settings_.polish && polish_allocated_) summary_.polished = Polish(res);
  return finish(status);
}

// ---------------------------------------------------------------------------------------------
// Polishing.

bool QpSolver::Polish(const Residuals& admm) {
  const int n = n_;
  // Active rows: lower when z - l < -y, upper when u - z < y (equalities always, at l).
  int k = 0;
  for (int i = 0; i < active_rows_; ++i) {
    if (row_type_[i] == kLoose) continue;
    const bool lower = z_[i] - l_[i] < -y_[i];
    const bool upper = u_[i] - z_[i] < y_[i];
    if (row_type_[i] == kEquality || lower || upper) {
      active_index_[k] = i;
      active_bound_[k] = (row_type_[i] == kEquality || (lower && !upper)) ? l_[i] : u_[i];
      if (lower && upper) active_bound_[k] = y_[i] < 0.0 ? l_[i] : u_[i];
      ++k;
    }
  }
  const int size = n + k;
  const double delta = settings_.polish_delta;
  // Regularized KKT [P + dI, A'; A, -dI], lower triangle, row-major access through kkt_(i, j).
  auto K = kkt_.topLeftCorner(size, size);
  K.topLeftCorner(n, n) = P_;
  K.topLeftCorner(n, n).diagonal().array() += delta;
  for (int r = 0; r < k; ++r) {
    K.row(n + r).head(n) = A_.row(active_index_[r]).head(n);
    K.row(n + r).segment(n, r + 1).setZero();
    K(n + r, n + r) = -delta;
  }
  // LDL' in place (quasi-definite: exists without pivoting; d > 0 on x, < 0 on y).
  auto d = kkt_diag_.head(size);
  for (int j = 0; j < size; ++j) {
    double dj = K(j, j);
    for (int c = 0; c < j; ++c) dj -= K(j, c) * K(j, c) * d[c];
    if (!std::isfinite(dj) || (j < n ? dj <= 0.0 : dj >= 0.0)) return false;
    d[j] = dj;
    // Row j of L times d, used for the column below.
    for (int c = 0; c < j; ++c) kkt_res_[c] = K(j, c) * d[c];
    for (int i = j + 1; i < size; ++i) {
      double v = K(i, j);
      for (int c = 0; c < j; ++c) v -= K(i, c) * kkt_res_[c];
      K(i, j) = v / dj;
    }
  }
  const auto solve = [&](Eigen::VectorXd& b) {  // b <- K_delta^-1 b over [0, size)
    for (int i = 0; i < size; ++i) {
      double v = b[i];
      for (int c = 0; c < i; ++c) v -= K(i, c) * b[c];
      b[i] = v;
    }
    for (int i = 0; i < size; ++i) b[i] /= d[i];
    for (int i = size - 1; i >= 0; --i) {
      double v = b[i];
      for (int r = i + 1; r < size; ++r) v -= K(r, i) * b[r];
      b[i] = v;
    }
  };
  // Solve, then refine against the unregularized KKT [P, A'; A, 0] [x; y] = [-q; b].
  auto sol = kkt_sol_.head(size);
  for (int j = 0; j < n; ++j) kkt_sol_[j] = -q_[j];
  for (int r = 0; r < k; ++r) kkt_sol_[n + r] = active_bound_[r];
  solve(kkt_sol_);
  for (int it = 0; it < settings_.polish_refine_iterations; ++it) {
    // Residual r = rhs - K0 sol.
    kkt_rhs_.head(n) = -q_;
    kkt_rhs_.head(n).noalias() -= P_ * sol.head(n);
    for (int r = 0; r < k; ++r) {
      const double yr = sol[n + r];
      kkt_rhs_.head(n) -= yr * A_.row(active_index_[r]).head(n).transpose();
      kkt_rhs_[n + r] = active_bound_[r] - A_.row(active_index_[r]).head(n).dot(sol.head(n));
    }
    solve(kkt_rhs_);
    sol += kkt_rhs_.head(size);
  }
  if (!sol.allFinite()) return false;

  // The polished point and its residuals.
  x_pol_.setZero();
  x_pol_.head(n) = sol.head(n);
  y_pol_.setZero();
  for (int r = 0; r < k; ++r) y_pol_[active_index_[r]] = sol[n + r];
  BlockProduct(x_pol_, Ax_pol_);
  for (int i = active_rows_; i < m_; ++i) Ax_pol_[i] = 0.0;
  for (int i = 0; i < m_; ++i) z_pol_[i] = std::clamp(Ax_pol_[i], l_[i], u_[i]);
  BlockTransposeProduct(y_pol_, Aty_pol_);
  const Residuals pol = ComputeResiduals(x_pol_, Ax_pol_, z_pol_, Aty_pol_, 1.0);
  // Multipliers with the wrong sign mean a wrong active set: the polished point is then not
  // optimal even if its residuals are small.
  double wrong_sign = 0.0;
  for (int r = 0; r < k; ++r) {
    const int i = active_index_[r];
    if (row_type_[i] == kEquality) continue;
    const double yu = cinv_ * E_[i] * y_pol_[i];
    wrong_sign = std::max(wrong_sign, active_bound_[r] == l_[i] ? yu : -yu);
  }
  const bool better = pol.prim <= std::max(admm.prim, 1e-10) && pol.dual <= std::max(admm.dual, 1e-10) &&
                      wrong_sign <= pol.dual_tol;
  if (!better) return false;
  x_ = x_pol_;
  y_ = y_pol_;
  z_ = z_pol_;
  Ax_ = Ax_pol_;
  summary_.primal_residual = pol.prim;
  summary_.dual_residual = pol.dual;
  return true;
}

}  // namespace dynfly::control

// A dense QP solver for small problems solved many times (spec 40 section 4): OSQP's ADMM,
// written for dense data with a cached factorization of the reduced n x n system.
//
// Problem (OSQP's form):
//   minimize 1/2 x'Px + q'x   subject to   l <= Ax <= u,
//   x in R^n, P (n x n) symmetric positive semidefinite, A (m x n), l, u in [-inf, +inf]^m with
//   l <= u. A bound of magnitude >= kQpInfinity (1e20) counts as infinite. Rows with l = u
//   (to 1e-4 in the scaled data) are equalities; rows with both bounds infinite are loose.
//
// Algorithm (Stellato, Banjac, Goulart, Bemporad, Boyd, "OSQP: an operator splitting solver for
// quadratic programs", Math. Prog. Comp. 2020, algorithm 1), on the scaled data (see Ruiz
// below), with R = diag(rho_i) (rho for inequalities, rho_equality_factor * rho for
// equalities, 0 for loose rows) and iterate (x, z, y):
//   x~   = K^-1 (sigma x - q + A'(R z - y)),   K = P + sigma I + A'RA   (n x n, PD)
//   z~   = A x~
//   x+   = alpha x~ + (1 - alpha) x
//   z+   = Pi_[l,u](alpha z~ + (1 - alpha) z + R^-1 y)
//   y+   = y + R (alpha z~ + (1 - alpha) z - z+)
// K is the KKT system [P + sigma I, A'; A, -R^-1] with the z block eliminated, so it has the size
// of x (45 for the MPC) however many rows there are. It is factored by a dense Cholesky (Eigen
// LLT on preallocated storage) and refactored only when rho, P or A change. With A'RA kept as
// G = sum_i w_i a_i a_i' (w = rho_i / rho in {0, 1, factor}), a new rho costs K = P + sigma I +
// rho G and one Cholesky: O(n^3 / 3); new A values cost G once more: O(n^2 m / 2).
// Per iteration: z~ = A x~, the element-wise z and y updates, and A'(R z+ - y+) for the next
// x step (A x+ = alpha z~ + (1 - alpha) A x needs no product). A is column-major; consecutive
// rows whose nonzero prefixes end within two columns of each other are one dense block, so the
// products skip the zeros of a causal (MPC) structure; the block kernels have an AVX2 + FMA
// version picked at run time (src/control/dense_kernels.hpp).
//
// Termination (checked every check_interval iterations, and at the last one), on the unscaled
// residuals unless scaled_termination:
//   r_prim = ||Ax - z||_inf <= eps_abs + eps_rel max(||Ax||_inf, ||z||_inf)
//   r_dual = ||Px + q + A'y||_inf <= eps_abs + eps_rel max(||Px||_inf, ||A'y||_inf, ||q||_inf)
// Infeasibility certificates from the last step dy = y+ - y, dx = x+ - x (OSQP section 3.4):
//   primal infeasible: ||A'dy||_inf <= eps_pinf ||dy||_inf and u'max(dy, 0) + l'min(dy, 0) <
//     -eps_pinf ||dy||_inf (dy first projected on the polar of the bounds' recession cone);
//   dual infeasible: ||P dx||_inf <= eps_dinf ||dx||, q'dx < -eps_dinf ||dx||, and (A dx)_i <=
//     eps_dinf ||dx|| where u_i is finite, >= -eps_dinf ||dx|| where l_i is finite.
// Adaptive rho (OSQP section 5.2): after adaptive_rho_interval iterations
//   rho' = rho sqrt((r_prim / max(||Ax||, ||z||)) / (r_dual / max(||Px||, ||A'y||, ||q||)))
// (scaled residuals), taken (with a refactorization) when it differs from rho by more than
// adaptive_rho_tolerance times; after each change the interval doubles (within one Solve), so
// an oscillating estimate cannot stall convergence. rho carries over to the next Solve.
// Polishing (OSQP section 4): guess the active rows from (z, y), solve the equality-constrained
// QP on them through the regularized quasi-definite KKT [P + dI, A_act'; A_act, -dI] (dense
// LDL', no pivoting needed) with iterative refinement on the unregularized system, and keep the
// result only if its residuals are no worse and its multipliers have the right signs.
// Ruiz scaling (OSQP section 5.1): scaling_iterations rounds of equilibrating the columns of
// [P A'; A 0] in the infinity norm give D (n) and E (m), then a cost scale c:
//   P^ = c D P D, q^ = c D q, A^ = E A D, l^ = E l, u^ = E u; x = D x^, y = E y^ / c.
// The scaling is recomputed when P or A change (UpdateP / UpdateA / UpdatePA) unless
// rescale_on_update is false, in which case the scaling of Setup is kept (the caller vouches the
// new data is alike).
//
// Lifecycle: Setup (validates, allocates, factors) once; then any of UpdateQ / UpdateBounds /
// UpdateP / UpdateA / UpdatePA / UpdateSettings / WarmStart, then Solve. Update* and WarmStart validate their input and
// return a Status naming the field (bad sizes, NaN, l > u, non-symmetric P) and leave the
// solver unchanged on error. After Setup nothing allocates: Update*, WarmStart and Solve run on
// preallocated storage (tests/control check it with a counting allocator). Solve never throws.
// An outcome is a QpStatus, not an error: a P that is not positive semidefinite (P + sigma I
// has no Cholesky factor) gives QpStatus::kNonConvex.
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "dynfly/core/options.hpp"

namespace dynfly::control {
namespace kernels {
struct DenseKernels;
}

// A bound of at least this magnitude is infinite (as 1e30 is for OSQP).
inline constexpr double kQpInfinity = 1e20;

struct QpSettings {
  double rho = 0.1;                     // initial ADMM step; OSQP default
  double sigma = 1e-6;                  // x regularization of K; OSQP default
  double alpha = 1.6;                   // over-relaxation in (0, 2); OSQP default
  double rho_equality_factor = 1e3;     // rho of equality rows over rho; OSQP's RHO_EQ_OVER_RHO_INEQ
  double rho_min = 1e-6;                // OSQP's RHO_MIN
  double rho_max = 1e6;                 // OSQP's RHO_MAX
  int max_iterations = 4000;            // OSQP default
  double eps_abs = 1e-3;                // OSQP default
  double eps_rel = 1e-3;                // OSQP default
  double eps_primal_infeasible = 1e-4;  // OSQP default
  double eps_dual_infeasible = 1e-4;    // OSQP default
  double inaccurate_factor = 10.0;      // at the iteration or time limit, residuals within this times eps give kSolvedInaccurate; OSQP's factor
  int check_interval = 5;               // iterations between termination checks; ours (OSQP: 25, its checks cost a pass more)
  bool scaled_termination = false;      // test the residuals of the scaled problem; OSQP default false
  int scaling_iterations = 10;          // Ruiz rounds, 0 = no scaling; OSQP default
  bool rescale_on_update = true;        // recompute the scaling on UpdateP / UpdateA (OSQP does)
  bool adaptive_rho = true;             // OSQP default
  int adaptive_rho_interval = 25;       // iterations between rho updates (a multiple of check_interval); ours (OSQP: by time)
  double adaptive_rho_tolerance = 5.0;  // rho changes only by more than this factor; OSQP default
  bool polish = false;                  // OSQP default
  double polish_delta = 1e-6;           // KKT regularization of polishing; OSQP default
  int polish_refine_iterations = 3;     // OSQP default
  double time_limit_s = 0.0;            // wall time of one Solve, 0 = none; OSQP's time_limit
  bool warm_start = true;               // start from the last iterate (or WarmStart's); false: from zero

  template <class Self, class V>
  static void VisitFields(Self& s, V& v) {
    v("rho", s.rho, "-", "initial ADMM step size rho");
    v("sigma", s.sigma, "-", "regularization of x in K = P + sigma I + A'RA");
    v("alpha", s.alpha, "-", "over-relaxation, in (0, 2)");
    v("rho_equality_factor", s.rho_equality_factor, "-", "rho of an equality row over rho");
    v("rho_min", s.rho_min, "-", "lower limit of rho");
    v("rho_max", s.rho_max, "-", "upper limit of rho");
    v("max_iterations", s.max_iterations, "-", "ADMM iteration limit");
    v("eps_abs", s.eps_abs, "-", "absolute tolerance of the primal and dual residuals");
    v("eps_rel", s.eps_rel, "-", "relative tolerance of the primal and dual residuals");
    v("eps_primal_infeasible", s.eps_primal_infeasible, "-", "tolerance of the primal infeasibility certificate");
    v("eps_dual_infeasible", s.eps_dual_infeasible, "-", "tolerance of the dual infeasibility certificate");
    v("inaccurate_factor", s.inaccurate_factor, "-", "at a limit, residuals within this times the tolerances give solved_inaccurate");
    v("check_interval", s.check_interval, "-", "iterations between termination checks");
    v("scaled_termination", s.scaled_termination, "-", "test the residuals of the scaled problem");
    v("scaling_iterations", s.scaling_iterations, "-", "Ruiz equilibration rounds (0: no scaling)");
    v("rescale_on_update", s.rescale_on_update, "-", "recompute the scaling when P or A change");
    v("adaptive_rho", s.adaptive_rho, "-", "adapt rho to the ratio of the residuals");
    v("adaptive_rho_interval", s.adaptive_rho_interval, "-", "iterations between rho updates");
    v("adaptive_rho_tolerance", s.adaptive_rho_tolerance, "-", "rho changes only by more than this factor");
    v("polish", s.polish, "-", "refine the solution on the guessed active set");
    v("polish_delta", s.polish_delta, "-", "regularization of the polishing KKT system");
    v("polish_refine_iterations", s.polish_refine_iterations, "-", "iterative refinement steps of polishing");
    v("time_limit_s", s.time_limit_s, "s", "wall-time limit of one Solve (0: none)");
    v("warm_start", s.warm_start, "-", "start from the previous iterate instead of zero");
  }
  Status Validate() const;
};

enum class QpStatus : std::uint8_t {
  kUnsolved = 0,          // no Solve yet
  kSolved,
  kSolvedInaccurate,      // stopped at a limit with residuals within inaccurate_factor times eps
  kPrimalInfeasible,
  kDualInfeasible,
  kMaxIterations,
  kTimeLimit,
  kNonConvex,             // P + sigma I is not positive definite
};
const char* ToString(QpStatus s);  // "solved", "solved_inaccurate", ...
// Solved or solved inaccurately: x is a usable (approximate) minimizer.
inline bool HasSolution(QpStatus s) { return s == QpStatus::kSolved || s == QpStatus::kSolvedInaccurate; }

struct QpSummary {
  QpStatus status = QpStatus::kUnsolved;
  int iterations = 0;
  double primal_residual = 0.0;  // ||Ax - z||_inf (unscaled)
  double dual_residual = 0.0;    // ||Px + q + A'y||_inf (unscaled)
  double objective = 0.0;        // 1/2 x'Px + q'x; +inf when primal infeasible, -inf when dual infeasible
  double rho = 0.0;              // rho at the end
  bool polished = false;         // the polished solution was kept
  int rho_updates = 0;           // in this Solve
  int factorizations = 0;        // in this Solve
  double solve_time_us = 0.0;    // wall time of Solve, factorizations included
  // Over the solver's life:
  int setups = 0;
  std::int64_t total_factorizations = 0;
  std::int64_t total_solves = 0;
};

// Problem data in the dense form of the solver and of the `dynfly qp` JSON files.
struct QpProblem {
  Eigen::MatrixXd P;  // n x n
  Eigen::VectorXd q;  // n
  Eigen::MatrixXd A;  // m x n
  Eigen::VectorXd l;  // m
  Eigen::VectorXd u;  // m
  int n() const { return static_cast<int>(q.size()); }
  int m() const { return static_cast<int>(l.size()); }
};

class QpSolver {
 public:
  using MatrixRef = Eigen::Ref<const Eigen::MatrixXd>;
  using VectorRef = Eigen::Ref<const Eigen::VectorXd>;

  QpSolver() = default;

  // Validates everything (sizes, finiteness, symmetry of P to 1e-9 relative, l <= u) and
  // allocates for these sizes; m = 0 is allowed. Factors at once.
  Status Setup(const MatrixRef& P, const VectorRef& q, const MatrixRef& A, const VectorRef& l, const VectorRef& u,
               const QpSettings& settings = {});
  Status Setup(const QpProblem& problem, const QpSettings& settings = {});

  // Same sizes as at Setup. Nothing allocates.
  Status UpdateQ(const VectorRef& q);
  Status UpdateBounds(const VectorRef& l, const VectorRef& u);
  Status UpdateP(const MatrixRef& P);
  Status UpdateA(const MatrixRef& A);
  // Both at once: one rescaling instead of two.
  Status UpdatePA(const MatrixRef& P, const MatrixRef& A);
  // Settings that do not change sizes; switching polish on needs a new Setup (it allocates).
  Status UpdateSettings(const QpSettings& settings);
  // Starts the next Solve from x (and y, if given); z = Ax.
  Status WarmStart(const VectorRef& x);
  Status WarmStart(const VectorRef& x, const VectorRef& y);

  // Runs ADMM from the current iterate. Never throws, never allocates.
  QpStatus Solve();

  bool is_setup() const { return setup_done_; }
  int n() const { return n_; }
  int m() const { return m_; }
  // The unscaled solution of the last Solve: primal x, dual y (y_i < 0 where the lower bound is
  // active, > 0 where the upper one is), z = Ax projected on [l, u].
  const Eigen::VectorXd& x() const { return x_out_; }
  const Eigen::VectorXd& y() const { return y_out_; }
  const Eigen::VectorXd& z() const { return z_out_; }
  // After kPrimalInfeasible: the step dy (m entries, unscaled, |dy|_inf = 1) that certifies it;
  // after kDualInfeasible: the step dx (n entries).
  const Eigen::VectorXd& primal_certificate() const { return primal_certificate_; }
  const Eigen::VectorXd& dual_certificate() const { return dual_certificate_; }
  const QpSummary& summary() const { return summary_; }
  const QpSettings& settings() const { return settings_; }

 private:
  enum RowType : std::uint8_t { kLoose = 0, kInequality = 1, kEquality = 2 };

  Status CheckP(const MatrixRef& P) const;
  Status CheckA(const MatrixRef& A) const;
  Status CheckQ(const VectorRef& q) const;
  Status CheckBounds(const VectorRef& l, const VectorRef& u) const;
  // Scaled data from the raw copies: Ruiz (when asked) and the derived quantities.
  void ComputeScaling();
  void Rescale();
  Status IngestA(const MatrixRef& A);
  void ApplyMatrices(bool p_changed, bool a_changed);
  void ScaleVectors();
  // The iterate to unscaled form and back, around a change of the scaling.
  void UnscaleIterate();
  void RescaleIterate();
  void ClassifyRows();  // row types and the weights w_i of G
  void ComputeSpans();  // scan of A_raw_: raw norms, row ends, then the active rows and blocks
  void TakeRowEnds();   // row ends from the last scan
  void ComputeActiveRows();
  // out = A v and out = A'v over the row blocks (rows beyond active_rows_ untouched).
  void BlockProduct(const Eigen::VectorXd& x, Eigen::VectorXd& out) const;
  void BlockTransposeProduct(const Eigen::VectorXd& v, Eigen::VectorXd& out) const;
  void ComputeGram();   // G = sum_i w_i a_i a_i'
  bool Factor();        // K = P + sigma I + rho G and its Cholesky; false if not PD
  void CheckConvexity();
  void SetRho(double rho);
  void ResetIterate();
  // One ADMM pass over the rows: see the .cpp. `check` also computes A'y+, dy and A dx.
  void RowPass(bool check);
  void InitialPass();
  struct Residuals {
    double prim, dual, prim_tol, dual_tol;
    double prim_scaled_ratio, dual_scaled_ratio;  // for the rho estimate
  };
  Residuals ComputeResiduals(const Eigen::VectorXd& x, const Eigen::VectorXd& Ax, const Eigen::VectorXd& z,
                             const Eigen::VectorXd& Aty, double eps_factor);
  bool PrimalInfeasible();
  bool DualInfeasible();
  bool Polish(const Residuals& admm);
  void StoreSolution(QpStatus status);
  double Objective(const Eigen::VectorXd& x_scaled);

  QpSettings settings_;
  bool setup_done_ = false;
  int n_ = 0, m_ = 0;
  bool non_convex_ = false;
  bool factor_dirty_ = true;
  bool gram_dirty_ = true;
  bool z_from_Ax_ = false;    // the next Solve starts with z = Ax (after a warm start)
  bool warm_started_ = false;
  bool weights_stale_ = true;
  bool a_raw_stale_ = false;   // A_raw_ lags A_ (scaling off: A_ holds the raw A)  // the weights w_i must be recomputed even if no row changed type

  // Raw (unscaled) data.
  Eigen::MatrixXd P_raw_, A_raw_;
  Eigen::VectorXd q_raw_, l_raw_, u_raw_;
  // Scaling: x = D x^, constraint rows scaled by E, cost by c.
  Eigen::VectorXd D_, Dinv_, E_, Einv_;
  double c_ = 1.0, cinv_ = 1.0;
  // Scaled data.
  Eigen::MatrixXd P_, A_;
  Eigen::VectorXd q_, l_, u_;
  std::vector<std::uint8_t> row_type_;
  std::vector<int> row_end_;  // row i is zero from column row_end_[i] on
  struct RowBlock {
    int row, rows, cols;  // rows [row, row + rows) are zero from column `cols` on
  };
  std::vector<RowBlock> blocks_;
  int active_rows_ = 0;  // rows [active_rows_, m) are all loose and zero
  Eigen::VectorXd weight_;  // w_i
  Eigen::VectorXd rho_vec_, rho_inv_vec_;
  double rho_ = 0.1;
  Eigen::MatrixXd G_, K_;  // upper triangles
  Eigen::LLT<Eigen::MatrixXd, Eigen::Upper> llt_;
  Eigen::MatrixXd Aw_;  // w_i a_i, for G; scratch (the staging copy of a new A)
  const kernels::DenseKernels* kernels_ = nullptr;

  // Iterate (scaled) and work vectors.
  Eigen::VectorXd x_, z_, y_, Ax_, xt_, rhs_, Atw_, Aty_, Atdy_, dAx_, dy_, dx_, x_prev_, Px_, work_n_;
  Eigen::VectorXd zt_, w_, dy_cap_lo_, dy_cap_hi_;  // A x~, rho z - y, the caps projecting dy
  Eigen::VectorXd end_scratch_, finite_scratch_;
  // Unscaled outputs.
  Eigen::VectorXd x_out_, y_out_, z_out_, primal_certificate_, dual_certificate_;
  // Ruiz work; the infinity norms of the raw A's columns and rows, from the last scan.
  Eigen::VectorXd scale_col_, scale_row_, raw_col_max_, raw_row_max_;
  // Polishing (allocated at Setup only when polish is on): the reduced KKT and its rows.
  bool polish_allocated_ = false;
  Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> kkt_;
  Eigen::VectorXd kkt_rhs_, kkt_sol_, kkt_res_, kkt_diag_, x_pol_, y_pol_, z_pol_, Ax_pol_, Aty_pol_;
  std::vector<int> active_index_;
  std::vector<double> active_bound_;

  QpSummary summary_;
};

}  // namespace dynfly::control

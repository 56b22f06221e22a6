// The dense products of the QP solver's inner loop on column-major blocks (internal header).
//
// The build targets baseline x86-64 (SSE2), which leaves most of a modern core idle on these
// small products; each kernel therefore has a portable version (Eigen) and an AVX2 + FMA
// version, chosen once at run time from the CPU (no -march flag, so the library and its
// Eigen types stay the same for every user). The AVX2 functions use intrinsics only, never
// an inline function shared with other translation units.
#pragma once

namespace dynfly::control::kernels {

// A is rows x cols, column-major with leading dimension lda.
struct DenseKernels {
  // y[0:rows] = A x
  void (*mat_vec)(const double* A, int lda, int rows, int cols, const double* x, double* y);
  // y[0:cols] += A' v
  void (*mat_t_vec)(const double* A, int lda, int rows, int cols, const double* v, double* y);
  // Copies A to dst (leading dimension rows; dst may be null) and, per row i, sets end[i] to one
  // past its last nonzero column (as a double), acc[i] to NaN if any of its entries is not
  // finite (0 otherwise) and row_max[i] to max_j |A_ij|; col_max[j] = max_i |A_ij|. Returns
  // whether all entries are finite.
  bool (*scan_copy)(const double* A, int lda, int rows, int cols, double* dst, double* end, double* acc,
                    double* row_max, double* col_max);
  const char* name;
};

// The fastest kernels this CPU runs ("avx2" or "portable").
const DenseKernels& Best();
// The portable ones (tests compare the two).
const DenseKernels& Portable();

}  // namespace dynfly::control::kernels

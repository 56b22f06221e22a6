#include "dense_kernels.hpp"

#include <Eigen/Core>
#include <algorithm>
#include <cmath>

#if defined(__x86_64__) && defined(__GNUC__)
#include <immintrin.h>
#define DYNFLY_HAVE_AVX2_KERNELS 1
#endif

namespace dynfly::control::kernels {
namespace {

using ConstBlock = Eigen::Map<const Eigen::MatrixXd, 0, Eigen::OuterStride<>>;

void MatVecPortable(const double* A, int lda, int rows, int cols, const double* x, double* y) {
  Eigen::Map<Eigen::VectorXd>(y, rows).noalias() =
      ConstBlock(A, rows, cols, Eigen::OuterStride<>(lda)) * Eigen::Map<const Eigen::VectorXd>(x, cols);
}

void MatTVecPortable(const double* A, int lda, int rows, int cols, const double* v, double* y) {
  Eigen::Map<Eigen::VectorXd>(y, cols).noalias() +=
      ConstBlock(A, rows, cols, Eigen::OuterStride<>(lda)).transpose() * Eigen::Map<const Eigen::VectorXd>(v, rows);
}

// 0 * a is 0 for a finite a and NaN otherwise: per row, so that no sum waits on another.
bool ScanCopyPortable(const double* A, int lda, int rows, int cols, double* dst, double* end, double* acc,
                      double* row_max, double* col_max) {
  for (int i = 0; i < rows; ++i) end[i] = acc[i] = row_max[i] = 0.0;
  for (int j = 0; j < cols; ++j) {
    const double* col = A + static_cast<long>(j) * lda;
    double* out = dst != nullptr ? dst + static_cast<long>(j) * rows : nullptr;
    const double next = j + 1;
    double cmax = 0.0;
    for (int i = 0; i < rows; ++i) {
      const double a = std::abs(col[i]);
      acc[i] += col[i] * 0.0;
      end[i] = col[i] != 0.0 ? next : end[i];
      row_max[i] = std::max(row_max[i], a);
      cmax = std::max(cmax, a);
    }
    col_max[j] = cmax;
    if (out != nullptr) {
      for (int i = 0; i < rows; ++i) out[i] = col[i];
    }
  }
  bool finite = true;
  for (int i = 0; i < rows; ++i) finite = finite && acc[i] == 0.0;
  return finite;
}

#ifdef DYNFLY_HAVE_AVX2_KERNELS

// Lanes [0, rem) set, for the masked loads of a tail of rem = 1..3 rows.
alignas(32) const long long kMaskTable[8] = {-1, -1, -1, -1, 0, 0, 0, 0};

__attribute__((target("avx2,fma"))) inline __m256i TailMask(int rem) {
  return _mm256_loadu_si256(reinterpret_cast<const __m256i*>(kMaskTable + 4 - rem));
}

// y = A x, 16 rows at a time in registers, two columns per step (8 independent FMA chains).
__attribute__((target("avx2,fma"))) void MatVecAvx2(const double* A, int lda, int rows, int cols, const double* x,
                                                   double* y) {
  int r0 = 0;
  for (; r0 + 16 <= rows; r0 += 16) {
    __m256d a0 = _mm256_setzero_pd(), a1 = _mm256_setzero_pd(), a2 = _mm256_setzero_pd(), a3 = _mm256_setzero_pd();
    __m256d b0 = _mm256_setzero_pd(), b1 = _mm256_setzero_pd(), b2 = _mm256_setzero_pd(), b3 = _mm256_setzero_pd();
    int j = 0;
    for (; j + 2 <= cols; j += 2) {
      const double* c0 = A + static_cast<long>(j) * lda + r0;
      const double* c1 = c0 + lda;
      const __m256d x0 = _mm256_broadcast_sd(x + j), x1 = _mm256_broadcast_sd(x + j + 1);
      a0 = _mm256_fmadd_pd(_mm256_loadu_pd(c0), x0, a0);
      a1 = _mm256_fmadd_pd(_mm256_loadu_pd(c0 + 4), x0, a1);
      a2 = _mm256_fmadd_pd(_mm256_loadu_pd(c0 + 8), x0, a2);
      a3 = _mm256_fmadd_pd(_mm256_loadu_pd(c0 + 12), x0, a3);
      b0 = _mm256_fmadd_pd(_mm256_loadu_pd(c1), x1, b0);
      b1 = _mm256_fmadd_pd(_mm256_loadu_pd(c1 + 4), x1, b1);
      b2 = _mm256_fmadd_pd(_mm256_loadu_pd(c1 + 8), x1, b2);
      b3 = _mm256_fmadd_pd(_mm256_loadu_pd(c1 + 12), x1, b3);
    }
    if (j < cols) {
      const double* c0 = A + static_cast<long>(j) * lda + r0;
      const __m256d x0 = _mm256_broadcast_sd(x + j);
      a0 = _mm256_fmadd_pd(_mm256_loadu_pd(c0), x0, a0);
      a1 = _mm256_fmadd_pd(_mm256_loadu_pd(c0 + 4), x0, a1);
      a2 = _mm256_fmadd_pd(_mm256_loadu_pd(c0 + 8), x0, a2);
      a3 = _mm256_fmadd_pd(_mm256_loadu_pd(c0 + 12), x0, a3);
    }
    _mm256_storeu_pd(y + r0, _mm256_add_pd(a0, b0));
    _mm256_storeu_pd(y + r0 + 4, _mm256_add_pd(a1, b1));
    _mm256_storeu_pd(y + r0 + 8, _mm256_add_pd(a2, b2));
    _mm256_storeu_pd(y + r0 + 12, _mm256_add_pd(a3, b3));
  }
  // The rest, four rows (the last ones masked) at a time.
  for (; r0 < rows; r0 += 4) {
    const int rem = rows - r0 < 4 ? rows - r0 : 4;
    const __m256i mask = TailMask(rem);
    __m256d a0 = _mm256_setzero_pd(), b0 = _mm256_setzero_pd();
    int j = 0;
    for (; j + 2 <= cols; j += 2) {
      const double* c0 = A + static_cast<long>(j) * lda + r0;
      a0 = _mm256_fmadd_pd(_mm256_maskload_pd(c0, mask), _mm256_broadcast_sd(x + j), a0);
      b0 = _mm256_fmadd_pd(_mm256_maskload_pd(c0 + lda, mask), _mm256_broadcast_sd(x + j + 1), b0);
    }
    if (j < cols) {
      a0 = _mm256_fmadd_pd(_mm256_maskload_pd(A + static_cast<long>(j) * lda + r0, mask), _mm256_broadcast_sd(x + j), a0);
    }
    _mm256_maskstore_pd(y + r0, mask, _mm256_add_pd(a0, b0));
  }
}

// Sums of the four lanes of each of s0..s3, as one vector.
__attribute__((target("avx2,fma"))) inline __m256d Reduce4(__m256d s0, __m256d s1, __m256d s2, __m256d s3) {
  const __m256d t0 = _mm256_hadd_pd(s0, s1);
  const __m256d t1 = _mm256_hadd_pd(s2, s3);
  return _mm256_add_pd(_mm256_permute2f128_pd(t0, t1, 0x20), _mm256_permute2f128_pd(t0, t1, 0x31));
}

// y += A'v: four columns at a time share the loads of v.
__attribute__((target("avx2,fma"))) void MatTVecAvx2(const double* A, int lda, int rows, int cols, const double* v,
                                                    double* y) {
  const int full = rows / 4 * 4;
  const int rem = rows - full;
  const __m256i mask = TailMask(rem > 0 ? rem : 1);
  int j = 0;
  for (; j + 4 <= cols; j += 4) {
    const double* c0 = A + static_cast<long>(j) * lda;
    const double* c1 = c0 + lda;
    const double* c2 = c1 + lda;
    const double* c3 = c2 + lda;
    __m256d s0 = _mm256_setzero_pd(), s1 = _mm256_setzero_pd(), s2 = _mm256_setzero_pd(), s3 = _mm256_setzero_pd();
    for (int i = 0; i < full; i += 4) {
      const __m256d vv = _mm256_loadu_pd(v + i);
      s0 = _mm256_fmadd_pd(_mm256_loadu_pd(c0 + i), vv, s0);
      s1 = _mm256_fmadd_pd(_mm256_loadu_pd(c1 + i), vv, s1);
      s2 = _mm256_fmadd_pd(_mm256_loadu_pd(c2 + i), vv, s2);
      s3 = _mm256_fmadd_pd(_mm256_loadu_pd(c3 + i), vv, s3);
    }
    if (rem > 0) {
      const __m256d vv = _mm256_maskload_pd(v + full, mask);
      s0 = _mm256_fmadd_pd(_mm256_maskload_pd(c0 + full, mask), vv, s0);
      s1 = _mm256_fmadd_pd(_mm256_maskload_pd(c1 + full, mask), vv, s1);
      s2 = _mm256_fmadd_pd(_mm256_maskload_pd(c2 + full, mask), vv, s2);
      s3 = _mm256_fmadd_pd(_mm256_maskload_pd(c3 + full, mask), vv, s3);
    }
    _mm256_storeu_pd(y + j, _mm256_add_pd(_mm256_loadu_pd(y + j), Reduce4(s0, s1, s2, s3)));
  }
  for (; j < cols; ++j) {
    const double* c0 = A + static_cast<long>(j) * lda;
    __m256d s0 = _mm256_setzero_pd();
    for (int i = 0; i < full; i += 4) s0 = _mm256_fmadd_pd(_mm256_loadu_pd(c0 + i), _mm256_loadu_pd(v + i), s0);
    if (rem > 0) s0 = _mm256_fmadd_pd(_mm256_maskload_pd(c0 + full, mask), _mm256_maskload_pd(v + full, mask), s0);
    const __m256d r = Reduce4(s0, s0, s0, s0);
    y[j] += _mm256_cvtsd_f64(r);
  }
}

// Four rows at a time across all columns (columns stay in the cache: A is small); the column
// maxima are kept as four-lane vectors and reduced at the end.
__attribute__((target("avx2,fma"))) bool ScanCopyAvx2(const double* A, int lda, int rows, int cols, double* dst,
                                                     double* end, double* acc, double* row_max, double* col_max) {
  const int full = rows / 4 * 4;
  const __m256d zero = _mm256_setzero_pd();
  const __m256d sign = _mm256_set1_pd(-0.0);
  for (int j = 0; j < cols; ++j) col_max[j] = 0.0;
  for (int i = 0; i < full; i += 4) {
    __m256d e = zero, s = zero, rmax = zero;
    for (int j = 0; j < cols; ++j) {
      const long off = static_cast<long>(j) * lda + i;
      const __m256d v = _mm256_loadu_pd(A + off);
      if (dst != nullptr) _mm256_storeu_pd(dst + static_cast<long>(j) * rows + i, v);
      s = _mm256_add_pd(s, _mm256_mul_pd(v, zero));
      const __m256d nonzero = _mm256_cmp_pd(v, zero, _CMP_NEQ_UQ);
      e = _mm256_blendv_pd(e, _mm256_set1_pd(j + 1), nonzero);
      const __m256d a = _mm256_andnot_pd(sign, v);
      rmax = _mm256_max_pd(rmax, a);
      // Column maximum of these four rows.
      const __m128d h = _mm_max_pd(_mm256_castpd256_pd128(a), _mm256_extractf128_pd(a, 1));
      const double c = _mm_cvtsd_f64(_mm_max_sd(h, _mm_unpackhi_pd(h, h)));
      col_max[j] = c > col_max[j] ? c : col_max[j];
    }
    _mm256_storeu_pd(end + i, e);
    _mm256_storeu_pd(acc + i, s);
    _mm256_storeu_pd(row_max + i, rmax);
  }
  bool finite = true;
  for (int i = full; i < rows; ++i) {
    double e = 0.0, s = 0.0, r = 0.0;
    for (int j = 0; j < cols; ++j) {
      const double v = A[static_cast<long>(j) * lda + i];
      if (dst != nullptr) dst[static_cast<long>(j) * rows + i] = v;
      s += v * 0.0;
      if (v != 0.0) e = j + 1;
      const double a = v < 0.0 ? -v : v;
      r = a > r ? a : r;
      col_max[j] = a > col_max[j] ? a : col_max[j];
    }
    end[i] = e;
    acc[i] = s;
    row_max[i] = r;
  }
  for (int i = 0; i < rows; ++i) finite = finite && acc[i] == 0.0;
  return finite;
}

#endif  // DYNFLY_HAVE_AVX2_KERNELS

const DenseKernels kPortable{MatVecPortable, MatTVecPortable, ScanCopyPortable, "portable"};

DenseKernels Select() {
#ifdef DYNFLY_HAVE_AVX2_KERNELS
  __builtin_cpu_init();
  if (__builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma")) return {MatVecAvx2, MatTVecAvx2, ScanCopyAvx2, "avx2"};
#endif
  return kPortable;
}

}  // namespace

const DenseKernels& Best() {
  static const DenseKernels k = Select();
  return k;
}

const DenseKernels& Portable() { return kPortable; }

}  // namespace dynfly::control::kernels

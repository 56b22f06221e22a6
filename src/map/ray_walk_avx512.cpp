// The AVX-512 packet ray walker (see ray_walk.hpp). Built with -mavx512f -mavx512cd -mpopcnt
// on x86-64; elsewhere it is an empty stub and kAvx512RayWalkBuilt is false.
//
// Lane by lane this is the scalar walk of occupancy_map.cpp: the same setup (t of the first
// boundary per axis = (boundary - origin) / d, increment |1 / d|), then exactly |delta|_1
// steps, each along the axis of the smallest t (x, then y, then z on ties), an axis that has
// made its steps getting t = inf; a step out of the window ends the ray without an end cell.
// Instead of per-step branches a lane knows in advance, per axis, after how many of its steps
// the local index wraps (the ring buffer) and after how many it leaves the window.
//
// Each step first lists the 16 lanes' current cells that are new this batch: a gather of
// their bit-set words, the lanes whose bit is clear, of those the first lane of each equal
// index (vpconflictd), compressed to the list; their bits are then set with one scatter (one
// by one when two of them share a word). Two packets are walked side by side so that one's
// dependency chain hides behind the other's.
// Cost: O(steps of the longest ray of each packet) vector steps per packet, so rays come
// sorted by length (docs/map.md has the measurements).
#include "ray_walk.hpp"

#if defined(__x86_64__) && defined(__AVX512F__) && defined(__AVX512CD__)
// GCC 12's AVX-512 headers trip -Wmaybe-uninitialized on their own _mm512_undefined_*()
// placeholders (GCC bug 105593, fixed in GCC 13).
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#include <immintrin.h>

namespace dynfly::map::detail {
namespace {

struct Packet {
  __m512 t0, t1, t2;               // parameter of the next boundary per axis (inf: no more steps)
  __m512 dt0, dt1, dt2;            // parameter between boundaries
  __m512i left0, left1, left2;     // steps still to make per axis
  __m512i exit0, exit1, exit2;     // value of left after the step that leaves the window (-1: never)
  __m512i wrap0, wrap1, wrap2;     // value of left after the step whose local index wraps (-1: never)
  __m512i step0, step1, step2;     // local index change of a step
  __m512i wstep0, wstep1, wstep2;  // local index change of the wrapping step
  __m512i cell;                    // local index of the current cell
  __mmask16 exited;
};

// floor() as FloorToInt does it: truncate, then one down where that rounded up.
inline __m512i Floor(__m512 x) {
  const __m512i i = _mm512_cvttps_epi32(x);
  const __mmask16 up = _mm512_cmp_ps_mask(x, _mm512_cvtepi32_ps(i), _CMP_LT_OQ);
  return _mm512_mask_sub_epi32(i, up, i, _mm512_set1_epi32(1));
}

// One axis of the setup of 16 rays starting at entry p.
inline void SetupAxis(const RayPackets& r, int a, std::size_t p, __m512& t, __m512& dt, __m512i& left, __m512i& exit,
                      __m512i& wrap, __m512i& step, __m512i& wstep) {
  const __m512 e = _mm512_loadu_ps(r.end[a] + p);
  const __m512 o = _mm512_set1_ps(r.origin[a]);
  const __m512i u0 = _mm512_set1_epi32(r.origin_cell[a]);
  const __m512i zero = _mm512_setzero_si512();
  const __m512i one = _mm512_set1_epi32(1);
  const __m512i minus_one = _mm512_set1_epi32(-1);
  const __m512i delta = _mm512_sub_epi32(Floor(e), u0);
  const __mmask16 pos = _mm512_cmpgt_epi32_mask(delta, zero);
  const __mmask16 neg = _mm512_cmplt_epi32_mask(delta, zero);
  const __mmask16 moves = pos | neg;
  left = _mm512_abs_epi32(delta);
  const __m512 d = _mm512_sub_ps(e, o);
  const __m512 boundary = _mm512_cvtepi32_ps(_mm512_mask_add_epi32(u0, pos, u0, one));
  const __m512 inf = _mm512_set1_ps(__builtin_inff());
  t = _mm512_mask_div_ps(inf, moves, _mm512_sub_ps(boundary, o), d);
  dt = _mm512_abs_ps(_mm512_maskz_div_ps(moves, _mm512_set1_ps(1.0F), d));
  // Steps until the walk leaves the window / the local index wraps.
  const __m512i n = _mm512_set1_epi32(r.size[a]);
  const __m512i w = _mm512_set1_epi32(r.wrap[a]);
  const __m512i to_exit = _mm512_mask_blend_epi32(pos, _mm512_add_epi32(u0, one), _mm512_sub_epi32(n, u0));
  const __m512i to_wrap =
      _mm512_mask_blend_epi32(pos, _mm512_add_epi32(_mm512_sub_epi32(u0, w), one), _mm512_sub_epi32(w, u0));
  const __mmask16 exits = moves & _mm512_cmple_epi32_mask(to_exit, left);
  const __mmask16 wraps = moves & _mm512_cmpge_epi32_mask(to_wrap, one) & _mm512_cmple_epi32_mask(to_wrap, left);
  exit = _mm512_mask_sub_epi32(minus_one, exits, left, to_exit);
  wrap = _mm512_mask_sub_epi32(minus_one, wraps, left, to_wrap);
  const __m512i stride = _mm512_set1_epi32(r.stride[a]);
  const __m512i span = _mm512_set1_epi32(r.size[a] * r.stride[a]);
  step = _mm512_mask_sub_epi32(_mm512_maskz_mov_epi32(pos, stride), neg, zero, stride);
  wstep = _mm512_mask_add_epi32(_mm512_mask_sub_epi32(step, pos, step, span), neg, step, span);
}

inline void Setup(const RayPackets& r, std::size_t p, Packet& k) {
  SetupAxis(r, 0, p, k.t0, k.dt0, k.left0, k.exit0, k.wrap0, k.step0, k.wstep0);
  SetupAxis(r, 1, p, k.t1, k.dt1, k.left1, k.exit1, k.wrap1, k.step1, k.wstep1);
  SetupAxis(r, 2, p, k.t2, k.dt2, k.left2, k.exit2, k.wrap2, k.step2, k.wstep2);
  k.cell = _mm512_set1_epi32(static_cast<int>(r.origin_local));
  k.exited = 0;
}

// Lists the packet's current cells that are new, then moves every active lane one cell.
inline __attribute__((always_inline)) void Step(Packet& k, WalkOutput& out) {
  const __m512i one = _mm512_set1_epi32(1);
  const __m512 inf = _mm512_set1_ps(__builtin_inff());
  const __m512i word = _mm512_srli_epi32(k.cell, 5);
  const __m512i words = _mm512_i32gather_epi32(word, out.touched, 4);
  const __m512i bit = _mm512_sllv_epi32(one, _mm512_and_si512(k.cell, _mm512_set1_epi32(31)));
  const __mmask16 fresh = _mm512_testn_epi32_mask(words, bit);
  const __m512i same = _mm512_maskz_conflict_epi32(fresh, k.cell);  // earlier fresh lanes with this cell
  const __mmask16 keep = _mm512_mask_testn_epi32_mask(fresh, same, same);
  // A register compress and a full store: Zen 4/5 run the memory form of vpcompressd slowly.
  std::uint32_t* list = out.listed + out.listed_count;
  _mm512_storeu_si512(list, _mm512_maskz_compress_epi32(keep, k.cell));
  const int kept = _mm_popcnt_u32(keep);
  // Their bits: one scatter of the updated words, unless two of them share a word (then the
  // scatter would keep one lane's bit only), which is rare past the first steps.
  const __m512i same_word = _mm512_maskz_conflict_epi32(keep, word);
  if (_mm512_mask_test_epi32_mask(keep, same_word, _mm512_set1_epi32(keep)) == 0) {
    _mm512_mask_i32scatter_epi32(out.touched, keep, word, _mm512_or_si512(words, bit), 4);
  } else {
    for (int i = 0; i < kept; ++i) out.touched[list[i] >> 5] |= 1u << (list[i] & 31);
  }
  out.listed_count += static_cast<std::size_t>(kept);

  const __m512 tmin = _mm512_min_ps(_mm512_min_ps(k.t0, k.t1), k.t2);
  const __mmask16 active = _mm512_cmp_ps_mask(tmin, inf, _CMP_LT_OQ);
  out.visited += static_cast<std::size_t>(_mm_popcnt_u32(active));
  const __mmask16 mx = _mm512_mask_cmp_ps_mask(active, k.t0, tmin, _CMP_EQ_OQ);
  const __mmask16 my = _mm512_mask_cmp_ps_mask(active & ~mx, k.t1, tmin, _CMP_EQ_OQ);
  const __mmask16 mz = active & ~mx & ~my;
  k.left0 = _mm512_mask_sub_epi32(k.left0, mx, k.left0, one);
  k.left1 = _mm512_mask_sub_epi32(k.left1, my, k.left1, one);
  k.left2 = _mm512_mask_sub_epi32(k.left2, mz, k.left2, one);
  const __m512i zero = _mm512_setzero_si512();
  k.t0 = _mm512_mask_mov_ps(_mm512_mask_add_ps(k.t0, mx, k.t0, k.dt0), _mm512_mask_cmpeq_epi32_mask(mx, k.left0, zero),
                            inf);
  k.t1 = _mm512_mask_mov_ps(_mm512_mask_add_ps(k.t1, my, k.t1, k.dt1), _mm512_mask_cmpeq_epi32_mask(my, k.left1, zero),
                            inf);
  k.t2 = _mm512_mask_mov_ps(_mm512_mask_add_ps(k.t2, mz, k.t2, k.dt2), _mm512_mask_cmpeq_epi32_mask(mz, k.left2, zero),
                            inf);
  __m512i d =
      _mm512_mask_mov_epi32(_mm512_mask_mov_epi32(_mm512_maskz_mov_epi32(mx, k.step0), my, k.step1), mz, k.step2);
  d = _mm512_mask_mov_epi32(d, _mm512_mask_cmpeq_epi32_mask(mx, k.left0, k.wrap0), k.wstep0);
  d = _mm512_mask_mov_epi32(d, _mm512_mask_cmpeq_epi32_mask(my, k.left1, k.wrap1), k.wstep1);
  d = _mm512_mask_mov_epi32(d, _mm512_mask_cmpeq_epi32_mask(mz, k.left2, k.wrap2), k.wstep2);
  const __mmask16 leaves = _mm512_mask_cmpeq_epi32_mask(mx, k.left0, k.exit0) |
                           _mm512_mask_cmpeq_epi32_mask(my, k.left1, k.exit1) |
                           _mm512_mask_cmpeq_epi32_mask(mz, k.left2, k.exit2);
  k.cell = _mm512_mask_add_epi32(k.cell, active & ~leaves, k.cell, d);
  k.t0 = _mm512_mask_mov_ps(k.t0, leaves, inf);
  k.t1 = _mm512_mask_mov_ps(k.t1, leaves, inf);
  k.t2 = _mm512_mask_mov_ps(k.t2, leaves, inf);
  k.exited = k.exited | leaves;
}

// The end cells of the lanes that stayed in the window: listed (if new) and, for hits, marked.
void Finish(const RayPackets& r, std::size_t p, const Packet& k, WalkOutput& out) {
  alignas(64) std::uint32_t cell[16];
  _mm512_store_si512(cell, k.cell);
  for (int i = 0; i < 16 && p + static_cast<std::size_t>(i) < r.count; ++i) {
    if ((k.exited >> i) & 1) continue;
    const std::uint32_t c = cell[i];
    const std::uint32_t bit = 1u << (c & 31);
    std::uint32_t& w = out.touched[c >> 5];
    out.listed[out.listed_count] = c;
    out.listed_count += (w & bit) == 0 ? 1 : 0;
    w |= bit;
    if (r.hit[p + static_cast<std::size_t>(i)] != 0) out.hit[c >> 5] |= bit;
    ++out.visited;
  }
}

}  // namespace

extern const bool kAvx512RayWalkBuilt = true;

void WalkRayPacketsAvx512(const RayPackets& r, WalkOutput& out) {
  for (std::size_t p = 0; p < r.count; p += 32) {
    const bool two = p + 16 < r.count;
    Packet a, b;
    Setup(r, p, a);
    const int steps_a = r.total[(p + 16 < r.count ? p + 16 : r.count) - 1];
    int steps_b = 0;
    if (two) {
      Setup(r, p + 16, b);
      steps_b = r.total[(p + 32 < r.count ? p + 32 : r.count) - 1];
    }
    // Sorted: steps_a <= steps_b.
    int s = 0;
    if (two) {
      for (; s < steps_a; ++s) {
        Step(a, out);
        Step(b, out);
      }
      for (; s < steps_b; ++s) Step(b, out);
    } else {
      for (; s < steps_a; ++s) Step(a, out);
    }
    Finish(r, p, a, out);
    if (two) Finish(r, p + 16, b, out);
  }
}

}  // namespace dynfly::map::detail

#else

namespace dynfly::map::detail {
extern const bool kAvx512RayWalkBuilt = false;
void WalkRayPacketsAvx512(const RayPackets&, WalkOutput&) {}
}  // namespace dynfly::map::detail

#endif

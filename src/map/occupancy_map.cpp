#include "dynfly/map/occupancy_map.hpp"

#include "dynfly/core/fast_math.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <tuple>

#include "dynfly/core/time.hpp"
#include "ray_walk.hpp"

namespace dynfly::map {
namespace {

float Logit(double p) { return static_cast<float>(std::log(p / (1.0 - p))); }

int Mod(int a, int n) {
  const int r = a % n;
  return r < 0 ? r + n : r;
}

struct Box {
  Eigen::Vector3i lo;  // inclusive
  Eigen::Vector3i hi;  // exclusive
  bool Empty() const { return (hi.array() <= lo.array()).any(); }
};

// Calls f(start, x, y, z, len) for each run of consecutive slots that box b (global cells,
// within the window of first cell wmin and size n) covers along z: the run's first slot, the
// global cell of its first slot and its length; per (x, y) column one run, or two where the
// ring buffer wraps. tab: the window's per-axis offset tables (x, then y, then z).
template <class F>
void ForEachZRun(const Box& b, const Eigen::Vector3i& wmin, const Eigen::Vector3i& n, const std::uint32_t* tab, F&& f) {
  if (b.Empty()) return;
  const std::uint32_t* tab_x = tab;
  const std::uint32_t* tab_y = tab + n.x();
  const std::uint32_t* tab_z = tab_y + n.y();
  const int len = b.hi.z() - b.lo.z();
  const int lz0 = static_cast<int>(tab_z[b.lo.z() - wmin.z()]);
  const int first = std::min(len, n.z() - lz0);  // slots before the wrap
  for (int x = b.lo.x(); x < b.hi.x(); ++x) {
    for (int y = b.lo.y(); y < b.hi.y(); ++y) {
      const std::size_t base = tab_x[x - wmin.x()] + tab_y[y - wmin.y()];
      f(base + static_cast<std::size_t>(lz0), x, y, b.lo.z(), first);
      if (first < len) f(base, x, y, b.lo.z() + first, len - first);
    }
  }
}

// Calls f(cell) for each cell of box b (as ForEachZRun) whose byte in `solid` is set, in x, y,
// then z order; empty stretches of a run are skipped eight cells at a time.
template <class F>
void ForEachSolid(const Box& b, const Eigen::Vector3i& wmin, const Eigen::Vector3i& n, const std::uint32_t* tab,
                  const std::uint8_t* solid, F&& f) {
  ForEachZRun(b, wmin, n, tab, [&](std::size_t start, int x, int y, int z, int len) {
    const std::uint8_t* occ = solid + start;
    for (int i = 0; i < len; ++i) {
      if (i + 8 <= len) {
        std::uint64_t word;
        std::memcpy(&word, occ + i, 8);
        if (word == 0) {
          i += 7;
          continue;
        }
      }
      if (occ[i] != 0) f(Eigen::Vector3i(x, y, z + i));
    }
  });
}

// Box a minus box b as at most six disjoint boxes: the parts of a outside its intersection with
// b, along each axis in turn (for a shifted window, or a box less a box inside it).
std::vector<Box> Difference(const Box& a, const Box& b) {
  Box keep{a.lo.cwiseMax(b.lo), a.hi.cwiseMin(b.hi)};
  if (keep.Empty()) return {a};
  std::vector<Box> out;
  Box rest = a;
  for (int axis = 0; axis < 3; ++axis) {
    // The parts of `rest` outside keep along this axis (one side when a window is shifted).
    if (rest.lo[axis] < keep.lo[axis]) {
      Box s = rest;
      s.hi[axis] = keep.lo[axis];
      out.push_back(s);
    }
    if (rest.hi[axis] > keep.hi[axis]) {
      Box s = rest;
      s.lo[axis] = keep.hi[axis];
      out.push_back(s);
    }
    rest.lo[axis] = keep.lo[axis];
    rest.hi[axis] = keep.hi[axis];
  }
  return out;
}

// Insertion sort for the tiny arrays of the sweep (std::sort trips GCC 12's -Warray-bounds
// on fixed arrays of fewer than 16 elements).
template <class T, class Less>
void SmallSort(T* v, int n, Less less) {
  for (int i = 1; i < n; ++i) {
    const T x = v[i];
    int j = i;
    for (; j > 0 && less(x, v[j - 1]); --j) v[j] = v[j - 1];
    v[j] = x;
  }
}

// Roots of a + b s + c s^2 = 0 (0, 1 or 2 of them) appended to out.
void Roots(double a, double b, double c, double* out, int& n) {
  if (std::abs(c) < 1e-12) {
    if (std::abs(b) > 1e-15) out[n++] = -a / b;
    return;
  }
  const double disc = b * b - 4.0 * a * c;
  if (disc < 0.0) return;
  const double q = -0.5 * (b + std::copysign(std::sqrt(disc), b));
  if (q != 0.0) {
    out[n++] = q / c;
    out[n++] = a / q;
  } else {
    out[n++] = 0.0;
  }
}

// Grows v to at least n elements; never shrinks it, so that later batches do not pay for
// value-initializing it again.
template <class T>
void GrowTo(std::vector<T>& v, std::size_t n) {
  if (v.size() < n) v.resize(n);
}

}  // namespace

namespace detail {
bool HaveAvx512RayWalk() {
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
  __builtin_cpu_init();  // the map may be built by a static initializer, before libgcc's own
  return kAvx512RayWalkBuilt && __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512cd");
#else
  return false;
#endif
}
}  // namespace detail

OccupancyMap::Intervals OccupancyMap::Band(double a, double b, double c, double lo, double hi, double H) {
  if (c == 0.0) {
    // Linear: one interval, directly.
    Intervals out;
    double s0 = 0.0;
    double s1 = H;
    if (b == 0.0) {
      if (a < lo || a > hi) return out;
    } else {
      s0 = (lo - a) / b;
      s1 = (hi - a) / b;
      if (s0 > s1) std::swap(s0, s1);
      s0 = std::max(s0, 0.0);
      s1 = std::min(s1, H);
      if (s0 > s1) return out;
    }
    out.lo[0] = s0;
    out.hi[0] = s1;
    out.count = 1;
    return out;
  }
  // Split [0, H] at the times the quadratic crosses lo or hi; keep the pieces inside the band.
  double cut[6];
  int n = 0;
  Roots(a - lo, b, c, cut, n);
  Roots(a - hi, b, c, cut, n);
  double pts[8];
  int m = 0;
  pts[m++] = 0.0;
  for (int i = 0; i < n; ++i) {
    if (cut[i] > 0.0 && cut[i] < H) pts[m++] = cut[i];
  }
  pts[m++] = H;
  SmallSort(pts, m, [](double x, double y) { return x < y; });
  Intervals out;
  const auto f = [&](double s) { return a + b * s + c * s * s; };
  for (int i = 0; i + 1 < m; ++i) {
    const double mid = 0.5 * (pts[i] + pts[i + 1]);
    const double v = f(mid);
    const bool inside = v >= lo && v <= hi;
    if (!inside && !(pts[i] == pts[i + 1] && f(pts[i]) >= lo && f(pts[i]) <= hi)) continue;
    if (out.count > 0 && out.hi[out.count - 1] >= pts[i]) {
      out.hi[out.count - 1] = pts[i + 1];
    } else if (out.count < 3) {
      out.lo[out.count] = pts[i];
      out.hi[out.count] = pts[i + 1];
      ++out.count;
    }
  }
  // A band touched only at an instant (H = 0, or a tangent at an end).
  if (out.count == 0) {
    for (int i = 0; i < m; ++i) {
      const double v = f(pts[i]);
      if (v >= lo && v <= hi) {
        out.lo[0] = out.hi[0] = pts[i];
        out.count = 1;
        break;
      }
    }
  }
  return out;
}

OccupancyMap::Range OccupancyMap::AxisRange(double a, double b, double c, double s0, double s1) {
  const auto f = [&](double s) { return a + b * s + c * s * s; };
  Range r{std::min(f(s0), f(s1)), std::max(f(s0), f(s1))};
  if (std::abs(c) > 1e-12) {
    const double sv = -b / (2.0 * c);
    if (sv > s0 && sv < s1) {
      r.lo = std::min(r.lo, f(sv));
      r.hi = std::max(r.hi, f(sv));
    }
  }
  return r;
}

Status MapOptions::Validate() const {
  Status s = check::First(
      {check::InRange("resolution_m", resolution_m, 0.005, 10.0),
       check::Positive("slide_threshold_m", slide_threshold_m), check::InRange("p_hit", p_hit, 0.5001, 0.9999),
       check::InRange("p_miss", p_miss, 0.0001, 0.4999), check::InRange("p_free", p_free, 0.0001, 0.4999),
       check::InRange("p_occ", p_occ, 0.5001, 0.9999), check::InRange("ray_range_m", ray_range_m, 0.001, 1e4),
       check::InRange("p_min", p_min, 0.0001, 0.5), check::InRange("p_max", p_max, 0.5, 0.9999),
       check::InRange("far_hit_range_m", far_hit_range_m, 0.0, 1e4),
       check::NonNegative("inflation_radius_m", inflation_radius_m),
       check::NonNegative("speed_inflation_s", speed_inflation_s), check::NonNegative("horizon_s", horizon_s),
       check::NonNegative("unseen_trail_s", unseen_trail_s), check::NonNegative("unseen_after_s", unseen_after_s),
       check::Finite("window_size_m", window_size_m), check::Finite("extrude_min_z_m", extrude_min_z_m)});
  if (!s.ok()) return s;
  if (!(window_size_m.array() >= 2.0 * resolution_m).all()) {
    return Status::Invalid("window_size_m must be at least 2 cells per axis, got " + FormatFieldValue(window_size_m));
  }
  const Eigen::Vector3d n = (window_size_m / resolution_m).array().ceil();
  if (n.prod() > 2e8) return Status::Invalid("window_size_m / resolution_m gives more than 2e8 cells: " + FormatFieldValue(n.prod()));
  if (p_min > p_free || p_max < p_occ) {
    return Status::Invalid("p_min must be <= p_free and p_max >= p_occ, got p_min " + FormatFieldValue(p_min) + ", p_free " +
                           FormatFieldValue(p_free) + ", p_occ " + FormatFieldValue(p_occ) + ", p_max " + FormatFieldValue(p_max));
  }
  if (slide_threshold_m > 0.25 * window_size_m.minCoeff()) {
    return Status::Invalid("slide_threshold_m must be at most a quarter of the smallest window side (" +
                           FormatFieldValue(0.25 * window_size_m.minCoeff()) + " m), got " + FormatFieldValue(slide_threshold_m));
  }
  // 16-bit inflation counters hold the count of a ball of up to 20 cells radius (33,401 cells).
  if (inflation_radius_m / resolution_m > 20) {
    return Status::Invalid("inflation_radius_m must be at most 20 cells (" + FormatFieldValue(20 * resolution_m) + " m), got " +
                           FormatFieldValue(inflation_radius_m));
  }
  return Status::Ok();
}

OccupancyMap::OccupancyMap(const MapOptions& options) : options_(options) {
  options_.Validate().ThrowIfError("map");
  n_ = (options_.window_size_m / options_.resolution_m).array().ceil().cast<int>();
  // Even sizes keep the robot's cell at the center index N/2.
  n_ += n_.unaryExpr([](int v) { return v % 2; });
  SetWindowMin(-n_ / 2);
  const std::size_t cells = static_cast<std::size_t>(n_.x()) * n_.y() * n_.z();
  log_odds_.assign(cells, 0.0F);
  solid_.assign(cells, 0);
  inflation_.assign(cells, 0);
  dynamic_.assign(cells, 0);
  touched_bits_.assign((cells + 31) / 32, 0);
  hit_bits_.assign((cells + 31) / 32, 0);
  simd_walk_ = options_.simd_ray_walk && detail::HaveAvx512RayWalk();
  end_bits_.assign((cells + 63) / 64, 0);
  end_cut_bits_.assign((cells + 63) / 64, 0);
  inv_res_ = 1.0 / options_.resolution_m;
  l_hit_ = Logit(options_.p_hit);
  l_miss_ = Logit(options_.p_miss);
  l_free_ = Logit(options_.p_free);
  l_occ_ = Logit(options_.p_occ);
  l_min_ = Logit(options_.p_min);
  l_max_ = Logit(options_.p_max);
  // Every cell whose center is within the radius of the occupied cell's center.
  const double rc = options_.inflation_radius_m / options_.resolution_m + 1e-9;
  const int r = static_cast<int>(std::floor(rc));
  for (int x = -r; x <= r; ++x)
    for (int y = -r; y <= r; ++y)
      for (int z = -r; z <= r; ++z)
        if (x * x + y * y + z * z <= rc * rc) kernel_.emplace_back(x, y, z);
  // kernel_ lists z fastest, so each (x, y) column of it is one run of consecutive z.
  for (const Eigen::Vector3i& k : kernel_) {
    if (!kernel_runs_.empty() && kernel_runs_.back().dx == k.x() && kernel_runs_.back().dy == k.y()) {
      ++kernel_runs_.back().len;
    } else {
      kernel_runs_.push_back({k.x(), k.y(), k.z(), 1});
    }
  }
}

void OccupancyMap::SetWindowMin(const Cell& c) {
  window_min_ = c;
  for (int a = 0; a < 3; ++a) window_min_local_[a] = Mod(c[a], n_[a]);
  base_W_ = c.cast<double>() * options_.resolution_m;
  // The lowest global z whose cell center is at least extrude_min_z_m high, window-relative
  // (beyond the window when extrusion is off).
  if (options_.extrude_below_occupied) {
    const double g = std::clamp(std::ceil(options_.extrude_min_z_m / options_.resolution_m - 0.5), -1e9, 1e9);
    extrude_floor_u_ = static_cast<int>(std::clamp(g - c.z(), -1.0, static_cast<double>(n_.z())));
  } else {
    extrude_floor_u_ = n_.z();
  }
  // Local index as a sum of per-axis offsets of the window-relative coordinate u = g - wmin,
  // so that the hot paths (ray walk, point query) need no modulo.
  axis_table_.resize(static_cast<std::size_t>(n_.x() + n_.y() + n_.z()));
  const std::uint32_t stride[3] = {static_cast<std::uint32_t>(n_.y() * n_.z()), static_cast<std::uint32_t>(n_.z()), 1u};
  std::uint32_t* tab = axis_table_.data();
  for (int a = 0; a < 3; ++a) {
    for (int u = 0; u < n_[a]; ++u) tab[u] = static_cast<std::uint32_t>(Mod(u + window_min_local_[a], n_[a])) * stride[a];
    tab += n_[a];
  }
}

std::size_t OccupancyMap::MemoryBytes() const {
  return log_odds_.capacity() * sizeof(float) + solid_.capacity() + changed_.capacity() * sizeof(std::uint32_t) +
         inflation_.capacity() * sizeof(std::uint16_t) + dynamic_.capacity() +
         (touched_bits_.capacity() + hit_bits_.capacity()) * sizeof(std::uint32_t) +
         (end_bits_.capacity() + end_cut_bits_.capacity()) * sizeof(std::uint64_t) +
         (misses_.capacity() + ends_.capacity() + far_hits_.capacity()) * sizeof(std::uint32_t) +
         marked_.capacity() * sizeof(Run) +
         (ray_end_[0].capacity() + ray_end_[1].capacity() + ray_end_[2].capacity() + sorted_end_[0].capacity() +
          sorted_end_[1].capacity() + sorted_end_[2].capacity()) *
             sizeof(float) +
         (ray_total_.capacity() + sorted_total_.capacity()) * sizeof(std::int32_t) + ray_hit_.capacity() +
         sorted_hit_.capacity() + sort_count_.capacity() * sizeof(std::size_t);
}

OccupancyMap::Cell OccupancyMap::CellOf(const Eigen::Vector3d& p_W) const {
  // Non-finite or huge coordinates map to a cell far outside any window (never UB in the cast).
  // Huge or infinite coordinates clamp to +-1e9 cells (outside any window, on their side, so
  // a box bound stays a bound); NaN maps to a cell far below any window.
  const auto axis = [this](double v) {
    const double c = v * inv_res_;
    if (std::isnan(c)) return std::numeric_limits<int>::min() / 2;
    return FloorToInt(std::clamp(c, -1e9, 1e9));
  };
  return {axis(p_W.x()), axis(p_W.y()), axis(p_W.z())};
}

Eigen::Vector3d OccupancyMap::CellCenter(const Cell& c) const { return (c.cast<double>().array() + 0.5) * options_.resolution_m; }

bool OccupancyMap::InWindow(const Cell& c) const {
  return (c.array() >= window_min_.array()).all() && (c.array() < (window_min_ + n_).array()).all();
}

std::size_t OccupancyMap::Local(const Cell& c) const {
  // c is in the window: c - window_min in [0, N), so one conditional subtraction wraps it.
  int l[3];
  for (int a = 0; a < 3; ++a) {
    l[a] = c[a] - window_min_[a] + window_min_local_[a];
    if (l[a] >= n_[a]) l[a] -= n_[a];
  }
  return (static_cast<std::size_t>(l[0]) * n_.y() + l[1]) * n_.z() + l[2];
}

CellState OccupancyMap::StaticState(const Cell& c) const {
  if (!InWindow(c)) return CellState::kUnknown;
  const std::size_t li = Local(c);
  if ((solid_[li] & kOccupiedBit) != 0) return CellState::kOccupied;
  return log_odds_[li] <= l_free_ ? CellState::kFree : CellState::kUnknown;
}

double OccupancyMap::StaticProbability(const Cell& c) const {
  if (!InWindow(c)) return 0.5;
  return 1.0 / (1.0 + std::exp(-static_cast<double>(log_odds_[Local(c)])));
}

bool OccupancyMap::StaticOccupied(const Cell& c, UnknownIs unknown) const {
  const CellState s = StaticState(c);
  return s == CellState::kOccupied || (s == CellState::kUnknown && unknown == UnknownIs::kOccupied);
}

int OccupancyMap::InflationCount(const Cell& c) const { return InWindow(c) ? inflation_[Local(c)] : 0; }

bool OccupancyMap::StaticInflated(const Cell& c, UnknownIs unknown) const {
  if (!InWindow(c)) return unknown == UnknownIs::kOccupied;
  if (inflation_[Local(c)] > 0) return true;
  return unknown == UnknownIs::kOccupied && StaticState(c) == CellState::kUnknown;
}

bool OccupancyMap::StaticExtruded(const Cell& c) const { return InWindow(c) && (solid_[Local(c)] & kExtrudedBit) != 0; }

bool OccupancyMap::DynamicOccupied(const Cell& c) const { return InWindow(c) && dynamic_[Local(c)] != 0; }

bool OccupancyMap::Blocked(const Cell& c, UnknownIs unknown) const {
  if (!InWindow(c)) return unknown == UnknownIs::kOccupied;
  const std::size_t li = Local(c);
  if (inflation_[li] > 0 || dynamic_[li] != 0) return true;
  return unknown == UnknownIs::kOccupied && (solid_[li] & kOccupiedBit) == 0 && log_odds_[li] > l_free_;
}

bool OccupancyMap::Blocked(const Eigen::Vector3d& p_W, UnknownIs unknown) const {
  // Window-relative cell coordinates; a NaN fails every comparison and counts as outside.
  const double ux = (p_W.x() - base_W_.x()) * inv_res_;
  const double uy = (p_W.y() - base_W_.y()) * inv_res_;
  const double uz = (p_W.z() - base_W_.z()) * inv_res_;
  if (!(ux >= 0.0 && ux < n_.x() && uy >= 0.0 && uy < n_.y() && uz >= 0.0 && uz < n_.z())) {
    return unknown == UnknownIs::kOccupied;
  }
  const std::uint32_t* tab = axis_table_.data();
  const std::size_t li = tab[static_cast<int>(ux)] + tab[n_.x() + static_cast<int>(uy)] + tab[n_.x() + n_.y() + static_cast<int>(uz)];
  if (inflation_[li] > 0 || dynamic_[li] != 0) return true;
  return unknown == UnknownIs::kOccupied && (solid_[li] & kOccupiedBit) == 0 && log_odds_[li] > l_free_;
}

Status OccupancyMap::SetRobotPosition(const Eigen::Vector3d& p_W) {
  if (!p_W.allFinite()) return Status::Invalid("map: robot position is not finite");
  if (p_W.norm() > 1e6) return Status::Invalid("map: robot position " + FormatFieldValue(p_W) + " is beyond 1e6 m");
  const Cell robot = CellOf(p_W);
  const Cell new_min = robot - n_ / 2;
  if (!placed_) {
    SetWindowMin(new_min);
    placed_ = true;
    return Status::Ok();
  }
  const Eigen::Vector3d center = CellCenter(window_min_ + n_ / 2);
  if ((p_W - center).norm() > options_.slide_threshold_m && new_min != window_min_) Slide(new_min);
  return Status::Ok();
}

void OccupancyMap::RefreshColumn(int ux, int uy, int uz) {
  const std::uint32_t* tab_x = axis_table_.data();
  const std::uint32_t* tab_y = tab_x + n_.x();
  const std::uint32_t* tab_z = tab_y + n_.y();
  const std::size_t col = tab_x[ux] + tab_y[uy];
  bool above = uz + 1 < n_.z() && solid_[col + tab_z[uz + 1]] != 0;
  for (int z = uz; z >= 0; --z) {
    const std::size_t li = col + tab_z[z];
    const float lo = log_odds_[li];
    std::uint8_t b = 0;
    if (lo >= l_occ_) {
      b = kOccupiedBit;
    } else if (above && lo > l_free_ && z >= extrude_floor_u_) {  // unknown
      b = kExtrudedBit;
    }
    const std::uint8_t old = solid_[li];
    if (b == old) return;  // the cells below see the same cell above as before
    solid_[li] = b;
    if ((b != 0) != (old != 0)) {
      const std::uint16_t delta = b != 0 ? 1 : static_cast<std::uint16_t>(0xFFFF);  // +1 or -1 modulo 2^16
      AddKernel(window_min_ + Cell(ux, uy, z), delta, Eigen::Vector3i::Zero(), n_);
    }
    above = b != 0;
  }
}

void OccupancyMap::AddKernel(const Cell& c, std::uint16_t delta, const Eigen::Vector3i& lo, const Eigen::Vector3i& hi) {
  const Eigen::Vector3i u = c - window_min_;
  const int nx = n_.x();
  const int ny = n_.y();
  const int nz = n_.z();
  const std::uint32_t* tab_x = axis_table_.data();
  const std::uint32_t* tab_y = tab_x + nx;
  const std::uint32_t* tab_z = tab_y + ny;
  std::uint16_t* inflation = inflation_.data();
  // Run by run along z: a run's cells are consecutive in memory up to the ring buffer's wrap.
  for (const KernelRun& k : kernel_runs_) {
    const int ux = u.x() + k.dx;
    const int uy = u.y() + k.dy;
    if (ux < lo.x() || ux >= hi.x() || uy < lo.y() || uy >= hi.y()) continue;  // outside the box
    const int z0 = std::max(u.z() + k.z0, lo.z());
    const int z1 = std::min(u.z() + k.z0 + k.len, hi.z());  // exclusive
    if (z0 >= z1) continue;
    std::uint16_t* col = inflation + tab_x[ux] + tab_y[uy];
    const int lz0 = static_cast<int>(tab_z[z0]);
    const int first = std::min(z1 - z0, nz - lz0);  // cells before the wrap
    for (int i = 0; i < first; ++i) col[lz0 + i] = static_cast<std::uint16_t>(col[lz0 + i] + delta);
    for (int i = 0; i < z1 - z0 - first; ++i) col[i] = static_cast<std::uint16_t>(col[i] + delta);
  }
}

void OccupancyMap::Slide(const Cell& new_min) {
  ++stats_.slides;
  const Box old_w{window_min_, window_min_ + n_};
  const Box new_w{new_min, new_min + n_};
  const Box keep{old_w.lo.cwiseMax(new_w.lo), old_w.hi.cwiseMin(new_w.hi)};
  if (keep.Empty()) {
    std::fill(log_odds_.begin(), log_odds_.end(), 0.0F);
    std::fill(solid_.begin(), solid_.end(), 0);
    std::fill(inflation_.begin(), inflation_.end(), 0);
    std::fill(dynamic_.begin(), dynamic_.end(), 0);
    marked_.clear();
    SetWindowMin(new_min);
    return;
  }
  // The solid cells of box b (within the current window): f(cell).
  const auto for_each_solid = [&](const Box& b, auto&& f) {
    ForEachSolid(b, window_min_, n_, axis_table_.data(), solid_.data(), f);
  };
  // Window-relative bounds of a box of the current window, for AddKernel.
  const auto rel = [&](const Box& b) { return std::make_pair(b.lo - window_min_, b.hi - window_min_); };
  const std::vector<Box> leaving = Difference(old_w, new_w);
  // A: solid cells that leave stop inflating the cells that stay.
  const auto [keep_lo, keep_hi] = rel(keep);
  for (const Box& b : leaving) {
    for_each_solid(b, [&](const Cell& c) { AddKernel(c, static_cast<std::uint16_t>(0xFFFF), keep_lo, keep_hi); });
  }
  // B: their slots become the entering cells: unknown, uninflated, not dynamic.
  for (const Box& b : leaving) {
    ForEachZRun(b, window_min_, n_, axis_table_.data(), [&](std::size_t start, int, int, int, int len) {
      std::fill_n(log_odds_.begin() + static_cast<std::ptrdiff_t>(start), len, 0.0F);
      std::fill_n(solid_.begin() + static_cast<std::ptrdiff_t>(start), len, 0);
      std::fill_n(inflation_.begin() + static_cast<std::ptrdiff_t>(start), len, 0);
      std::fill_n(dynamic_.begin() + static_cast<std::ptrdiff_t>(start), len, 0);
    });
  }
  SetWindowMin(new_min);
  // C: solid cells that stay inflate the entering cells near them. They lie within r cells
  // (per axis) of the entering cells: outside keep less r on each side the window moved to,
  // which Difference cuts into disjoint boxes, so each is visited once; each entering box
  // takes its part of the kernel.
  const int r = kernel_.empty() ? 0 : kernel_.back().x();
  Box inner = keep;
  for (int a = 0; a < 3; ++a) {
    if (new_w.hi[a] > old_w.hi[a]) inner.hi[a] -= r;
    if (new_w.lo[a] < old_w.lo[a]) inner.lo[a] += r;
  }
  std::vector<std::pair<Eigen::Vector3i, Eigen::Vector3i>> entering;
  for (const Box& e : Difference(new_w, old_w)) entering.push_back(rel(e));
  for (const Box& band : Difference(keep, inner)) {
    for_each_solid(band, [&](const Cell& c) {
      for (const auto& [lo, hi] : entering) AddKernel(c, 1, lo, hi);
    });
  }
  // D: moved down, the columns' extrusion changes at two places: the new top cell has no cell
  // above it any more, and the entering bottom cells have the old bottom cell above them.
  // (Moved up, the cells above the old top are unknown and not solid, and a cell's solidity
  // depends only on the cells above it.)
  const int dz = old_w.lo.z() - new_w.lo.z();
  if (dz > 0 && options_.extrude_below_occupied) {
    for (int x = 0; x < n_.x(); ++x) {
      for (int y = 0; y < n_.y(); ++y) {
        RefreshColumn(x, y, n_.z() - 1);
        RefreshColumn(x, y, dz - 1);
      }
    }
  }
}

Status OccupancyMap::InsertStaticPoints(const Eigen::Vector3d& origin_W, const std::vector<Eigen::Vector3f>& points_W) {
  const SteadyTimer timer;
  if (!placed_) return Status::Invalid("map: SetRobotPosition must come before the first update");
  if (!origin_W.allFinite()) return Status::Invalid("map: sensor origin is not finite");
  const Cell g0 = CellOf(origin_W);
  if (!InWindow(g0)) return Status::Invalid("map: sensor origin " + FormatFieldValue(origin_W) + " is outside the window");
  for (std::size_t i = 0; i < points_W.size(); ++i) {
    if (!points_W[i].allFinite()) return Status::Invalid("map: point " + std::to_string(i) + " is not finite");
  }
  stats_.rays = points_W.size();
  const double inv_res = 1.0 / options_.resolution_m;
  const double range = options_.ray_range_m;
  // The walk runs in cell units relative to the window's first cell (computed in double), so
  // its precision does not depend on how far the window is from the world origin.
  const Eigen::Vector3d& base_W = base_W_;
  const auto to_cells = [&](const Eigen::Vector3d& p_W, float u[3]) {
    for (int a = 0; a < 3; ++a) u[a] = static_cast<float>((p_W[a] - base_W[a]) * inv_res);
  };
  float o[3];
  to_cells(origin_W, o);
  const int nx = n_.x();
  const int ny = n_.y();
  const int nz = n_.z();
  // A step is an increment, a bound check and three L1-resident table loads (SetWindowMin).
  const std::uint32_t* tab[3] = {axis_table_.data(), axis_table_.data() + nx, axis_table_.data() + nx + ny};
  // The local index of window-relative cell c, if it lies in the window.
  const auto local_in_window = [&](const int c[3], std::uint32_t& li) {
    if (static_cast<unsigned>(c[0]) >= static_cast<unsigned>(nx) ||
        static_cast<unsigned>(c[1]) >= static_cast<unsigned>(ny) ||
        static_cast<unsigned>(c[2]) >= static_cast<unsigned>(nz)) {
      return false;
    }
    li = tab[0][c[0]] + tab[1][c[1]] + tab[2][c[2]];
    return true;
  };
  const int u0[3] = {FloorToInt(o[0]), FloorToInt(o[1]), FloorToInt(o[2])};  // the origin's cell, window-relative
  std::uint32_t li0 = 0;
  if (!local_in_window(u0, li0)) {
    return Status::Invalid("map: sensor origin " + FormatFieldValue(origin_W) + " is outside the window");
  }
  // 1. Every point to a ray: its end in window-relative cell units, cut to the range; with
  // dedupe_end_cells only the first ray of each end cell.
  // The per-ray arrays only grow (a resize value-initializes); they are written by index.
  const std::size_t n_points = points_W.size();
  for (auto& v : ray_end_) GrowTo(v, n_points);
  GrowTo(ray_hit_, n_points);
  GrowTo(ray_total_, n_points);
  float* end_x = ray_end_[0].data();
  float* end_y = ray_end_[1].data();
  float* end_z = ray_end_[2].data();
  std::uint8_t* ray_hit = ray_hit_.data();
  std::int32_t* ray_total = ray_total_.data();
  std::size_t n_rays = 0;
  std::size_t steps_bound = 0;
  int max_total = 0;
  const double far_range = options_.far_hit_range_m;
  far_hits_.clear();
  for (const Eigen::Vector3f& pf : points_W) {
    const Eigen::Vector3d ray = pf.cast<double>() - origin_W;
    const double len = ray.norm();
    const bool hit = len <= range;
    if (!hit && len <= far_range) {
      // Beyond the ray range but within far_hit_range_m: the point's own cell is a hit as well
      // (repeats are dropped when applied); its ray is cut at the range as any other.
      float fu[3];
      to_cells(pf.cast<double>(), fu);
      const int fc[3] = {FloorToInt(fu[0]), FloorToInt(fu[1]), FloorToInt(fu[2])};
      std::uint32_t lf = 0;
      if (local_in_window(fc, lf)) far_hits_.push_back(lf);
    }
    const Eigen::Vector3d e_W = hit ? Eigen::Vector3d(pf.cast<double>()) : Eigen::Vector3d(origin_W + ray * (range / len));
    float ex[3];
    to_cells(e_W, ex);
    const int ec[3] = {FloorToInt(ex[0]), FloorToInt(ex[1]), FloorToInt(ex[2])};
    if (options_.dedupe_end_cells) {
      // One ray per end cell and batch: the others would cross nearly the same cells to the
      // same hit (ROG-Map filters its input the same way).
      std::uint32_t le = 0;
      if (local_in_window(ec, le)) {
        // Hit rays and cut rays are deduplicated apart, so that a cut ray never hides a hit.
        std::uint64_t& w = (hit ? end_bits_ : end_cut_bits_)[le >> 6];
        const std::uint64_t bit = std::uint64_t{1} << (le & 63);
        if ((w & bit) != 0) continue;
        w |= bit;
        ends_.push_back(le);
      }
    }
    const int total = std::abs(ec[0] - u0[0]) + std::abs(ec[1] - u0[1]) + std::abs(ec[2] - u0[2]);
    end_x[n_rays] = ex[0];
    end_y[n_rays] = ex[1];
    end_z[n_rays] = ex[2];
    ray_hit[n_rays] = hit ? 1 : 0;
    ray_total[n_rays] = total;
    ++n_rays;
    steps_bound += static_cast<std::size_t>(total) + 1;
    max_total = std::max(max_total, total);
  }
  for (std::uint32_t le : ends_) end_bits_[le >> 6] = end_cut_bits_[le >> 6] = 0;
  ends_.clear();
  // misses_ lists every touched cell once; it only grows (a resize value-initializes).
  const std::size_t list_bound = std::min(steps_bound + far_hits_.size(), log_odds_.size()) + 32;
  if (misses_.size() < list_bound) misses_.resize(list_bound);
  // 2. The walks.
  detail::WalkOutput out{touched_bits_.data(), hit_bits_.data(), misses_.data(), 0, 0};
  if (simd_walk_ && n_rays > 0) {
    // Sorted by length (a counting sort) into packets of 16, padded with rays that stay at the origin.
    sort_count_.assign(static_cast<std::size_t>(max_total) + 2, 0);
    for (std::size_t r = 0; r < n_rays; ++r) ++sort_count_[static_cast<std::size_t>(ray_total[r]) + 1];
    for (std::size_t i = 1; i < sort_count_.size(); ++i) sort_count_[i] += sort_count_[i - 1];
    const std::size_t padded = (n_rays + 15) / 16 * 16;
    for (auto& v : sorted_end_) GrowTo(v, padded);
    GrowTo(sorted_total_, padded);
    GrowTo(sorted_hit_, padded);
    std::size_t* at = sort_count_.data();
    float* sx = sorted_end_[0].data();
    float* sy = sorted_end_[1].data();
    float* sz = sorted_end_[2].data();
    std::int32_t* st = sorted_total_.data();
    std::uint8_t* sh = sorted_hit_.data();
    for (std::size_t r = 0; r < n_rays; ++r) {
      const std::size_t i = at[ray_total[r]]++;
      sx[i] = end_x[r];
      sy[i] = end_y[r];
      sz[i] = end_z[r];
      st[i] = ray_total[r];
      sh[i] = ray_hit[r];
    }
    for (std::size_t i = n_rays; i < padded; ++i) {  // rays that stay in the origin's cell
      sx[i] = o[0];
      sy[i] = o[1];
      sz[i] = o[2];
      st[i] = 0;
      sh[i] = 0;
    }
    detail::RayPackets packets{};
    for (int a = 0; a < 3; ++a) {
      packets.end[a] = sorted_end_[a].data();
      packets.origin[a] = o[a];
      packets.origin_cell[a] = u0[a];
      packets.size[a] = n_[a];
      packets.wrap[a] = n_[a] - window_min_local_[a];
    }
    packets.stride[0] = ny * nz;
    packets.stride[1] = nz;
    packets.stride[2] = 1;
    packets.total = sorted_total_.data();
    packets.hit = sorted_hit_.data();
    packets.count = n_rays;
    packets.origin_local = li0;
    detail::WalkRayPacketsAvx512(packets, out);
  } else {
    WalkScalar(o, u0, li0, n_rays, out);
  }
  // The far hits: a hit wins over the misses of the walks.
  stats_.far_hits = 0;
  for (const std::uint32_t lf : far_hits_) {
    std::uint32_t& w = out.touched[lf >> 5];
    const std::uint32_t bit = 1u << (lf & 31);
    if ((w & bit) == 0) out.listed[out.listed_count++] = lf;
    w |= bit;
    stats_.far_hits += (out.hit[lf >> 5] & bit) == 0 ? 1 : 0;
    out.hit[lf >> 5] |= bit;
  }
  const std::size_t n_listed = out.listed_count;
  stats_.cells_visited = out.visited;
  stats_.cells_touched = n_listed;
  // 3. Apply: every touched cell once, a hit winning over misses, and clear the bit sets.
  stats_.cells_changed = 0;
  std::uint32_t* touched = touched_bits_.data();
  std::uint32_t* hit_bits = hit_bits_.data();
  // A cell whose state changes is listed, and its column re-derived once all are applied.
  changed_.clear();
  const bool extrude = options_.extrude_below_occupied;
  const auto apply = [&](std::uint32_t li, bool is_hit) {
    // The occupied bit is log_odds_ >= l_occ_ (this step and the resets keep it so): only the log-odds are read.
    const float before = log_odds_[li];
    const float lo = std::clamp(before + (is_hit ? l_hit_ : l_miss_), l_min_, l_max_);
    log_odds_[li] = lo;
    const bool occ = lo >= l_occ_;
    if (occ != (before >= l_occ_)) {
      changed_.push_back(li);
      ++stats_.cells_changed;
    } else if (extrude && !occ && (lo <= l_free_) != (before <= l_free_)) {
      // Unknown to free changes the column only where the cell itself was extruded (mostly at
      // its first update); free to unknown may extrude the cell.
      if (lo > l_free_ || (solid_[li] & kExtrudedBit) != 0) changed_.push_back(li);
    }
  };
  const std::size_t words = touched_bits_.size();
  if (n_listed * 8 < words) {
    // Few cells: in the order listed.
    for (std::size_t k = 0; k < n_listed; ++k) {
      const std::uint32_t li = misses_[k];
      const std::uint32_t bit = 1u << (li & 31);
      const bool is_hit = (hit_bits[li >> 5] & bit) != 0;
      touched[li >> 5] &= ~bit;
      hit_bits[li >> 5] &= ~bit;
      apply(li, is_hit);
    }
  } else {
    // Many: in memory order, from the bit set, so that the scattered log-odds (9.6 MB for the
    // default window) are read in ascending addresses; a 360-degree LiDAR frame touches
    // cells all around, and their cache misses were most of its update.
    for (std::size_t w = 0; w < words; ++w) {
      std::uint32_t bits = touched[w];
      if (bits == 0) continue;
      const std::uint32_t hits = hit_bits[w];
      touched[w] = 0;
      hit_bits[w] = 0;
      while (bits != 0) {
        const int b = __builtin_ctz(bits);
        bits &= bits - 1;
        apply(static_cast<std::uint32_t>(w * 32 + static_cast<std::size_t>(b)), ((hits >> b) & 1u) != 0);
      }
    }
  }
  for (const std::uint32_t li : changed_) {
    const Eigen::Vector3i u = GlobalOfLocal(li) - window_min_;
    RefreshColumn(u.x(), u.y(), u.z());
  }
  stats_.static_update_ms = timer.ElapsedMs();
  return Status::Ok();
}

void OccupancyMap::WalkScalar(const float o[3], const int u0[3], std::uint32_t li0, std::size_t n_rays,
                              detail::WalkOutput& out) {
  const int nx = n_.x();
  const int ny = n_.y();
  const int nz = n_.z();
  const std::uint32_t* tab[3] = {axis_table_.data(), axis_table_.data() + nx, axis_table_.data() + nx + ny};
  const float inf = std::numeric_limits<float>::infinity();
  // Bit sets (300 kB each for 2.4 M cells) stay in the L2 cache, where a byte per cell would
  // not: the walk's scattered accesses are what an update costs.
  std::uint32_t* touched = out.touched;
  std::uint32_t* hit_bits = out.hit;
  std::uint32_t* listed = out.listed;  // sized for every step of the batch
  std::size_t n_listed = out.listed_count;
  std::size_t visited = out.visited;
  for (std::size_t r = 0; r < n_rays; ++r) {
    const float ex[3] = {ray_end_[0][r], ray_end_[1][r], ray_end_[2][r]};
    int left[3];
    int step[3];
    float tm[3];
    float td[3];
    for (int a = 0; a < 3; ++a) {
      const float d = ex[a] - o[a];
      const int delta = FloorToInt(ex[a]) - u0[a];
      step[a] = delta > 0 ? 1 : (delta < 0 ? -1 : 0);
      left[a] = delta > 0 ? delta : -delta;
      if (left[a] == 0) {
        tm[a] = inf;
        td[a] = 0.0F;
      } else {
        const float boundary = static_cast<float>(step[a] > 0 ? u0[a] + 1 : u0[a]);
        tm[a] = (boundary - o[a]) / d;
        td[a] = std::abs(1.0F / d);
      }
    }
    // Scalars, so that the compiler keeps the walk in registers.
    float tx = tm[0], ty = tm[1], tz = tm[2];
    const float dtx = td[0], dty = td[1], dtz = td[2];
    int lx = left[0], ly = left[1], lz = left[2];
    const int sx = step[0], sy = step[1], sz = step[2];
    unsigned ux = static_cast<unsigned>(u0[0]), uy = static_cast<unsigned>(u0[1]), uz = static_cast<unsigned>(u0[2]);
    const unsigned nxu = static_cast<unsigned>(nx), nyu = static_cast<unsigned>(ny), nzu = static_cast<unsigned>(nz);
    const int total = lx + ly + lz;
    std::uint32_t li = li0;
    bool inside = true;
    // Exactly |end - start|_1 steps, each along the axis of the nearest boundary among those
    // that have not reached their end (exhausted axes have t = inf), so the walk ends on the
    // end cell whatever the rounding.
    int k = 0;
    for (; k < total; ++k) {
      {
        std::uint32_t& w = touched[li >> 5];
        const std::uint32_t bit = 1u << (li & 31);
        listed[n_listed] = li;
        n_listed += (w & bit) == 0 ? 1 : 0;
        w |= bit;
      }
      if (tx <= ty && tx <= tz) {
        tx = --lx == 0 ? inf : tx + dtx;
        ux += static_cast<unsigned>(sx);
        if (ux >= nxu) {
          inside = false;  // a ray that leaves the window is cut there
          break;
        }
      } else if (ty <= tz) {
        ty = --ly == 0 ? inf : ty + dty;
        uy += static_cast<unsigned>(sy);
        if (uy >= nyu) {
          inside = false;
          break;
        }
      } else {
        tz = --lz == 0 ? inf : tz + dtz;
        uz += static_cast<unsigned>(sz);
        if (uz >= nzu) {
          inside = false;
          break;
        }
      }
      li = tab[0][ux] + tab[1][uy] + tab[2][uz];
    }
    visited += static_cast<std::size_t>(k) + 1;  // the cells listed, the end cell included
    if (!inside) continue;
    // The end cell: a hit (which wins over misses in this batch), or a miss for a cut ray.
    std::uint32_t& w = touched[li >> 5];
    const std::uint32_t bit = 1u << (li & 31);
    listed[n_listed] = li;
    n_listed += (w & bit) == 0 ? 1 : 0;
    w |= bit;
    if (ray_hit_[r] != 0) hit_bits[li >> 5] |= bit;
  }
  out.listed_count = n_listed;
  out.visited = visited;
}

OccupancyMap::Cell OccupancyMap::GlobalOfLocal(std::size_t li) const {
  // Inverse of Local(): li = (lx * ny + ly) * nz + lz, then unwrap each axis from window_min.
  const std::size_t nz = static_cast<std::size_t>(n_.z());
  const std::size_t ny = static_cast<std::size_t>(n_.y());
  const Eigen::Vector3i lc(static_cast<int>(li / (nz * ny)), static_cast<int>((li / nz) % ny), static_cast<int>(li % nz));
  Cell c;
  for (int a = 0; a < 3; ++a) c[a] = window_min_[a] + Mod(lc[a] - window_min_local_[a], n_[a]);
  return c;
}

void OccupancyMap::DynamicCells(std::vector<Cell>& out) const {
  out.clear();
  for (const Run& r : marked_) {
    for (std::size_t li = r.start; li < r.start + r.length; ++li) {
      if (dynamic_[li] != 0) out.push_back(GlobalOfLocal(li));
    }
  }
  std::sort(out.begin(), out.end(), [](const Cell& a, const Cell& b) {
    return std::tie(a.x(), a.y(), a.z()) < std::tie(b.x(), b.y(), b.z());
  });
  out.erase(std::unique(out.begin(), out.end()), out.end());
}

void OccupancyMap::ClearDynamic() {
  for (const Run& r : marked_) std::memset(dynamic_.data() + r.start, 0, r.length);
  marked_.clear();
}

void OccupancyMap::MarkRun(std::size_t start, std::size_t length) {
  std::memset(dynamic_.data() + start, 1, length);
  marked_.push_back(Run{static_cast<std::uint32_t>(start), static_cast<std::uint32_t>(length)});
  stats_.dynamic_cells += length;
}

void OccupancyMap::MarkColumn(int x, int y, int z0, int z1) {
  // Cells (x, y, z0..z1), all in the window: contiguous in memory but for one wrap in z, so
  // one or two runs; marking and clearing cost follows the columns, not the cells.
  const std::uint32_t* tab = axis_table_.data();
  const std::size_t lz = tab[n_.x() + n_.y() + (z0 - window_min_.z())];
  const std::size_t li = tab[x - window_min_.x()] + tab[n_.x() + (y - window_min_.y())] + lz;
  const std::size_t nz = static_cast<std::size_t>(n_.z());
  const std::size_t length = static_cast<std::size_t>(z1 - z0 + 1);
  const std::size_t first = std::min(length, nz - lz);
  MarkRun(li, first);
  if (first < length) MarkRun(li - lz, length - first);
}

void OccupancyMap::MarkSweep(const TrackedObstacle& track, double t_now_s) {
  // An unseen track's sweep starts `trail` before now.
  const double trail = t_now_s - track.last_seen_s > options_.unseen_after_s ? options_.unseen_trail_s : 0.0;
  const double H = options_.horizon_s + trail;
  const double res = options_.resolution_m;
  const PolynomialTrajectory& pr = track.prediction;
  // Re-expand the prediction about its start: c(s) = c0 + c1 s + c2 s^2, s in [0, H].
  const Eigen::Vector3d c0 = pr.Position(t_now_s - trail);
  const Eigen::Vector3d c1 = pr.Velocity(t_now_s - trail);
  const Eigen::Vector3d c2 = pr.coeffs[2];
  const double speed = std::max(c1.norm(), (c1 + 2.0 * c2 * H).norm());  // |v| is convex in s: max at an end
  const Eigen::Vector3d h = track.box.half_size.array() + options_.inflation_radius_m + options_.speed_inflation_s * speed;

  // Extent of the center over [0, H] per axis: the ends and, if inside, the vertex.
  Eigen::Vector3d lo_c;
  Eigen::Vector3d hi_c;
  for (int a = 0; a < 3; ++a) {
    const Range r = AxisRange(c0[a], c1[a], c2[a], 0.0, H);
    lo_c[a] = r.lo;
    hi_c[a] = r.hi;
  }
  const Cell lo = CellOf(lo_c - h).cwiseMax(window_min_);
  const Cell hi = CellOf(hi_c + h).cwiseMin(window_min_ + n_ - Eigen::Vector3i::Ones());
  if ((lo.array() > hi.array()).any()) return;

  // Per x column and per y row: the times at which the closed cell [i res, (i + 1) res] meets
  // the closed box [c - h, c + h] along that axis (at most three intervals).
  sweep_x_.resize(static_cast<std::size_t>(hi.x() - lo.x() + 1));
  sweep_y_.resize(static_cast<std::size_t>(hi.y() - lo.y() + 1));
  for (int x = lo.x(); x <= hi.x(); ++x) {
    sweep_x_[x - lo.x()] = Band(c0.x(), c1.x(), c2.x(), x * res - h.x(), (x + 1) * res + h.x(), H);
  }
  for (int y = lo.y(); y <= hi.y(); ++y) {
    sweep_y_[y - lo.y()] = Band(c0.y(), c1.y(), c2.y(), y * res - h.y(), (y + 1) * res + h.y(), H);
  }
  for (int x = lo.x(); x <= hi.x(); ++x) {
    const Intervals& sx = sweep_x_[x - lo.x()];
    if (sx.count == 0) continue;
    // Only the rows the box reaches while it covers this column range.
    double y_min = std::numeric_limits<double>::infinity();
    double y_max = -y_min;
    for (int i = 0; i < sx.count; ++i) {
      const Range r = AxisRange(c0.y(), c1.y(), c2.y(), sx.lo[i], sx.hi[i]);
      y_min = std::min(y_min, r.lo);
      y_max = std::max(y_max, r.hi);
    }
    const int y_first = std::max(lo.y(), FloorToInt((y_min - h.y()) / res) - 1);
    const int y_last = std::min(hi.y(), FloorToInt((y_max + h.y()) / res) + 1);
    for (int y = y_first; y <= y_last; ++y) {
      const Intervals& sy = sweep_y_[y - lo.y()];
      // z ranges of the center over the times the column is covered, merged.
      Range z[9];
      int nz = 0;
      for (int i = 0; i < sx.count; ++i) {
        for (int j = 0; j < sy.count; ++j) {
          const double s0 = std::max(sx.lo[i], sy.lo[j]);
          const double s1 = std::min(sx.hi[i], sy.hi[j]);
          if (s0 <= s1) z[nz++] = AxisRange(c0.z(), c1.z(), c2.z(), s0, s1);
        }
      }
      if (nz == 0) continue;
      SmallSort(z, nz, [](const Range& a, const Range& b) { return a.lo < b.lo; });
      Range cur = z[0];
      const auto flush = [&](const Range& r) {
        const int z0 = std::max(lo.z(), FloorToInt((r.lo - h.z()) / res));
        const int z1 = std::min(hi.z(), FloorToInt((r.hi + h.z()) / res));
        if (z0 <= z1) MarkColumn(x, y, z0, z1);
      };
      for (int k = 1; k < nz; ++k) {
        if (z[k].lo - h.z() <= cur.hi + h.z() + res) {
          cur.hi = std::max(cur.hi, z[k].hi);
        } else {
          flush(cur);
          cur = z[k];
        }
      }
      flush(cur);
    }
  }
}

Status OccupancyMap::UpdateDynamic(const std::vector<TrackedObstacle>& tracks, double t_now_s) {
  const SteadyTimer timer;
  if (!std::isfinite(t_now_s)) return Status::Invalid("map: time is not finite");
  for (std::size_t i = 0; i < tracks.size(); ++i) {
    const TrackedObstacle& t = tracks[i];
    const PolynomialTrajectory& p = t.prediction;
    if (!std::isfinite(t.last_seen_s)) {
      return Status::Invalid("map: track " + std::to_string(t.id) + " has a non-finite last_seen_s " +
                             FormatFieldValue(t.last_seen_s));
    }
    if (!t.box.half_size.allFinite() || (t.box.half_size.array() < 0.0).any() || !std::isfinite(p.t0_s) ||
        !p.coeffs[0].allFinite() || !p.coeffs[1].allFinite() || !p.coeffs[2].allFinite()) {
      return Status::Invalid("map: track " + std::to_string(t.id) + " has a non-finite or negative box.half_size " +
                             FormatFieldValue(t.box.half_size) + " or a non-finite prediction (t0_s " + FormatFieldValue(p.t0_s) +
                             ", coeffs " + FormatFieldValue(p.coeffs[0]) + " " + FormatFieldValue(p.coeffs[1]) + " " +
                             FormatFieldValue(p.coeffs[2]) + ")");
    }
  }
  if (!placed_) return Status::Invalid("map: SetRobotPosition must come before the first update");
  ClearDynamic();
  stats_.dynamic_cells = 0;
  for (const TrackedObstacle& t : tracks) MarkSweep(t, t_now_s);
  stats_.dynamic_update_ms = timer.ElapsedMs();
  return Status::Ok();
}

bool OccupancyMap::LineOfSight(const Eigen::Vector3d& a_W, const Eigen::Vector3d& b_W, UnknownIs unknown) const {
  return Walk(a_W, b_W, unknown, [this, unknown](const Cell& g) { return Blocked(g, unknown); });
}

bool OccupancyMap::StaticLineOfSight(const Eigen::Vector3d& a_W, const Eigen::Vector3d& b_W, UnknownIs unknown) const {
  return Walk(a_W, b_W, unknown, [this, unknown](const Cell& g) { return StaticInflated(g, unknown); });
}

template <class BlockedFn>
bool OccupancyMap::Walk(const Eigen::Vector3d& a_W, const Eigen::Vector3d& b_W, UnknownIs unknown,
                        BlockedFn blocked) const {
  if (!a_W.allFinite() || !b_W.allFinite()) return false;
  // Outside the window everything is unknown: clip the segment to the window box first.
  const Eigen::Vector3d box_lo = base_W_;
  const Eigen::Vector3d box_hi = base_W_ + n_.cast<double>() * options_.resolution_m;
  double t0 = 0.0;
  double t1 = 1.0;
  const Eigen::Vector3d d_W = b_W - a_W;
  for (int k = 0; k < 3; ++k) {
    if (std::abs(d_W[k]) < 1e-15) {
      if (a_W[k] < box_lo[k] || a_W[k] >= box_hi[k]) t1 = -1.0;
      continue;
    }
    double ta = (box_lo[k] - a_W[k]) / d_W[k];
    double tb = (box_hi[k] - a_W[k]) / d_W[k];
    if (ta > tb) std::swap(ta, tb);
    t0 = std::max(t0, ta);
    t1 = std::min(t1, tb);
  }
  const bool clipped = t0 > 0.0 || t1 < 1.0;
  if (clipped && unknown == UnknownIs::kOccupied) return false;
  if (t0 > t1) return true;  // wholly outside, unknown taken as free
  // Walk the inside part, its clipped ends pulled a hair inside so they are window cells.
  const double eps = 1e-9;
  const double s0 = t0 > 0.0 ? std::min(t0 + eps, t1) : 0.0;
  const double s1 = t1 < 1.0 ? std::max(t1 - eps, s0) : 1.0;
  const double inv_res = 1.0 / options_.resolution_m;
  const Eigen::Vector3d o = (a_W + s0 * d_W) * inv_res;
  const Eigen::Vector3d e = (a_W + s1 * d_W) * inv_res;
  const Eigen::Vector3d d = e - o;
  Cell g = o.array().floor().cast<int>();
  const Cell g1 = e.array().floor().cast<int>();
  Eigen::Vector3i step;
  Eigen::Vector3d t_max;
  Eigen::Vector3d t_delta;
  for (int k = 0; k < 3; ++k) {
    step[k] = d[k] > 0 ? 1 : (d[k] < 0 ? -1 : 0);
    t_max[k] = step[k] == 0 ? std::numeric_limits<double>::infinity()
                            : ((step[k] > 0 ? g[k] + 1.0 : static_cast<double>(g[k])) - o[k]) / d[k];
    t_delta[k] = step[k] == 0 ? std::numeric_limits<double>::infinity() : std::abs(1.0 / d[k]);
  }
  int remaining = (g1 - g).cwiseAbs().sum();
  while (true) {
    if (blocked(g)) return false;
    if (remaining-- <= 0) return true;
    int a = -1;
    double best = std::numeric_limits<double>::infinity();
    for (int k = 0; k < 3; ++k) {
      if (g[k] != g1[k] && t_max[k] < best) {
        best = t_max[k];
        a = k;
      }
    }
    if (a < 0) return true;
    g[a] += step[a];
    t_max[a] += t_delta[a];
  }
}

void OccupancyMap::StaticOccupiedPoints(const Eigen::Vector3d& lo_W, const Eigen::Vector3d& hi_W,
                                        std::vector<Eigen::Vector3d>& out) const {
  out.clear();
  const Cell lo = CellOf(lo_W).cwiseMax(window_min_);
  const Cell hi = CellOf(hi_W).cwiseMin(window_min_ + n_ - Eigen::Vector3i::Ones());
  if ((hi.array() < lo.array()).any()) return;
  // Along z a column's slots are contiguous up to one wrap: at most two byte runs per column.
  const double res = options_.resolution_m;
  ForEachSolid(Box{lo, hi + Eigen::Vector3i::Ones()}, window_min_, n_, axis_table_.data(), solid_.data(),
               [&](const Cell& c) { out.emplace_back((c.x() + 0.5) * res, (c.y() + 0.5) * res, (c.z() + 0.5) * res); });
}

}  // namespace dynfly::map

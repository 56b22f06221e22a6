// OccupancyMap (spec 30) against oracles written here from the contract in occupancy_map.hpp
// (style.md item 9), and its failure modes one case each (item 10).
//
// Oracles, all independent of the map's code:
//  - ReferenceMap: a global log-odds map keyed by global cell (a hash map, no ring buffer) with
//    the same semantics written from scratch. The cells a ray crosses come from an exact
//    segment/box slab test over the segment's bounding box instead of a DDA.
//  - Inflation recounted from scratch, fine sampling of segments (steps of resolution / 200),
//    brute-force scans of the whole window, and the dynamic sweep sampled at 1000 instants.
// Windows are small (4 x 4 x 2 m at 0.1 or 0.2 m) so the suite runs fast under ASan. All
// randomness comes from local std::mt19937_64 with fixed seeds; coordinates are random and not
// grid aligned; rays that pass within 1e-3 cells of a cell edge or end that close to a face
// (where "the cells a segment crosses" is ambiguous, the more so as the map walks in single
// precision) are not fed to the reference comparison (kAmbiguity); the few other comparisons
// that need a tolerance say so. Tests marked BUG assert the contract and fail on the current
// implementation; the comment above each says why.
#include "dynfly/map/occupancy_map.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <iostream>
#include <limits>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <unordered_map>
#include <unordered_set>
#include <vector>

#include "dynfly/core/obstacle.hpp"
#include "dynfly/core/status.hpp"

namespace dynfly::map {
namespace {

using Cell = OccupancyMap::Cell;
using Points = std::vector<Eigen::Vector3f>;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

std::string Str(const Cell& c) {
  std::ostringstream s;
  s << "(" << c.x() << ", " << c.y() << ", " << c.z() << ")";
  return s.str();
}
std::string Str(const Eigen::Vector3d& p) {
  std::ostringstream s;
  s.precision(17);
  s << "(" << p.x() << ", " << p.y() << ", " << p.z() << ")";
  return s.str();
}
const char* Str(CellState s) {
  switch (s) {
    case CellState::kUnknown:
      return "unknown";
    case CellState::kFree:
      return "free";
    case CellState::kOccupied:
      return "occupied";
  }
  return "?";
}

// Uniform vector in the box [lo, hi] (three draws in a fixed order).
Eigen::Vector3d Uniform(std::mt19937_64& rng, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi) {
  std::uniform_real_distribution<double> u(0.0, 1.0);
  Eigen::Vector3d p;
  for (int k = 0; k < 3; ++k) p[k] = lo[k] + (hi[k] - lo[k]) * u(rng);
  return p;
}
Eigen::Vector3d Uniform(std::mt19937_64& rng, double a) { return Uniform(rng, Eigen::Vector3d::Constant(-a), Eigen::Vector3d::Constant(a)); }

// The global cell of a point, floor(p / resolution) (the header's definition), written here.
Cell FloorCell(const Eigen::Vector3d& p, double res) {
  return Cell(static_cast<int>(std::floor(p.x() / res)), static_cast<int>(std::floor(p.y() / res)),
              static_cast<int>(std::floor(p.z() / res)));
}
Eigen::Vector3d CellLo(const Cell& c, double res) { return c.cast<double>() * res; }
Eigen::Vector3d CellHi(const Cell& c, double res) { return (c.cast<double>().array() + 1.0).matrix() * res; }
Eigen::Vector3d Center(const Cell& c, double res) { return (c.cast<double>().array() + 0.5).matrix() * res; }

std::int64_t Key(const Cell& c) {
  constexpr std::int64_t kOff = std::int64_t{1} << 20;
  return ((c.x() + kOff) << 42) | ((c.y() + kOff) << 21) | (c.z() + kOff);
}

// Small window used by most tests: 4 x 4 x 2 m.
MapOptions SmallOptions(double res) {
  MapOptions o;
  o.resolution_m = res;
  o.window_size_m = Eigen::Vector3d(4.0, 4.0, 2.0);
  return o;
}

// Dense indexing of a window [lo, lo + n).
struct WindowIndex {
  Cell lo;
  Eigen::Vector3i n;
  explicit WindowIndex(const OccupancyMap& m) : lo(m.window_min()), n(m.size()) {}
  WindowIndex(const Cell& lo_, const Eigen::Vector3i& n_) : lo(lo_), n(n_) {}
  bool In(const Cell& c) const {
    for (int k = 0; k < 3; ++k)
      if (c[k] < lo[k] || c[k] >= lo[k] + n[k]) return false;
    return true;
  }
  std::size_t operator()(const Cell& c) const {
    return (static_cast<std::size_t>(c.x() - lo.x()) * n.y() + (c.y() - lo.y())) * n.z() + (c.z() - lo.z());
  }
  std::size_t size() const { return static_cast<std::size_t>(n.x()) * n.y() * n.z(); }
  template <class F>
  void ForEach(F&& f) const {
    for (int x = lo.x(); x < lo.x() + n.x(); ++x)
      for (int y = lo.y(); y < lo.y() + n.y(); ++y)
        for (int z = lo.z(); z < lo.z() + n.z(); ++z) f(Cell(x, y, z));
  }
};

// True if the segment a-b meets the closed box [lo, hi] (slab test).
bool SegmentMeetsBox(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi) {
  double t0 = 0.0;
  double t1 = 1.0;
  for (int k = 0; k < 3; ++k) {
    const double d = b[k] - a[k];
    if (d == 0.0) {
      if (a[k] < lo[k] || a[k] > hi[k]) return false;
      continue;
    }
    double ta = (lo[k] - a[k]) / d;
    double tb = (hi[k] - a[k]) / d;
    if (ta > tb) std::swap(ta, tb);
    t0 = std::max(t0, ta);
    t1 = std::min(t1, tb);
    if (t0 > t1) return false;
  }
  return true;
}

// The cells whose closed box the segment a-b meets, restricted to the window: every cell of
// the segment's bounding box is tested (exact, no stepping).
std::vector<Cell> CrossedCells(const Eigen::Vector3d& a, const Eigen::Vector3d& b, double res, const WindowIndex& w) {
  Cell lo = FloorCell(a.cwiseMin(b), res);
  Cell hi = FloorCell(a.cwiseMax(b), res);
  for (int k = 0; k < 3; ++k) {
    lo[k] = std::max(lo[k], w.lo[k]);
    hi[k] = std::min(hi[k], w.lo[k] + w.n[k] - 1);
  }
  std::vector<Cell> out;
  for (int x = lo.x(); x <= hi.x(); ++x)
    for (int y = lo.y(); y <= hi.y(); ++y)
      for (int z = lo.z(); z <= hi.z(); ++z) {
        const Cell c(x, y, z);
        if (SegmentMeetsBox(a, b, CellLo(c, res), CellHi(c, res))) out.push_back(c);
      }
  return out;
}

// Euclidean distance from p to the closed box with center c and half size h.
double DistanceToBox(const Eigen::Vector3d& p, const Eigen::Vector3d& c, const Eigen::Vector3d& h) {
  return ((p - c).cwiseAbs() - h).cwiseMax(0.0).norm();
}

// Inflation counts from scratch: for every occupied window cell, +1 on each kernel cell in the window.
std::vector<int> InflationFromScratch(const WindowIndex& w, const std::vector<Cell>& occupied,
                                      const std::vector<Eigen::Vector3i>& kernel) {
  std::vector<int> count(w.size(), 0);
  for (const Cell& c : occupied)
    for (const Eigen::Vector3i& k : kernel) {
      const Cell nb = c + k;
      if (w.In(nb)) ++count[w(nb)];
    }
  return count;
}

std::vector<Cell> OccupiedCells(const OccupancyMap& map) {
  std::vector<Cell> out;
  WindowIndex(map).ForEach([&](const Cell& c) {
    if (map.StaticState(c) == CellState::kOccupied) out.push_back(c);
  });
  return out;
}

// The solid cells of window w from the cell states (the header's contract, written here from
// the other end): an occupied cell; with extrude_below_occupied also an unknown cell whose
// center is at least extrude_min_z_m high and whose nearest cell above it that is not unknown,
// within the window, is occupied.
template <class StateFn>
std::vector<Cell> SolidCellsFromStates(const WindowIndex& w, const MapOptions& o, StateFn state) {
  std::vector<Cell> out;
  w.ForEach([&](const Cell& c) {
    const CellState s = state(c);
    bool solid = s == CellState::kOccupied;
    if (!solid && s == CellState::kUnknown && o.extrude_below_occupied &&
        Center(c, o.resolution_m).z() >= o.extrude_min_z_m) {
      for (Cell a = c + Cell(0, 0, 1); w.In(a); a.z() += 1) {
        const CellState sa = state(a);
        if (sa == CellState::kUnknown) continue;
        solid = sa == CellState::kOccupied;
        break;
      }
    }
    if (solid) out.push_back(c);
  });
  return out;
}
std::vector<Cell> SolidCells(const OccupancyMap& map) {
  return SolidCellsFromStates(WindowIndex(map), map.options(), [&](const Cell& c) { return map.StaticState(c); });
}

// Compares InflationCount, StaticInflated and StaticExtruded of every window cell with a
// from-scratch count over the solid cells of the map's own cell states. Returns the number of
// mismatching cells.
int CheckInflation(const OccupancyMap& map, std::string* first) {
  const WindowIndex w(map);
  const std::vector<Cell> solid = SolidCells(map);
  std::vector<char> is_solid(w.size(), 0);
  for (const Cell& c : solid) is_solid[w(c)] = 1;
  const std::vector<int> expect = InflationFromScratch(w, solid, map.InflationKernel());
  int bad = 0;
  w.ForEach([&](const Cell& c) {
    const int e = expect[w(c)];
    const bool extruded = is_solid[w(c)] && map.StaticState(c) != CellState::kOccupied;
    if (map.InflationCount(c) != e || map.StaticInflated(c, UnknownIs::kFree) != (e > 0) ||
        map.StaticExtruded(c) != extruded) {
      if (bad++ == 0 && first) {
        *first = "cell " + Str(c) + " count " + std::to_string(map.InflationCount(c)) + " expected " +
                 std::to_string(e) + ", extruded " + std::to_string(map.StaticExtruded(c)) + " expected " +
                 std::to_string(extruded);
      }
    }
  });
  return bad;
}

// The map walks its rays in single precision, so a segment that passes within ~1e-5 cells of a
// cell edge, or ends that close to a cell face, may be walked through the neighbouring cell.
// Such rays are ambiguous at this tolerance and the random tests do not feed them: a ray is
// used only if the cells its segment meets are the same with every cell box grown or shrunk by
// kAmbiguity cells, and its end point is farther than that from every cell face.
constexpr double kAmbiguity = 1e-3;  // in cells

bool NearFace(const Eigen::Vector3d& p, double res) {
  for (int k = 0; k < 3; ++k) {
    const double u = p[k] / res;
    const double f = u - std::floor(u);
    if (f < kAmbiguity || f > 1.0 - kAmbiguity) return true;
  }
  return false;
}

// The end point of the ray to p (cut at the range) and whether the ray is ambiguous.
bool AmbiguousRay(const Eigen::Vector3d& origin, const Eigen::Vector3f& pf, const MapOptions& o) {
  const double res = o.resolution_m;
  Eigen::Vector3d p = pf.cast<double>();
  const double len = (p - origin).norm();
  if (len > o.ray_range_m && len <= o.far_hit_range_m && NearFace(p, res)) return true;  // its far hit's cell
  if (len > o.ray_range_m) p = origin + (p - origin) * (o.ray_range_m / len);
  if (NearFace(p, res)) return true;
  const Cell lo = FloorCell(origin.cwiseMin(p), res) - Cell::Ones();
  const Cell hi = FloorCell(origin.cwiseMax(p), res) + Cell::Ones();
  const Eigen::Vector3d e = Eigen::Vector3d::Constant(kAmbiguity * res);
  for (int x = lo.x(); x <= hi.x(); ++x)
    for (int y = lo.y(); y <= hi.y(); ++y)
      for (int z = lo.z(); z <= hi.z(); ++z) {
        const Cell c(x, y, z);
        if (SegmentMeetsBox(origin, p, CellLo(c, res) - e, CellHi(c, res) + e) &&
            !SegmentMeetsBox(origin, p, CellLo(c, res) + e, CellHi(c, res) - e))
          return true;
      }
  return false;
}

// ---------------------------------------------------------------------------------------------
// The reference map: the semantics of the header, from scratch.
class ReferenceMap {
 public:
  ReferenceMap(const MapOptions& o, const Eigen::Vector3i& n) : o_(o), n_(n), half_(n.x() / 2, n.y() / 2, n.z() / 2) {
    l_hit_ = Logit(o.p_hit);
    l_miss_ = Logit(o.p_miss);
    l_free_ = Logit(o.p_free);
    l_occ_ = Logit(o.p_occ);
    l_min_ = Logit(o.p_min);
    l_max_ = Logit(o.p_max);
  }
  static double Logit(double p) { return std::log(p / (1.0 - p)); }

  // First call: window_min = robot cell - N/2. Then a jump to robot cell - N/2 when the robot is
  // more than slide_threshold_m from the center cell's center; cells that leave are forgotten.
  void SetRobot(const Eigen::Vector3d& p) {
    const Cell robot = FloorCell(p, o_.resolution_m);
    if (!placed_) {
      min_ = robot - half_;
      placed_ = true;
      return;
    }
    if ((p - Center(min_ + half_, o_.resolution_m)).norm() > o_.slide_threshold_m) {
      min_ = robot - half_;
      const WindowIndex w = window();
      for (auto it = cells_.begin(); it != cells_.end();) {
        if (w.In(it->second.cell)) {
          ++it;
        } else {
          it = cells_.erase(it);
        }
      }
    }
  }

  // With dedupe_end_cells only the first point of each end cell casts its ray, hit rays and cut
  // rays apart. End cells outside the window are not deduplicated (what the map does; the
  // header does not say, and the rays of such points still cross the window differently).
  // A point beyond ray_range_m but within far_hit_range_m also hits its own cell (in the window).
  // last_far_only() counts the batch's distinct cells hit by such points alone (no ray's end).
  void Insert(const Eigen::Vector3d& origin, const Points& points) {
    const WindowIndex w = window();
    std::unordered_map<std::int64_t, Cell> hits;
    std::unordered_map<std::int64_t, Cell> misses;
    std::unordered_set<std::int64_t> cast_hit;
    std::unordered_set<std::int64_t> cast_cut;
    std::unordered_set<std::int64_t> far_cells;
    std::unordered_set<std::int64_t> end_hits;
    for (const Eigen::Vector3f& pf : points) {
      Eigen::Vector3d p = pf.cast<double>();
      bool hit = true;
      const double len = (p - origin).norm();
      const Cell own = FloorCell(p, o_.resolution_m);
      if (len > o_.ray_range_m && w.In(own)) {
        if (len <= o_.far_hit_range_m) {
          hits.emplace(Key(own), own);
          far_cells.insert(Key(own));
        } else {
          ++beyond_far_;
        }
      }
      if (len > o_.ray_range_m) {
        p = origin + (p - origin) * (o_.ray_range_m / len);
        hit = false;
      }
      const Cell end = FloorCell(p, o_.resolution_m);
      if (o_.dedupe_end_cells && w.In(end) && !(hit ? cast_hit : cast_cut).insert(Key(end)).second) continue;
      for (const Cell& c : CrossedCells(origin, p, o_.resolution_m, w)) {
        if (hit && c == end) {
          hits.emplace(Key(c), c);
          end_hits.insert(Key(c));
        } else {
          misses.emplace(Key(c), c);
        }
      }
    }
    for (const auto& [k, c] : hits) Apply(c, l_hit_);
    for (const auto& [k, c] : misses)
      if (!hits.count(k)) Apply(c, l_miss_);
    last_far_only_ = 0;
    for (const std::int64_t k : far_cells) last_far_only_ += end_hits.count(k) == 0 ? 1 : 0;
    far_hits_ += last_far_only_;
  }

  double LogOdds(const Cell& c) const {
    if (!window().In(c)) return 0.0;
    const auto it = cells_.find(Key(c));
    return it == cells_.end() ? 0.0 : it->second.l;
  }
  CellState StateOf(double l) const {
    if (l >= l_occ_) return CellState::kOccupied;
    if (l <= l_free_) return CellState::kFree;
    return CellState::kUnknown;
  }
  static double ProbabilityOf(double l) { return 1.0 / (1.0 + std::exp(-l)); }
  CellState State(const Cell& c) const { return StateOf(LogOdds(c)); }
  WindowIndex window() const { return WindowIndex(min_, n_); }
  const Cell& window_min() const { return min_; }
  int cleared() const { return cleared_; }
  int occupied_events() const { return occupied_events_; }
  int far_hits() const { return far_hits_; }
  int last_far_only() const { return last_far_only_; }
  int beyond_far() const { return beyond_far_; }

 private:
  struct Entry {
    Cell cell;
    double l = 0.0;
  };
  void Apply(const Cell& c, double delta) {
    Entry& e = cells_.try_emplace(Key(c), Entry{c, 0.0}).first->second;
    const bool was = e.l >= l_occ_;
    e.l = std::clamp(e.l + delta, l_min_, l_max_);
    const bool now = e.l >= l_occ_;
    if (was && !now) ++cleared_;
    if (!was && now) ++occupied_events_;
  }

  MapOptions o_;
  Eigen::Vector3i n_;
  Cell half_;
  Cell min_ = Cell::Zero();
  bool placed_ = false;
  double l_hit_, l_miss_, l_free_, l_occ_, l_min_, l_max_;
  std::unordered_map<std::int64_t, Entry> cells_;
  int cleared_ = 0;
  int occupied_events_ = 0;
  int far_hits_ = 0;       // far-only cells, summed over the batches
  int last_far_only_ = 0;  // of the last batch
  int beyond_far_ = 0;     // points in the window beyond far_hit_range_m
};

// Every window cell: state, probability (1e-5), extrusion, and the inflation count against a
// from-scratch count over the solid cells of the reference's states with the map's kernel.
int CompareWithReference(const OccupancyMap& map, const ReferenceMap& ref, std::string* first) {
  const WindowIndex w(map);
  std::vector<double> l(w.size());
  w.ForEach([&](const Cell& c) { l[w(c)] = ref.LogOdds(c); });
  const std::vector<Cell> solid =
      SolidCellsFromStates(w, map.options(), [&](const Cell& c) { return ref.StateOf(l[w(c)]); });
  std::vector<char> extruded(w.size(), 0);
  for (const Cell& c : solid) extruded[w(c)] = ref.StateOf(l[w(c)]) != CellState::kOccupied;
  const std::vector<int> inflation = InflationFromScratch(w, solid, map.InflationKernel());
  int bad = 0;
  w.ForEach([&](const Cell& c) {
    const CellState s = map.StaticState(c);
    const double p = map.StaticProbability(c);
    const int n = map.InflationCount(c);
    const CellState es = ref.StateOf(l[w(c)]);
    const double ep = ReferenceMap::ProbabilityOf(l[w(c)]);
    const bool x = map.StaticExtruded(c);
    if (s != es || std::abs(p - ep) > 1e-5 || n != inflation[w(c)] || x != (extruded[w(c)] != 0)) {
      if (bad++ == 0 && first) {
        std::ostringstream m;
        m << "cell " << Str(c) << ": state " << Str(s) << " / expected " << Str(es) << ", p " << p << " / " << ep
          << ", inflation " << n << " / " << inflation[w(c)] << ", extruded " << x << " / " << int{extruded[w(c)]};
        *first = m.str();
      }
    }
  });
  return bad;
}

// Drives the map and the reference with random robot motions (small steps, and jumps larger
// than the window) and random batches: points of a fixed world set (so cells saturate), and
// random points around the sensor (some beyond ray_range_m, some leaving the window).
struct RunCounts {
  int slides = 0;
  int resets = 0;  // slides farther than the window (nothing kept)
  int cut_rays = 0;
  int occupied_events = 0;
  int cleared = 0;
  int ambiguous = 0;
  int rays = 0;
  int far_hits = 0;    // cells hit only by points beyond ray_range_m (far_hit_range_m), summed over batches
  int beyond_far = 0;  // points in the window beyond far_hit_range_m (misses only)
  int extruded = 0;    // extruded cells, summed over the batches
};

void RunAgainstReference(const MapOptions& o, std::uint64_t seed, int batches, RunCounts& counts) {
  OccupancyMap map(o);
  ReferenceMap ref(o, map.size());
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  const Eigen::Vector3d region(5.0, 5.0, 2.0);
  std::vector<Eigen::Vector3f> world;
  for (int i = 0; i < 700; ++i) world.push_back(Uniform(rng, -region - Eigen::Vector3d::Constant(1.0), region + Eigen::Vector3d::Constant(1.0)).cast<float>());

  Eigen::Vector3d robot = Uniform(rng, 1.0);
  int slides = 0;
  int resets = 0;
  int cut_rays = 0;
  int compared = 0;
  int ambiguous = 0;
  int total_rays = 0;
  int extruded = 0;
  for (int b = 0; b < batches; ++b) {
    if (b > 0) {
      if (u01(rng) < 0.1) {
        robot = Uniform(rng, -region, region);  // often farther than the 4 m window
      } else {
        robot = (robot + Uniform(rng, 0.35)).cwiseMax(-region).cwiseMin(region);
      }
    }
    const Cell before = map.window_min();
    ASSERT_TRUE(map.SetRobotPosition(robot).ok());
    ref.SetRobot(robot);
    ASSERT_EQ(map.window_min(), ref.window_min()) << "batch " << b << " robot " << Str(robot);
    if (b > 0 && map.window_min() != before) {  // the first placement is not a slide
      ++slides;
      if (((map.window_min() - before).cwiseAbs().array() >= map.size().array()).any()) ++resets;
    }

    Eigen::Vector3d origin = robot + Uniform(rng, 0.25);
    while (NearFace(origin, o.resolution_m)) origin = robot + Uniform(rng, 0.25);
    Points points;
    for (const Eigen::Vector3f& p : world)
      if ((p.cast<double>() - origin).norm() < 1.8) points.push_back(p);
    for (int i = 0; i < 25; ++i) {
      const Eigen::Vector3d p = origin + Uniform(rng, 2.2);
      if ((p - origin).norm() > o.ray_range_m) ++cut_rays;
      points.push_back(p.cast<float>());
      if (i % 5 == 0) points.push_back((p + Uniform(rng, 0.3 * o.resolution_m)).cast<float>());  // often the same end cell
    }
    const std::size_t before_filter = points.size();
    std::erase_if(points, [&](const Eigen::Vector3f& p) { return AmbiguousRay(origin, p, o); });
    ambiguous += static_cast<int>(before_filter - points.size());
    total_rays += static_cast<int>(before_filter);
    ASSERT_TRUE(map.InsertStaticPoints(origin, points).ok());
    ref.Insert(origin, points);
    std::string first;
    const int bad = CompareWithReference(map, ref, &first);
    ++compared;
    ASSERT_EQ(bad, 0) << "batch " << b << ": " << bad << " cells differ; first: " << first;
    ASSERT_EQ(map.stats().far_hits, static_cast<std::size_t>(ref.last_far_only())) << "batch " << b;
    WindowIndex(map).ForEach([&](const Cell& c) { extruded += map.StaticExtruded(c) ? 1 : 0; });
  }
  EXPECT_EQ(compared, batches);
  EXPECT_EQ(map.stats().slides, static_cast<std::size_t>(slides));
  EXPECT_LT(ambiguous, total_rays / 8) << "the filter should drop few rays";
  counts = RunCounts{slides,    resets,     cut_rays,       ref.occupied_events(), ref.cleared(),
                     ambiguous, total_rays, ref.far_hits(), ref.beyond_far(),      extruded};
}

// ---------------------------------------------------------------------------------------------
// 1. Ring buffer against the global reference.

TEST(OccupancyMapReference, RingBufferMatchesGlobalReferenceAt10cm) {
  MapOptions o = SmallOptions(0.1);
  o.ray_range_m = 1.5;
  {
    const OccupancyMap m(o);
    ASSERT_EQ(m.size(), Eigen::Vector3i(40, 40, 20));
  }
  RunCounts n;
  RunAgainstReference(o, 1001, 160, n);
  // The run exercised what it claims: slides, full resets, cut rays, cells becoming occupied.
  EXPECT_GT(n.slides, 40);
  EXPECT_GT(n.resets, 3);
  EXPECT_GT(n.cut_rays, 1000);
  EXPECT_GT(n.occupied_events, 500);
  EXPECT_GT(n.extruded, 10000);
  std::cout << "[          ] slides " << n.slides << ", resets " << n.resets << ", cut rays " << n.cut_rays
            << ", occupied " << n.occupied_events << ", cleared " << n.cleared << ", rays " << n.rays << " ("
            << n.ambiguous << " ambiguous, not fed)"
            << ", extruded " << n.extruded << "\n";
}

TEST(OccupancyMapReference, RingBufferMatchesGlobalReferenceAt20cmWithOtherConstantsWithoutDedupe) {
  MapOptions o = SmallOptions(0.2);
  o.ray_range_m = 1.7;
  o.inflation_radius_m = 0.4;  // a 2-cell kernel
  o.slide_threshold_m = 0.45;
  o.p_hit = 0.7;               // two hits to occupy, fewer misses to clear
  o.p_miss = 0.4;
  o.p_occ = 0.8;
  o.dedupe_end_cells = false;  // every point casts its ray
  {
    const OccupancyMap m(o);
    ASSERT_EQ(m.size(), Eigen::Vector3i(20, 20, 10));
  }
  RunCounts n;
  RunAgainstReference(o, 2002, 300, n);
  EXPECT_GT(n.slides, 40);
  EXPECT_GT(n.resets, 3);
  EXPECT_GT(n.cut_rays, 1000);
  EXPECT_GT(n.occupied_events, 300);
  EXPECT_GT(n.cleared, 10);  // two misses clear a cell with these constants
  std::cout << "[          ] slides " << n.slides << ", resets " << n.resets << ", cut rays " << n.cut_rays << ", occupied "
            << n.occupied_events << ", cleared " << n.cleared << ", rays " << n.rays << " (" << n.ambiguous << " ambiguous, not fed)\n";
}

// The same run with the scalar walk, which CPUs without AVX-512 use (and this one too when told).
TEST(OccupancyMapReference, RingBufferMatchesGlobalReferenceWithTheScalarWalk) {
  MapOptions o = SmallOptions(0.1);
  o.ray_range_m = 1.5;
  o.simd_ray_walk = false;
  ASSERT_FALSE(OccupancyMap(o).simd_ray_walk());
  RunCounts n;
  RunAgainstReference(o, 1003, 80, n);
  EXPECT_GT(n.slides, 20);
  EXPECT_GT(n.cut_rays, 500);
  EXPECT_GT(n.occupied_events, 200);
}

// far_hit_range_m: points beyond the ray range hit their own cells too (and nothing between the
// cut and them), against the reference, with both walkers.
TEST(OccupancyMapReference, RingBufferMatchesGlobalReferenceWithFarHits) {
  for (const bool simd : {true, false}) {
    MapOptions o = SmallOptions(0.1);
    o.ray_range_m = 1.5;
    o.far_hit_range_m = 2.2;  // the 4 x 4 x 2 m window reaches 3 m from its centre
    o.simd_ray_walk = simd;
    if (simd && !OccupancyMap(o).simd_ray_walk()) continue;  // no AVX-512 here: the scalar pass covers it
    RunCounts n;
    RunAgainstReference(o, 1004, 120, n);
    EXPECT_GT(n.far_hits, 300) << "simd " << simd;
    EXPECT_GT(n.beyond_far, 50) << "simd " << simd;
    std::cout << "[          ] far-only cells " << n.far_hits << ", points beyond far_hit_range_m " << n.beyond_far
              << "\n";  // and points in the window beyond far_hit_range_m
    EXPECT_GT(n.occupied_events, 300) << "simd " << simd;
  }
}

// The constants of the spec: one hit occupies (p = 0.9), exactly 54 misses clear a saturated
// cell (from logit(0.98) to below logit(0.85) in steps of logit(0.49)), and the clamps hold.
TEST(OccupancyMapReference, OneHitOccupiesAnd54MissesClearASaturatedCell) {
  OccupancyMap map(SmallOptions(0.1));
  ASSERT_TRUE(map.SetRobotPosition(Eigen::Vector3d(0.01, 0.02, 0.03)).ok());
  const Eigen::Vector3d origin(0.013, 0.027, 0.031);
  const Eigen::Vector3f target(1.037F, 0.219F, 0.141F);
  const Cell c = map.CellOf(target.cast<double>());
  ASSERT_TRUE(map.InsertStaticPoints(origin, {target}).ok());
  EXPECT_EQ(map.StaticState(c), CellState::kOccupied);
  EXPECT_NEAR(map.StaticProbability(c), 0.9, 1e-6);
  for (int i = 0; i < 10; ++i) ASSERT_TRUE(map.InsertStaticPoints(origin, {target}).ok());
  EXPECT_NEAR(map.StaticProbability(c), 0.98, 1e-6);  // clamped at p_max
  // A point behind the target: its ray crosses the target cell (a miss).
  const Eigen::Vector3f behind = (origin + (target.cast<double>() - origin) * 1.5).cast<float>();
  int misses = 0;
  while (map.StaticState(c) == CellState::kOccupied && misses < 100) {
    ASSERT_TRUE(map.InsertStaticPoints(origin, {behind}).ok());
    ++misses;
  }
  EXPECT_EQ(misses, 54);
  EXPECT_EQ(map.StaticState(c), CellState::kUnknown);
  for (int i = 0; i < 200; ++i) ASSERT_TRUE(map.InsertStaticPoints(origin, {behind}).ok());
  EXPECT_EQ(map.StaticState(c), CellState::kFree);
  EXPECT_NEAR(map.StaticProbability(c), 0.12, 1e-6);  // clamped at p_min
}

// Within a batch a hit wins over misses, several hits in one cell count once, and a miss from
// a cut ray's end cell does not make it a hit.
TEST(OccupancyMapReference, HitWinsOverMissAndCountsOncePerBatch) {
  OccupancyMap map(SmallOptions(0.1));
  ASSERT_TRUE(map.SetRobotPosition(Eigen::Vector3d(0.01, 0.02, 0.03)).ok());
  const Eigen::Vector3d origin(0.013, 0.027, 0.031);
  const Eigen::Vector3f target(0.837F, 0.319F, 0.141F);
  const Eigen::Vector3f same_cell(0.862F, 0.305F, 0.118F);
  const Eigen::Vector3f behind = (origin + (target.cast<double>() - origin) * 1.6).cast<float>();
  const Cell c = map.CellOf(target.cast<double>());
  ASSERT_EQ(c, map.CellOf(same_cell.cast<double>()));
  ASSERT_TRUE(map.InsertStaticPoints(origin, {behind, target, same_cell, behind}).ok());
  EXPECT_EQ(map.StaticState(c), CellState::kOccupied);
  EXPECT_NEAR(map.StaticProbability(c), 0.9, 1e-6);  // one hit, no miss
  EXPECT_EQ(map.StaticState(map.CellOf(behind.cast<double>())), CellState::kOccupied);
}

// A small map of 0.1 m cells whose rays are cut at 1 m, placed near the world origin.
struct CutAtOneMetre {
  static MapOptions Options(double far_hit_range_m) {
    MapOptions o = SmallOptions(0.1);
    o.ray_range_m = 1.0;
    o.far_hit_range_m = far_hit_range_m;
    return o;
  }
  explicit CutAtOneMetre(double far_hit_range_m) : map(Options(far_hit_range_m)) {
    placed = map.SetRobotPosition(Eigen::Vector3d(0.01, 0.02, 0.03)).ok();
  }
  OccupancyMap map;
  bool placed = false;
  const Eigen::Vector3d origin{0.013, 0.027, 0.031};
};

// A point beyond ray_range_m is pulled back to the range: misses only, its end cell included,
// and nothing beyond the cut (with far_hit_range_m off: 0, or not beyond ray_range_m).
TEST(OccupancyMapReference, PointBeyondRangeGivesMissesOnly) {
  for (const double far_hit_range_m : {0.0, 0.5, 1.0}) {  // off: 0, or any range up to ray_range_m
    CutAtOneMetre m(far_hit_range_m);
    ASSERT_TRUE(m.placed);
    OccupancyMap& map = m.map;
    const Eigen::Vector3d& origin = m.origin;
    const Eigen::Vector3d far(1.731, 0.613, 0.237);
    const Eigen::Vector3d cut = origin + (far - origin) / (far - origin).norm();
    ASSERT_TRUE(map.InsertStaticPoints(origin, {far.cast<float>()}).ok());
    int occupied = 0;
    int free = 0;
    WindowIndex(map).ForEach([&](const Cell& c) {
      occupied += map.StaticState(c) == CellState::kOccupied;
      free += map.StaticState(c) == CellState::kFree;
    });
    EXPECT_EQ(occupied, 0) << far_hit_range_m;
    EXPECT_EQ(free, static_cast<int>(CrossedCells(origin, cut, 0.1, WindowIndex(map)).size())) << far_hit_range_m;
    EXPECT_EQ(map.StaticState(map.CellOf(cut)), CellState::kFree) << far_hit_range_m;
    EXPECT_EQ(map.StaticState(map.CellOf(origin + (far - origin) * 0.9)), CellState::kUnknown) << far_hit_range_m;
    EXPECT_EQ(map.StaticState(map.CellOf(far)), CellState::kUnknown) << far_hit_range_m;
    EXPECT_EQ(map.stats().far_hits, 0U) << far_hit_range_m;
  }
}

// Between ray_range_m and far_hit_range_m a point's own cell is one hit, the ray is cut at the
// range as without it, and the cells between the cut and the point stay unknown. A point beyond
// far_hit_range_m gives misses only; a far hit in a cell that a cut ray ends in wins.
TEST(OccupancyMapReference, PointBetweenRayRangeAndFarHitRangeHitsItsOwnCell) {
  CutAtOneMetre m(1.6);
  ASSERT_TRUE(m.placed);
  OccupancyMap& map = m.map;
  const Eigen::Vector3d& origin = m.origin;
  const Eigen::Vector3d far(1.331, 0.613, 0.237);      // 1.46 m away
  const Eigen::Vector3d beyond(-1.731, 0.613, 0.237);  // 1.85 m away
  const Eigen::Vector3d cut = origin + (far - origin) / (far - origin).norm();
  // Just beyond the range, where the ray's cut end lies in the point's own cell: the hit wins
  // over that ray's last miss.
  const Eigen::Vector3d dir = Eigen::Vector3d(0.2, -0.9, 0.1).normalized();
  const Eigen::Vector3d just = origin + dir * 1.02;
  ASSERT_EQ(map.CellOf(just), map.CellOf(origin + dir * 1.0));
  ASSERT_TRUE(map.InsertStaticPoints(origin, {far.cast<float>(), beyond.cast<float>(), just.cast<float>()}).ok());
  EXPECT_EQ(map.stats().far_hits, 2U);
  EXPECT_NEAR(map.StaticProbability(map.CellOf(just)), 0.9, 1e-6);
  int occupied = 0;
  WindowIndex(map).ForEach([&](const Cell& c) { occupied += map.StaticState(c) == CellState::kOccupied; });
  EXPECT_EQ(occupied, 2);
  EXPECT_EQ(map.StaticState(map.CellOf(far)), CellState::kOccupied);
  EXPECT_NEAR(map.StaticProbability(map.CellOf(far)), 0.9, 1e-6);
  EXPECT_EQ(map.StaticState(map.CellOf(cut)), CellState::kFree);
  EXPECT_EQ(map.StaticState(map.CellOf(origin + (far - origin) * 0.85)), CellState::kUnknown);
  EXPECT_EQ(map.StaticState(map.CellOf(beyond)), CellState::kUnknown);
  EXPECT_EQ(map.StaticState(map.CellOf(origin + (beyond - origin) * (1.0 / (beyond - origin).norm()))),
            CellState::kFree);
  // The same far point in the next batch: a second hit, and the counter is the batch's.
  ASSERT_TRUE(map.InsertStaticPoints(origin, {far.cast<float>()}).ok());
  EXPECT_GT(map.StaticProbability(map.CellOf(far)), 0.9);
  EXPECT_EQ(map.stats().far_hits, 1U);
  // A near hit and a far point in one cell: one hit, and no far-only cell.
  const Eigen::Vector3d dir2 = Eigen::Vector3d(-0.3, 0.8, -0.2).normalized();
  const Eigen::Vector3d near_end = origin + dir2 * 0.995;
  const Eigen::Vector3d far_end = origin + dir2 * 1.005;
  ASSERT_EQ(map.CellOf(near_end), map.CellOf(far_end));
  ASSERT_TRUE(map.InsertStaticPoints(origin, {far_end.cast<float>(), near_end.cast<float>()}).ok());
  EXPECT_EQ(map.stats().far_hits, 0U);
  EXPECT_NEAR(map.StaticProbability(map.CellOf(near_end)), 0.9, 1e-6);
}

// ---------------------------------------------------------------------------------------------
// 2. The DDA against fine sampling.

// "Within a tiny distance of the segment": 1e-5 m (1e-4 cells), above the single-precision
// rounding of the map's walk near the world origin.
constexpr double kNearSegmentM = 1e-5;

// One point per fresh map: the cells that became free are exactly the ray's misses. Every cell
// that fine sampling visits (other than the end cell, which is the hit) must be free; every free
// cell must lie within kNearSegmentM of the segment; and the walk crosses |g1 - g0|_1 cells
// before the end cell.
TEST(OccupancyMapTraversal, DdaCoversFineSamplingAndStaysOnTheSegment) {
  const double res = 0.1;
  MapOptions o = SmallOptions(res);
  o.ray_range_m = 10.0;
  std::mt19937_64 rng(77);
  const Eigen::Vector3d robot(0.04, 0.02, 0.03);
  const Eigen::Vector3d inner(1.9, 1.9, 0.95);
  for (int ray = 0; ray < 250; ++ray) {
    OccupancyMap map(o);
    ASSERT_TRUE(map.SetRobotPosition(robot).ok());
    const Eigen::Vector3d a = Uniform(rng, -inner, inner);
    const Eigen::Vector3d b = Uniform(rng, -inner, inner);
    const Eigen::Vector3f bf = b.cast<float>();
    const Eigen::Vector3d bd = bf.cast<double>();  // the point the map sees
    ASSERT_TRUE(map.InsertStaticPoints(a, {bf}).ok());
    const Cell g0 = FloorCell(a, res);
    const Cell g1 = FloorCell(bd, res);
    int free = 0;
    int far_cells = 0;
    std::vector<Cell> occupied;
    WindowIndex(map).ForEach([&](const Cell& c) {
      const CellState s = map.StaticState(c);
      if (s == CellState::kOccupied) occupied.push_back(c);
      if (s != CellState::kFree) return;
      ++free;
      const Eigen::Vector3d e = Eigen::Vector3d::Constant(kNearSegmentM);
      if (!SegmentMeetsBox(a, bd, CellLo(c, res) - e, CellHi(c, res) + e)) ++far_cells;
    });
    ASSERT_EQ(occupied.size(), 1U) << "ray " << ray;
    EXPECT_EQ(occupied[0], g1);
    EXPECT_EQ(far_cells, 0) << "ray " << ray << " " << Str(a) << " -> " << Str(bd);
    EXPECT_EQ(free, (g1 - g0).cwiseAbs().sum()) << "ray " << ray;
    const double len = (bd - a).norm();
    const int steps = static_cast<int>(std::ceil(len / (res / 200.0)));
    int unvisited = 0;
    for (int k = 0; k <= steps; ++k) {
      const Cell c = FloorCell(a + (bd - a) * (static_cast<double>(k) / steps), res);
      if (c != g1 && map.StaticState(c) != CellState::kFree) ++unvisited;
    }
    EXPECT_EQ(unvisited, 0) << "ray " << ray << " " << Str(a) << " -> " << Str(bd);
  }
}

// The same walk far from the world origin (the robot may be up to 1e6 m away): the hit is the
// point's cell (CellOf) and every miss lies within kNearSegmentM of the segment.
// Fixed bug, kept as a regression test: InsertStaticPoints walked in single precision in world cell units (the origin is cast to
// float, and e * inv_res, the boundaries and t are floats of magnitude |p| / resolution), so
// the error grows with the distance from the world origin: ~0.016 cells (1.6 mm) at 30 km and
// ~0.12 cells (12 mm) at 300 km, i.e. hits land in the neighbouring cell of points near a cell
// face and misses are marked in cells the segment does not cross. Walking in coordinates relative
// to the window (or in double) would make the error independent of the position.
TEST(OccupancyMapTraversal, FarFromTheWorldOriginTheWalkIsStillExact) {
  // Was a bug: the walk ran in world cell units in float; it now runs relative to the window.
  const double res = 0.1;
  MapOptions o = SmallOptions(res);
  o.ray_range_m = 10.0;
  const Eigen::Vector3d inner(1.9, 1.9, 0.95);
  for (const double far : {1e3, 3e4, 3e5}) {
    std::mt19937_64 rng(91);
    const Eigen::Vector3d robot(far + 0.037, -far + 0.061, 10.013);
    int wrong_hits = 0;
    int far_misses = 0;
    int wrong_counts = 0;
    std::string first;
    for (int ray = 0; ray < 100; ++ray) {
      OccupancyMap map(o);
      ASSERT_TRUE(map.SetRobotPosition(robot).ok());
      const Eigen::Vector3d center = map.CellCenter(map.window_min() + map.size() / 2);
      const Eigen::Vector3d a = center + Uniform(rng, -inner, inner);
      const Eigen::Vector3f bf = (center + Uniform(rng, -inner, inner)).cast<float>();
      // Through memory: at -O2 GCC may fold the double -> float -> double round trip of the
      // expression above, and the reference must see exactly the float point the map gets.
      volatile float vx = bf.x(), vy = bf.y(), vz = bf.z();
      const Eigen::Vector3d bd(vx, vy, vz);
      ASSERT_TRUE(map.InsertStaticPoints(a, {bf}).ok());
      const Cell g1 = FloorCell(bd, res);
      int free = 0;
      bool far_miss = false;
      std::vector<Cell> occupied;
      WindowIndex(map).ForEach([&](const Cell& c) {
        const CellState s = map.StaticState(c);
        if (s == CellState::kOccupied) occupied.push_back(c);
        if (s != CellState::kFree) return;
        ++free;
        const Eigen::Vector3d e = Eigen::Vector3d::Constant(kNearSegmentM);
        if (!SegmentMeetsBox(a, bd, CellLo(c, res) - e, CellHi(c, res) + e)) far_miss = true;
      });
      const bool wrong_hit = occupied.size() != 1 || occupied[0] != g1 || occupied[0] != map.CellOf(bd);
      wrong_hits += wrong_hit;
      far_misses += far_miss;
      wrong_counts += free != (g1 - FloorCell(a, res)).cwiseAbs().sum();
      if ((wrong_hit || far_miss) && first.empty()) first = Str(a) + " -> " + Str(bd) + (wrong_hit ? ": hit not in the point's cell" : ": a miss off the segment");
    }
    EXPECT_EQ(wrong_hits + far_misses + wrong_counts, 0) << "at " << far << " m from the world origin, of 100 rays: " << wrong_hits
                                                         << " hits in the wrong cell, " << far_misses << " rays with misses off the segment, "
                                                         << wrong_counts << " wrong miss counts; first: " << first;
  }
}

// LineOfSight on a map with a single occupied cell X and no inflation: false when the segment
// crosses X (always when fine sampling visits X), true when it stays clear of X. Segments that
// pass within 1e-9 m of X's boundary would be ambiguous and are counted, not judged (none occur).
TEST(OccupancyMapTraversal, LineOfSightMatchesExactCrossingOfASingleObstacle) {
  const double res = 0.1;
  MapOptions o = SmallOptions(res);
  o.inflation_radius_m = 0.0;
  o.extrude_below_occupied = false;  // one obstacle cell, not the unknown column under it
  OccupancyMap map(o);
  ASSERT_TRUE(map.SetRobotPosition(Eigen::Vector3d(0.04, 0.02, 0.03)).ok());
  const Eigen::Vector3f xp(0.637F, 0.412F, 0.263F);
  ASSERT_TRUE(map.InsertStaticPoints(Eigen::Vector3d(-1.21, -0.93, -0.57), {xp}).ok());
  const Cell x = map.CellOf(xp.cast<double>());
  ASSERT_EQ(OccupiedCells(map), std::vector<Cell>{x});
  ASSERT_EQ(map.InflationKernel().size(), 1U);
  const Eigen::Vector3d xc = map.CellCenter(x);
  std::mt19937_64 rng(78);
  int blocked = 0;
  int clear = 0;
  int ambiguous = 0;
  const Eigen::Vector3d e = Eigen::Vector3d::Constant(1e-9);
  for (int i = 0; i < 2000; ++i) {
    Eigen::Vector3d a;
    Eigen::Vector3d b;
    if (i % 2 == 0) {  // short segments around X
      a = xc + Uniform(rng, 0.35);
      b = xc + Uniform(rng, 0.35);
    } else {  // long segments aimed near X
      a = Uniform(rng, Eigen::Vector3d(-1.9, -1.9, -0.95), Eigen::Vector3d(1.9, 1.9, 0.95));
      b = a + (xc + Uniform(rng, 0.08) - a) * 1.3;
    }
    const bool inner = SegmentMeetsBox(a, b, CellLo(x, res) + e, CellHi(x, res) - e);
    const bool outer = SegmentMeetsBox(a, b, CellLo(x, res) - e, CellHi(x, res) + e);
    const bool los = map.LineOfSight(a, b, UnknownIs::kFree);
    if (inner) {
      EXPECT_FALSE(los) << Str(a) << " -> " << Str(b) << " crosses the obstacle";
      ++blocked;
    } else if (!outer) {
      EXPECT_TRUE(los) << Str(a) << " -> " << Str(b) << " stays clear of the obstacle";
      ++clear;
    } else {
      ++ambiguous;
    }
    // Fine sampling visits X -> no line of sight.
    const int steps = static_cast<int>(std::ceil((b - a).norm() / (res / 200.0)));
    bool sampled = false;
    for (int k = 0; k <= steps && !sampled; ++k) sampled = FloorCell(a + (b - a) * (static_cast<double>(k) / steps), res) == x;
    if (sampled) {
      EXPECT_FALSE(los) << "fine sampling visits the obstacle";
    }
  }
  EXPECT_GT(blocked, 300);
  EXPECT_GT(clear, 300);
  EXPECT_EQ(ambiguous, 0);
}

// ---------------------------------------------------------------------------------------------
// 3. Incremental inflation against a from-scratch count.

// Targets switch between present (hit often) and absent (only crossed by rays cut at the range,
// i.e. misses) in blocks of 75 batches, long enough for ~54 misses to clear a saturated cell;
// the robot moves every 15 batches so slabs leave and enter. After every slide and every third
// batch (a counter error persists, so it is still caught) the counters must equal the count
// over the map's own occupied cells.
TEST(OccupancyMapInflation, IncrementalMatchesFromScratchAfterUpdatesClearsAndSlides) {
  MapOptions o = SmallOptions(0.1);
  o.ray_range_m = 2.5;
  OccupancyMap map(o);
  std::mt19937_64 rng(303);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  Eigen::Vector3d robot(0.02, -0.03, 0.04);
  ASSERT_TRUE(map.SetRobotPosition(robot).ok());
  std::vector<Eigen::Vector3d> targets;
  while (targets.size() < 40) {
    const Eigen::Vector3d t = Uniform(rng, Eigen::Vector3d(-1.6, -1.6, -0.8), Eigen::Vector3d(1.6, 1.6, 0.8));
    if (t.norm() > 0.5) targets.push_back(t.cast<float>().cast<double>());
  }
  std::vector<char> present(targets.size(), 0);
  int became_free = 0;
  int became_occupied = 0;
  std::vector<Cell> prev_occupied;
  const auto check = [&](const std::string& when) {
    std::string first;
    const int bad = CheckInflation(map, &first);
    EXPECT_EQ(bad, 0) << when << ": " << first;
    return bad == 0;
  };
  for (int b = 0; b < 450; ++b) {
    if (b % 75 == 0)
      for (char& p : present) p = u01(rng) < 0.5;
    if (b % 15 == 14) {
      robot = (robot + Uniform(rng, 0.6)).cwiseMax(Eigen::Vector3d(-0.8, -0.8, -0.3)).cwiseMin(Eigen::Vector3d(0.8, 0.8, 0.3));
      ASSERT_TRUE(map.SetRobotPosition(robot).ok());
      if (!check("after the move of batch " + std::to_string(b))) return;
    }
    Points points;
    for (std::size_t i = 0; i < targets.size(); ++i) {
      const Eigen::Vector3d d = targets[i] - robot;
      if (present[i] && u01(rng) < 0.5) {
        points.push_back(targets[i].cast<float>());
      } else if (!present[i] && u01(rng) < 0.95) {
        points.push_back((robot + d * (3.0 / d.norm())).cast<float>());  // crosses the target, cut at 2.5 m
      }
    }
    ASSERT_TRUE(map.InsertStaticPoints(robot, points).ok());
    const std::vector<Cell> now = OccupiedCells(map);
    const WindowIndex w(map);
    std::vector<char> is_now(w.size(), 0);
    for (const Cell& c : now) is_now[w(c)] = 1;
    for (const Cell& c : prev_occupied)
      if (w.In(c) && !is_now[w(c)]) ++became_free;
    became_occupied += static_cast<int>(now.size());
    for (const Cell& c : prev_occupied)
      if (w.In(c) && is_now[w(c)]) --became_occupied;
    prev_occupied = now;
    if (b % 3 == 0 && !check("after batch " + std::to_string(b))) return;
  }
  EXPECT_GT(became_free, 20);
  EXPECT_GT(became_occupied, 40);
  EXPECT_GT(map.stats().slides, 10U);
}

// Unseen space under what was seen: an unknown column under an occupied cell is solid (and
// inflated) down to extrude_min_z_m, a cell seen free ends it, and the column's source leaving
// the window top (a slide down) ends it too; with the option off nothing is extruded.
TEST(OccupancyMapExtrusion, UnknownCellsUnderAnOccupiedCellAreSolidUntilSeen) {
  MapOptions o = SmallOptions(0.1);
  o.extrude_min_z_m = -0.3;
  OccupancyMap map(o);
  const Eigen::Vector3d robot(0.05, 0.05, 0.55);
  ASSERT_TRUE(map.SetRobotPosition(robot).ok());  // window z in [-0.5, 1.5)
  // A horizontal ray to a cell at z = 1.05: the cells before it free, it occupied.
  ASSERT_TRUE(map.InsertStaticPoints(Eigen::Vector3d(0.05, 0.05, 1.05), {Eigen::Vector3f(1.05F, 0.05F, 1.05F)}).ok());
  const auto at = [&](double z) { return map.CellOf(Eigen::Vector3d(1.05, 0.05, z)); };
  EXPECT_EQ(map.StaticState(at(1.05)), CellState::kOccupied);
  EXPECT_FALSE(map.StaticExtruded(at(1.05)));
  EXPECT_FALSE(map.StaticExtruded(at(1.15)));  // above: unknown, not solid
  for (double z = 0.95; z > -0.3; z -= 0.1) {
    EXPECT_EQ(map.StaticState(at(z)), CellState::kUnknown) << z;
    EXPECT_TRUE(map.StaticExtruded(at(z))) << z;
    EXPECT_TRUE(map.Blocked(Eigen::Vector3d(1.05, 0.05, z), UnknownIs::kFree)) << z;
  }
  EXPECT_FALSE(map.StaticExtruded(at(-0.35)));  // center below extrude_min_z_m
  EXPECT_TRUE(map.StaticInflated(map.CellOf(Eigen::Vector3d(1.05, 0.25, 0.05)), UnknownIs::kFree));  // 0.2 m beside
  EXPECT_EQ(CheckInflation(map, nullptr), 0);
  // A ray through the column at z = 0.55 sees that cell free: the cells above it stay solid,
  // those below it are unknown and no longer solid.
  ASSERT_TRUE(map.InsertStaticPoints(Eigen::Vector3d(0.05, 0.05, 0.55), {Eigen::Vector3f(1.55F, 0.05F, 0.55F)}).ok());
  EXPECT_EQ(map.StaticState(at(0.55)), CellState::kFree);
  EXPECT_TRUE(map.StaticExtruded(at(0.65)));
  EXPECT_FALSE(map.StaticExtruded(at(0.45)));
  EXPECT_FALSE(map.StaticExtruded(at(-0.25)));
  EXPECT_EQ(CheckInflation(map, nullptr), 0);
  // Down by 0.6 m: the occupied cell leaves at the top, its column is unknown and not solid.
  ASSERT_TRUE(map.SetRobotPosition(Eigen::Vector3d(0.05, 0.05, -0.05)).ok());
  ASSERT_FALSE(map.InWindow(at(1.05)));
  EXPECT_FALSE(map.StaticExtruded(at(0.85)));
  EXPECT_EQ(CheckInflation(map, nullptr), 0);
  // Off: nothing extruded.
  o.extrude_below_occupied = false;
  OccupancyMap off(o);
  ASSERT_TRUE(off.SetRobotPosition(robot).ok());
  ASSERT_TRUE(off.InsertStaticPoints(Eigen::Vector3d(0.05, 0.05, 1.05), {Eigen::Vector3f(1.05F, 0.05F, 1.05F)}).ok());
  EXPECT_FALSE(off.StaticExtruded(off.CellOf(Eigen::Vector3d(1.05, 0.05, 0.95))));
  EXPECT_FALSE(off.Blocked(Eigen::Vector3d(1.05, 0.05, 0.55), UnknownIs::kFree));
  EXPECT_EQ(CheckInflation(off, nullptr), 0);
}

// A window sliding down and up over columns with extruded cells, against the from-scratch
// count after every move (the top cell's source leaving, entering cells under a solid bottom).
TEST(OccupancyMapExtrusion, SlidesUpAndDownKeepTheColumnsConsistent) {
  MapOptions o = SmallOptions(0.1);
  o.extrude_min_z_m = -10.0;
  OccupancyMap map(o);
  std::mt19937_64 rng(4242);
  Eigen::Vector3d robot(0.03, 0.02, 0.04);
  ASSERT_TRUE(map.SetRobotPosition(robot).ok());
  int extruded_seen = 0;
  for (int step = 0; step < 60; ++step) {
    Points pts;
    for (int i = 0; i < 40; ++i) {  // points above the sensor: columns under them stay unknown
      pts.push_back(
          (robot + Uniform(rng, Eigen::Vector3d(-1.5, -1.5, 0.3), Eigen::Vector3d(1.5, 1.5, 0.9))).cast<float>());
    }
    ASSERT_TRUE(map.InsertStaticPoints(robot, pts).ok());
    robot.z() += (step / 10) % 2 == 0 ? -0.35 : 0.35;  // ten moves down, ten up, ...
    robot.x() += 0.05;
    ASSERT_TRUE(map.SetRobotPosition(robot).ok());
    std::string first;
    ASSERT_EQ(CheckInflation(map, &first), 0) << "step " << step << ": " << first;
    WindowIndex(map).ForEach([&](const Cell& c) { extruded_seen += map.StaticExtruded(c) ? 1 : 0; });
  }
  EXPECT_GT(map.stats().slides, 40U);
  EXPECT_GT(extruded_seen, 10000);
}

// The kernel is the ball of inflation_radius_m: every offset k with |k| * resolution <=
// inflation_radius_m (cell centers within d_rad of the occupied cell's center), and nothing else.
// Fixed bug, kept as a regression test: the kernel is built with the integer radius floor(radius / resolution) cells, so when the
// radius is not a multiple of the resolution cells within d_rad are not inflated: at 0.2 m and
// d_rad = 0.3 m the kernel has 7 cells and misses the 12 edge neighbours (0.283 m away); at 0.1 m
// and d_rad = 0.25 m it misses offsets like (2, 1, 0) (0.224 m away). Safety relevant: the planner
// treats those cells as free. (At the default 0.1 m / 0.3 m the two agree.)
TEST(OccupancyMapInflation, KernelIsTheBallOfTheInflationRadius) {
  const std::vector<std::pair<double, double>> cases = {{0.1, 0.3}, {0.1, 0.0}, {0.2, 0.4}, {0.2, 0.3}, {0.1, 0.25}, {0.2, 0.5}};
  for (const auto& [res, radius] : cases) {
    MapOptions o = SmallOptions(res);
    o.inflation_radius_m = radius;
    const OccupancyMap map(o);
    std::unordered_set<std::int64_t> expect;
    const int r = static_cast<int>(std::ceil(radius / res)) + 1;
    for (int x = -r; x <= r; ++x)
      for (int y = -r; y <= r; ++y)
        for (int z = -r; z <= r; ++z)
          if (Eigen::Vector3d(x, y, z).norm() * res <= radius + 1e-9) expect.insert(Key(Cell(x, y, z)));
    std::unordered_set<std::int64_t> got;
    for (const Eigen::Vector3i& k : map.InflationKernel()) got.insert(Key(k));
    EXPECT_EQ(got.size(), map.InflationKernel().size()) << "duplicate offsets";
    EXPECT_EQ(got, expect) << "resolution " << res << " m, radius " << radius << " m: kernel has " << got.size()
                           << " cells, the ball " << expect.size();
  }
}

// ---------------------------------------------------------------------------------------------
// 4. A moving object: ghost trail in the raw static layer, none with the dynamic layer.

struct TrailScene {
  static constexpr int kFrames = 21;  // 10 Hz, 2 s
  const Eigen::Vector3d origin{0.03, 0.02, 0.01};
  const Eigen::Vector3d half{0.15, 0.15, 0.15};
  Eigen::Vector3d ObjectCenter(int frame) const { return {1.0, -1.2 + 0.1 * frame, 0.0}; }
  // The wall at x = 1.75 seen from the origin, without the points the object hides.
  Points Wall(int frame) const {
    Points out;
    const Eigen::Vector3d c = ObjectCenter(frame);
    for (int i = 0; i <= 80; ++i)
      for (int j = 0; j <= 30; ++j) {
        const Eigen::Vector3d p(1.7513, -1.6 + 0.04 * i + 0.0013, -0.6 + 0.04 * j + 0.0017);
        if (!SegmentMeetsBox(origin, p, c - half, c + half)) out.push_back(p.cast<float>());
      }
    return out;
  }
  // The object's face towards the sensor.
  Points Object(int frame) const {
    Points out;
    const Eigen::Vector3d c = ObjectCenter(frame);
    for (int i = 0; i <= 10; ++i)
      for (int j = 0; j <= 10; ++j) out.push_back(Eigen::Vector3d(c.x() - 0.149, c.y() - 0.149 + 0.0298 * i, c.z() - 0.149 + 0.0298 * j).cast<float>());
    return out;
  }
  // Cells the object left at least 0.4 m ago (behind its last position, up to its first).
  bool InTrail(const Eigen::Vector3d& p) const {
    const Eigen::Vector3d last = ObjectCenter(kFrames - 1);
    return p.x() > 0.8 && p.x() < 1.2 && std::abs(p.z()) < 0.2 && p.y() > -1.4 && p.y() < last.y() - half.y() - 0.4;
  }
};

TEST(OccupancyMapDynamic, MovingObjectAsStaticPointsLeavesATrailButNotThroughTheDynamicLayer) {
  const TrailScene scene;
  const MapOptions o = SmallOptions(0.1);
  OccupancyMap raw(o);
  OccupancyMap split(o);
  ASSERT_TRUE(raw.SetRobotPosition(scene.origin).ok());
  ASSERT_TRUE(split.SetRobotPosition(scene.origin).ok());
  const double t0 = 100.0;
  for (int f = 0; f < TrailScene::kFrames; ++f) {
    const double t = t0 + 0.1 * f;
    Points all = scene.Wall(f);
    const Points object = scene.Object(f);
    all.insert(all.end(), object.begin(), object.end());
    ASSERT_TRUE(raw.InsertStaticPoints(scene.origin, all).ok());
    ASSERT_TRUE(split.InsertStaticPoints(scene.origin, scene.Wall(f)).ok());
    TrackedObstacle track;
    track.id = 7;
    track.box.center_W = scene.ObjectCenter(f);
    track.box.half_size = scene.half;
    track.v_W = Eigen::Vector3d(0.0, 1.0, 0.0);
    track.motion = MotionClass::kConstantVelocity;
    track.prediction.t0_s = t;
    track.prediction.coeffs[0] = track.box.center_W;
    track.prediction.coeffs[1] = track.v_W;
    track.last_seen_s = t;
    ASSERT_TRUE(split.UpdateDynamic({track}, t).ok());
  }
  int raw_trail = 0;
  int raw_trail_blocked = 0;
  int split_trail = 0;
  int split_trail_blocked = 0;
  int trail_cells = 0;
  int split_wall = 0;
  WindowIndex(raw).ForEach([&](const Cell& c) {
    const Eigen::Vector3d p = raw.CellCenter(c);
    if (p.x() > 1.7 && p.x() < 1.8 && split.StaticState(c) == CellState::kOccupied) ++split_wall;
    if (!scene.InTrail(p)) return;
    ++trail_cells;
    raw_trail += raw.StaticState(c) == CellState::kOccupied;
    raw_trail_blocked += raw.Blocked(c, UnknownIs::kFree);
    split_trail += split.StaticState(c) == CellState::kOccupied;
    split_trail_blocked += split.Blocked(c, UnknownIs::kFree);
  });
  ASSERT_GT(trail_cells, 100);
  ASSERT_GT(split_wall, 300);  // the background is mapped
  EXPECT_GT(raw_trail, 30) << "the raw layer keeps a ghost trail";
  EXPECT_GT(raw_trail_blocked, raw_trail);
  EXPECT_EQ(split_trail, 0);
  EXPECT_EQ(split_trail_blocked, 0);
  // The object itself is blocked now (through the dynamic layer), ahead of it too.
  const Eigen::Vector3d now = scene.ObjectCenter(TrailScene::kFrames - 1);
  EXPECT_TRUE(split.DynamicOccupied(split.CellOf(now)));
  EXPECT_TRUE(split.Blocked(Eigen::Vector3d(now + Eigen::Vector3d(0.0, 0.5, 0.0)), UnknownIs::kFree));
  EXPECT_FALSE(split.DynamicOccupied(split.CellOf(now - Eigen::Vector3d(0.0, 0.6, 0.0))));
}

// ---------------------------------------------------------------------------------------------
// 5. The dynamic sweep covers every sampled inflated cuboid.

TrackedObstacle MakeTrack(std::uint32_t id, const Eigen::Vector3d& c, const Eigen::Vector3d& v, const Eigen::Vector3d& c2,
                          const Eigen::Vector3d& half, double t0_s) {
  TrackedObstacle t;
  t.id = id;
  t.box.center_W = c;
  t.box.half_size = half;
  t.v_W = v;
  t.prediction.t0_s = t0_s;
  t.prediction.coeffs[0] = c;
  t.prediction.coeffs[1] = v;
  t.prediction.coeffs[2] = c2;
  t.last_seen_s = t0_s;
  return t;
}

// The sampled sweep of a track over [t_now - trail, t_now + H]: centers at 1001 instants and the
// inflated half size half_size + inflation_radius_m + speed_inflation_s * max speed (|v| is
// convex along the horizon, so its maximum is at an end; checked against the samples).
struct SampledSweep {
  std::vector<Eigen::Vector3d> centers;
  Eigen::Vector3d h;
};
SampledSweep Sample(const TrackedObstacle& t, double t_now, const MapOptions& o, double trail = 0.0, int samples = 1000) {
  SampledSweep s;
  const double t_start = t_now - trail;
  const double H = o.horizon_s + trail;
  const double vmax = std::max(t.prediction.Velocity(t_start).norm(), t.prediction.Velocity(t_start + H).norm());
  s.h = t.box.half_size + Eigen::Vector3d::Constant(o.inflation_radius_m + o.speed_inflation_s * vmax);
  for (int i = 0; i <= samples; ++i) {
    const double ti = t_start + H * i / samples;
    EXPECT_LE(t.prediction.Velocity(ti).norm(), vmax + 1e-9);
    s.centers.push_back(t.prediction.Position(ti));
  }
  return s;
}

struct SweepReport {
  int required = 0;  // cells whose box meets a sampled cuboid, in the window
  int missing = 0;   // of those, not marked
  int marked = 0;
  int far = 0;       // marked cells farther than one cell diagonal from every sampled cuboid
  double max_depth_m = 0.0;  // how deep the sampled cuboids reach into the missing cells
  std::string first_missing;
  std::string first_far;
};

// Coverage: every window cell whose closed box meets a sampled inflated cuboid must be marked.
// Tolerance: the cuboid is shrunk by 1e-9 m, so a cell that only touches its boundary (where
// the floating-point rounding of two exact methods may differ) is not required.
SweepReport CheckSweeps(const OccupancyMap& map, const std::vector<SampledSweep>& sweeps) {
  SweepReport r;
  const double res = map.options().resolution_m;
  const WindowIndex w(map);
  std::vector<char> required(w.size(), 0);  // 0 not seen, 1 marked, 2 missing
  for (const SampledSweep& s : sweeps)
    for (const Eigen::Vector3d& c : s.centers) {
      const Eigen::Vector3d lo = c - s.h + Eigen::Vector3d::Constant(1e-9);
      const Eigen::Vector3d hi = c + s.h - Eigen::Vector3d::Constant(1e-9);
      Cell a;
      Cell b;
      for (int k = 0; k < 3; ++k) {
        // Cell i meets [lo, hi] iff i * res <= hi and (i + 1) * res >= lo.
        a[k] = std::max(static_cast<int>(std::ceil(lo[k] / res)) - 1, w.lo[k]);
        b[k] = std::min(static_cast<int>(std::floor(hi[k] / res)), w.lo[k] + w.n[k] - 1);
      }
      for (int x = a.x(); x <= b.x(); ++x)
        for (int y = a.y(); y <= b.y(); ++y)
          for (int z = a.z(); z <= b.z(); ++z) {
            const Cell cell(x, y, z);
            char& flag = required[w(cell)];
            if (flag == 1) continue;
            // How deep the cuboid reaches into the cell (not a boundary-rounding case when > 0).
            const double depth = (CellHi(cell, res).cwiseMin(c + s.h) - CellLo(cell, res).cwiseMax(c - s.h)).minCoeff();
            if (flag == 0) {
              ++r.required;
              flag = map.DynamicOccupied(cell) ? 1 : 2;
              if (flag == 2 && r.missing++ == 0) {
                std::ostringstream m;
                m << "cell " << Str(cell) << " overlaps the cuboid at center " << Str(c) << " by " << depth << " m";
                r.first_missing = m.str();
              }
            }
            if (flag == 2) r.max_depth_m = std::max(r.max_depth_m, depth);
          }
    }
  const double limit = std::sqrt(3.0) * res + 1e-9;
  std::size_t start_sweep = 0;
  std::size_t start_sample = 0;
  w.ForEach([&](const Cell& cell) {
    if (!map.DynamicOccupied(cell)) return;
    ++r.marked;
    const Eigen::Vector3d p = map.CellCenter(cell);
    // Scan the samples starting where the previous cell found one (neighbours share samples).
    bool near = false;
    for (std::size_t n = 0; n < sweeps.size() && !near; ++n) {
      const SampledSweep& s = sweeps[(start_sweep + n) % sweeps.size()];
      const std::size_t m = s.centers.size();
      for (std::size_t i = 0; i < m; ++i) {
        const std::size_t j = (start_sample + i) % m;
        if (DistanceToBox(p, s.centers[j], s.h) <= limit) {
          near = true;
          start_sweep = (start_sweep + n) % sweeps.size();
          start_sample = j;
          break;
        }
      }
    }
    if (!near && r.far++ == 0) r.first_far = "cell " + Str(cell);
  });
  return r;
}

int DynamicCells(const OccupancyMap& map) {
  int n = 0;
  WindowIndex(map).ForEach([&](const Cell& c) { n += map.DynamicOccupied(c); });
  return n;
}

enum class Motion { kConstantVelocity, kFalling, kThrownUp, kCurved };

TrackedObstacle RandomTrack(std::mt19937_64& rng, Motion motion, std::uint32_t id, double t0_s) {
  const Eigen::Vector3d c = Uniform(rng, Eigen::Vector3d(-1.5, -1.5, -0.6), Eigen::Vector3d(1.5, 1.5, 0.3));
  const Eigen::Vector3d half = Uniform(rng, Eigen::Vector3d::Constant(0.05), Eigen::Vector3d::Constant(0.25));
  const Eigen::Vector3d g(0.0, 0.0, -0.5 * 9.81);
  switch (motion) {
    case Motion::kConstantVelocity:
      return MakeTrack(id, c, Uniform(rng, Eigen::Vector3d(-3, -3, -1), Eigen::Vector3d(3, 3, 1)), Eigen::Vector3d::Zero(), half, t0_s);
    case Motion::kFalling:  // descending over the whole horizon (vz <= 0 at t0, before t_now)
      return MakeTrack(id, c, Uniform(rng, Eigen::Vector3d(-2, -2, -2), Eigen::Vector3d(2, 2, 0)), g, half, t0_s);
    case Motion::kThrownUp:  // still rising at t_now = t0 + 0.2: the apex is inside the horizon (and the window)
      return MakeTrack(id, Eigen::Vector3d(c.x(), c.y(), c.z() - 0.35), Uniform(rng, Eigen::Vector3d(-1.5, -1.5, 3.0), Eigen::Vector3d(1.5, 1.5, 4.5)), g, half, t0_s);
    case Motion::kCurved:
      return MakeTrack(id, c, Uniform(rng, Eigen::Vector3d(-2, -2, -0.5), Eigen::Vector3d(2, 2, 0.5)),
                       Uniform(rng, Eigen::Vector3d(-3, -3, 0), Eigen::Vector3d(3, 3, 0)), half, t0_s);
  }
  return {};
}

// One track at a time on the same map (so stale marks of the previous update would show as
// far cells), then all tracks together, then both ways of clearing. The tracks are fitted at
// t0 and seen at t_now, or (`unseen`) last seen at t0, 0.2 s before t_now: then their sweeps
// start unseen_trail_s before t_now.
void CheckRandomSweeps(Motion motion, std::uint64_t seed, int tracks, bool unseen = false) {
  MapOptions o = SmallOptions(0.1);
  o.speed_inflation_s = 0.04;  // makes an error in the speed term visible (0.04 s * 4 m/s = 1.6 cells)
  o.inflation_radius_m = 0.2;
  OccupancyMap map(o);
  ASSERT_TRUE(map.SetRobotPosition(Eigen::Vector3d(0.04, 0.02, 0.03)).ok());
  std::mt19937_64 rng(seed);
  const double t0 = 50.0;
  const double t_now = t0 + 0.2;  // the prediction is re-expanded about t_now
  std::vector<TrackedObstacle> all;
  std::vector<SampledSweep> all_sweeps;
  int total_missing = 0;
  int rewrites = 0;
  double max_rewrite = 0.0;
  for (int i = 0; i < tracks; ++i) {
    TrackedObstacle t = RandomTrack(rng, motion, static_cast<std::uint32_t>(i + 1), t0);
    if (!unseen) t.last_seen_s = t_now;
    ASSERT_TRUE(map.UpdateDynamic({t}, t_now).ok());
    const SampledSweep s = Sample(t, t_now, o, unseen ? o.unseen_trail_s : 0.0);
    const SweepReport r = CheckSweeps(map, {s});
    EXPECT_EQ(r.missing, 0) << "track " << i << " (c " << Str(t.prediction.coeffs[0]) << ", v " << Str(t.prediction.coeffs[1]) << ", a/2 "
                            << Str(t.prediction.coeffs[2]) << "): " << r.missing << " of " << r.required
                            << " covered cells not marked (the cuboid reaches up to " << r.max_depth_m << " m into them); first: " << r.first_missing;
    EXPECT_EQ(r.far, 0) << "track " << i << ": " << r.far << " of " << r.marked << " marked cells far from the sweep; first: " << r.first_far;
    // One track writes every cell once: the marks counted by the stats are the marked cells.
    if (static_cast<int>(map.stats().dynamic_cells) != r.marked) {
      ++rewrites;
      max_rewrite = std::max(max_rewrite, static_cast<double>(map.stats().dynamic_cells) / std::max(r.marked, 1));
    }
    total_missing += r.missing;
    all.push_back(t);
    all_sweeps.push_back(s);
  }
  ASSERT_TRUE(map.UpdateDynamic(all, t_now).ok());
  const SweepReport r = CheckSweeps(map, all_sweeps);
  EXPECT_GT(r.required, 1000);
  EXPECT_EQ(r.missing, 0) << "all tracks: first " << r.first_missing;
  EXPECT_EQ(r.far, 0) << "all tracks: first " << r.first_far;
  if (total_missing > 0) ADD_FAILURE() << total_missing << " required cells missing over the single-track updates";
  EXPECT_EQ(rewrites, 0) << "tracks whose update wrote cells more than once (stats().dynamic_cells up to " << max_rewrite
                         << " x the marked cells)";
  ASSERT_TRUE(map.UpdateDynamic({}, t_now).ok());
  EXPECT_EQ(DynamicCells(map), 0);
  ASSERT_TRUE(map.UpdateDynamic(all, t_now).ok());
  ASSERT_GT(DynamicCells(map), 0);
  map.ClearDynamic();
  EXPECT_EQ(DynamicCells(map), 0);
}

TEST(OccupancyMapDynamic, SweepCoversConstantVelocityTracks) { CheckRandomSweeps(Motion::kConstantVelocity, 501, 20); }

TEST(OccupancyMapDynamic, SweepCoversFallingTracks) { CheckRandomSweeps(Motion::kFalling, 502, 20); }

// Fixed bug, kept as a regression test: for a track that is still rising at t_now (a thrown ball), the sweep's z range is clipped
// to the bounding box of the positions at s = 0 and s = H only (lo/hi in MarkSweep are built from
// pos(0) and pos(H)), so the cells around the apex of the parabola are never marked, although
// the per-column z range computed below does include the vertex. The deterministic case: center
// (0.5, 0, -0.5), v (0.5, 0, 3), a/2 (0, 0, -4.905): the apex z = -0.04 m is above max(z(0),
// z(H)) = -0.5 m, and the cells between z = 0.1 and 0.47 m above the apex are left free.
TEST(OccupancyMapDynamic, SweepCoversTheApexOfAThrownTrack) {
  MapOptions o = SmallOptions(0.1);
  OccupancyMap map(o);
  ASSERT_TRUE(map.SetRobotPosition(Eigen::Vector3d(0.04, 0.02, 0.03)).ok());
  const TrackedObstacle ball = MakeTrack(1, Eigen::Vector3d(0.5, 0.0, -0.5), Eigen::Vector3d(0.5, 0.0, 3.0), Eigen::Vector3d(0, 0, -4.905),
                                         Eigen::Vector3d::Constant(0.1), 10.0);
  ASSERT_TRUE(map.UpdateDynamic({ball}, 10.0).ok());
  const SweepReport r = CheckSweeps(map, {Sample(ball, 10.0, o)});
  EXPECT_EQ(r.missing, 0) << r.missing << " of " << r.required << " covered cells not marked (the cuboid reaches up to " << r.max_depth_m
                          << " m into them); first: " << r.first_missing;
  EXPECT_EQ(r.far, 0) << r.first_far;
  const Eigen::Vector3d apex = ball.prediction.Position(10.0 + 3.0 / (2.0 * 4.905));
  EXPECT_TRUE(map.DynamicOccupied(map.CellOf(apex))) << "apex " << Str(apex);
  EXPECT_TRUE(map.DynamicOccupied(map.CellOf(apex + Eigen::Vector3d(0.0, 0.0, 0.3))));
  CheckRandomSweeps(Motion::kThrownUp, 503, 12);
}

// Fixed bug, kept as a regression test: for a curved horizontal prediction (coeffs[2] with an x or y term) MarkSweep does not do
// the exact sweep the header promises: it marks the cells of the cuboid at discrete instants (one
// per half cell of travel). Between two instants the cuboid's corner enters a cell diagonal to
// both sampled footprints (its x face has crossed a cell boundary while its y face has not yet),
// and that cell is never marked: the sweep has gaps at the corners of the footprint (the
// cuboid reaches up to ~7 mm into cells that stay free; 140 cells over 15 random tracks). It also
// writes each cell once per instant rather than once per track: stats().dynamic_cells and the
// runs kept for clearing are up to ~75 times the marked cells, so clearing and memory follow the
// writes, not the marked cells (spec 30 asks for the latter).
TEST(OccupancyMapDynamic, SweepCoversCurvedTracks) { CheckRandomSweeps(Motion::kCurved, 504, 15); }

// A track unseen for 0.2 s (out of view: a reciprocating obstacle may have turned there) is
// swept from unseen_trail_s before now, exactly; a seen one is not.
TEST(OccupancyMapDynamic, AnUnseenTrackIsSweptOverItsTrailToo) {
  CheckRandomSweeps(Motion::kConstantVelocity, 505, 20, true);
  CheckRandomSweeps(Motion::kCurved, 506, 15, true);
  MapOptions o = SmallOptions(0.1);
  OccupancyMap map(o);
  ASSERT_TRUE(map.SetRobotPosition(Eigen::Vector3d(0.04, 0.02, 0.03)).ok());
  const double t_now = 20.0;
  TrackedObstacle t = MakeTrack(1, Eigen::Vector3d(1.0, 0.0, 0.0), Eigen::Vector3d(2.0, 0.0, 0.0), Eigen::Vector3d::Zero(),
                                Eigen::Vector3d::Constant(0.1), t_now);
  const Eigen::Vector3d behind(-0.6, 0.0, 0.0);  // where it was 0.8 s ago: inside the 1 s trail
  for (const double unseen : {0.0, 0.04, 0.06, 0.5}) {
    t.last_seen_s = t_now - unseen;
    ASSERT_TRUE(map.UpdateDynamic({t}, t_now).ok());
    EXPECT_TRUE(map.DynamicOccupied(map.CellOf(Eigen::Vector3d(1.8, 0.0, 0.0)))) << "ahead, unseen " << unseen;
    EXPECT_EQ(map.DynamicOccupied(map.CellOf(behind)), unseen > o.unseen_after_s) << "behind, unseen " << unseen;
  }
  o.unseen_trail_s = 0.0;
  OccupancyMap off(o);
  ASSERT_TRUE(off.SetRobotPosition(Eigen::Vector3d(0.04, 0.02, 0.03)).ok());
  ASSERT_TRUE(off.UpdateDynamic({t}, t_now).ok());
  EXPECT_FALSE(off.DynamicOccupied(off.CellOf(behind))) << "trail off";
}

// ---------------------------------------------------------------------------------------------
// 6. Sliding resets exactly the slabs that leave.

struct Snapshot {
  CellState state;
  double p;
  bool dynamic;
};

void Fill(OccupancyMap& map, const Eigen::Vector3d& robot, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  const Eigen::Vector3d half = 0.5 * map.options().window_size_m - Eigen::Vector3d::Constant(0.05);
  for (int b = 0; b < 30; ++b) {
    Points points;
    for (int i = 0; i < 40; ++i) points.push_back((robot + Uniform(rng, -half, half)).cast<float>());
    ASSERT_TRUE(map.InsertStaticPoints(robot, points).ok());
  }
  const TrackedObstacle t = MakeTrack(1, robot + Eigen::Vector3d(1.2, -1.0, 0.2), Eigen::Vector3d(-1.0, 0.5, 0.0), Eigen::Vector3d::Zero(),
                                      Eigen::Vector3d(0.2, 0.3, 0.2), 0.0);
  ASSERT_TRUE(map.UpdateDynamic({t}, 0.0).ok());
}

std::unordered_map<std::int64_t, Snapshot> Snap(const OccupancyMap& map) {
  std::unordered_map<std::int64_t, Snapshot> out;
  WindowIndex(map).ForEach(
      [&](const Cell& c) { out[Key(c)] = Snapshot{map.StaticState(c), map.StaticProbability(c), map.DynamicOccupied(c)}; });
  return out;
}

// Compares the window with a snapshot: cells in `kept` keep their snapshot, every other cell is
// new (unknown, p 0.5, not dynamic); inflation equals the from-scratch count (for a new cell that
// is the count of kept occupied cells within the kernel, zero when none is).
struct SlideReport {
  int kept = 0;
  int kept_known = 0;
  int fresh = 0;
  int fresh_inflated = 0;
  int bad = 0;
  std::string first;
};
SlideReport CheckAfterSlide(const OccupancyMap& map, const std::unordered_map<std::int64_t, Snapshot>& snap, const WindowIndex& kept) {
  SlideReport r;
  const WindowIndex w(map);
  const std::vector<int> inflation = InflationFromScratch(w, SolidCells(map), map.InflationKernel());
  w.ForEach([&](const Cell& c) {
    const CellState s = map.StaticState(c);
    const double p = map.StaticProbability(c);
    const bool d = map.DynamicOccupied(c);
    bool ok = map.InflationCount(c) == inflation[w(c)];
    if (kept.In(c)) {
      const Snapshot& e = snap.at(Key(c));
      ok = ok && s == e.state && std::abs(p - e.p) < 1e-12 && d == e.dynamic;
      ++r.kept;
      r.kept_known += s != CellState::kUnknown;
    } else {
      ok = ok && s == CellState::kUnknown && p == 0.5 && !d;
      ++r.fresh;
      r.fresh_inflated += inflation[w(c)] > 0;
      if (inflation[w(c)] == 0) ok = ok && map.InflationCount(c) == 0;
    }
    if (!ok && r.bad++ == 0) {
      std::ostringstream m;
      m << "cell " << Str(c) << (kept.In(c) ? " (kept)" : " (new)") << ": state " << Str(s) << ", p " << p << ", dynamic " << d << ", inflation "
        << map.InflationCount(c) << " expected " << inflation[w(c)];
      r.first = m.str();
    }
  });
  return r;
}

WindowIndex Overlap(const WindowIndex& a, const WindowIndex& b) {
  Cell lo = a.lo.cwiseMax(b.lo);
  Cell hi = (a.lo + a.n).cwiseMin(b.lo + b.n);
  return WindowIndex(lo, (hi - lo).cwiseMax(0));
}

TEST(OccupancyMapWindow, SlidingResetsExactlyTheSlabsThatLeave) {
  MapOptions o = SmallOptions(0.2);
  o.inflation_radius_m = 0.4;
  const std::vector<Eigen::Vector3i> shifts = {{3, 0, 0}, {0, -4, 0}, {0, 0, 2}, {-2, 3, -1}, {5, 5, 4}, {30, 0, 0}, {-1, -25, 3}};
  int kept_known = 0;
  int fresh_inflated = 0;
  for (const Eigen::Vector3i& shift : shifts) {
    SCOPED_TRACE("shift " + Str(shift));
    OccupancyMap map(o);
    const Eigen::Vector3d robot(0.07, 0.05, 0.09);
    ASSERT_TRUE(map.SetRobotPosition(robot).ok());
    Fill(map, robot, 600 + static_cast<std::uint64_t>(shift.sum() + 100));
    ASSERT_GT(DynamicCells(map), 0);
    ASSERT_EQ(CheckInflation(map, nullptr), 0);
    const WindowIndex w0(map);
    const auto snap0 = Snap(map);
    // Go: the robot moves by `shift` cells (well beyond the 0.3 m threshold).
    const Eigen::Vector3d moved = map.CellCenter(map.CellOf(robot) + shift) + Eigen::Vector3d(0.01, -0.02, 0.03);
    ASSERT_TRUE(map.SetRobotPosition(moved).ok());
    ASSERT_EQ(map.window_min(), w0.lo + shift);
    const WindowIndex w1(map);
    const SlideReport go = CheckAfterSlide(map, snap0, Overlap(w0, w1));
    EXPECT_EQ(go.bad, 0) << go.first;
    kept_known += go.kept_known;
    fresh_inflated += go.fresh_inflated;
    for (int corner = 0; corner < 8; ++corner) {
      // Corners of the old window that left are unknown (outside the window).
      Cell c = w0.lo;
      for (int k = 0; k < 3; ++k)
        if (corner & (1 << k)) c[k] += w0.n[k] - 1;
      if (!w1.In(c)) {
        EXPECT_EQ(map.StaticState(c), CellState::kUnknown);
        EXPECT_EQ(map.StaticProbability(c), 0.5);
        EXPECT_EQ(map.InflationCount(c), 0);
        EXPECT_FALSE(map.DynamicOccupied(c));
      }
    }
    // Come back: cells that left and return are unknown, the rest kept what they had.
    const auto snap1 = Snap(map);
    ASSERT_TRUE(map.SetRobotPosition(robot).ok());
    ASSERT_EQ(map.window_min(), w0.lo);
    const SlideReport back = CheckAfterSlide(map, snap1, Overlap(w0, w1));
    EXPECT_EQ(back.bad, 0) << back.first;
    EXPECT_EQ(back.fresh, static_cast<int>(w0.size()) - go.kept);
    map.ClearDynamic();
    EXPECT_EQ(DynamicCells(map), 0);
  }
  EXPECT_GT(kept_known, 1000);
  EXPECT_GT(fresh_inflated, 10);  // new cells next to kept obstacles are inflated at once
}

// First placement centers the window on the robot's cell; a move within the threshold does not
// slide; a move beyond it jumps to robot cell - N/2.
TEST(OccupancyMapWindow, PlacementAndSlideThreshold) {
  OccupancyMap map(SmallOptions(0.1));
  const Eigen::Vector3d p(3.217, -5.861, 1.433);
  ASSERT_TRUE(map.SetRobotPosition(p).ok());
  EXPECT_EQ(map.window_min(), FloorCell(p, 0.1) - Cell(20, 20, 10));
  const Cell w0 = map.window_min();
  const Eigen::Vector3d center = Center(w0 + Cell(20, 20, 10), 0.1);
  ASSERT_TRUE(map.SetRobotPosition(center + Eigen::Vector3d(0.29, 0.0, 0.0)).ok());
  EXPECT_EQ(map.window_min(), w0);
  ASSERT_TRUE(map.SetRobotPosition(center + Eigen::Vector3d(0.0, -0.2, 0.2)).ok());  // 0.283 m
  EXPECT_EQ(map.window_min(), w0);
  const Eigen::Vector3d beyond = center + Eigen::Vector3d(0.0, -0.22, 0.22);  // 0.311 m
  ASSERT_TRUE(map.SetRobotPosition(beyond).ok());
  EXPECT_EQ(map.window_min(), FloorCell(beyond, 0.1) - Cell(20, 20, 10));
  EXPECT_NE(map.window_min(), w0);
}

// ---------------------------------------------------------------------------------------------
// 7. Queries.

// A map with a wall patch at x = 1.0 m seen from the origin (free space in front of it, unknown
// elsewhere) and one dynamic track.
struct QueryScene {
  MapOptions o = SmallOptions(0.1);
  OccupancyMap map{o};
  const Eigen::Vector3d origin{0.013, 0.027, 0.031};
  QueryScene() {
    EXPECT_TRUE(map.SetRobotPosition(origin).ok());
    Points wall;
    for (int i = 0; i <= 40; ++i)
      for (int j = 0; j <= 24; ++j) wall.push_back(Eigen::Vector3f(1.0371F, -0.5F + 0.025F * i + 0.0013F, -0.3F + 0.025F * j + 0.0011F));
    for (int b = 0; b < 3; ++b) EXPECT_TRUE(map.InsertStaticPoints(origin, wall).ok());
    // Clutter in x > 0.2, y < -0.9 (clear of the line-of-sight cases below).
    std::mt19937_64 rng(17);
    Points clutter;
    for (int i = 0; i < 400; ++i) clutter.push_back(Uniform(rng, Eigen::Vector3d(0.2, -1.95, -0.95), Eigen::Vector3d(1.95, -0.9, 0.95)).cast<float>());
    for (int b = 0; b < 2; ++b) EXPECT_TRUE(map.InsertStaticPoints(origin, clutter).ok());
    const TrackedObstacle t = MakeTrack(3, Eigen::Vector3d(-1.0, 1.0, 0.0), Eigen::Vector3d(0.0, -0.5, 0.0), Eigen::Vector3d::Zero(),
                                        Eigen::Vector3d::Constant(0.1), 0.0);
    EXPECT_TRUE(map.UpdateDynamic({t}, 0.0).ok());
  }
};

TEST(OccupancyMapQueries, BlockedIsStaticInflatedOrDynamicWithBothUnknownRules) {
  QueryScene s;
  const OccupancyMap& m = s.map;
  int counts[3] = {0, 0, 0};
  int dynamic = 0;
  int bad = 0;
  std::string first;
  WindowIndex(m).ForEach([&](const Cell& c) {
    const CellState st = m.StaticState(c);
    ++counts[static_cast<int>(st)];
    dynamic += m.DynamicOccupied(c);
    const bool inflated = m.InflationCount(c) > 0;
    for (const UnknownIs u : {UnknownIs::kFree, UnknownIs::kOccupied}) {
      const bool unknown_blocks = u == UnknownIs::kOccupied && st == CellState::kUnknown;
      const bool static_occ = st == CellState::kOccupied || unknown_blocks;
      const bool static_inf = inflated || unknown_blocks;
      const bool blocked = static_inf || m.DynamicOccupied(c);
      const bool ok = m.StaticOccupied(c, u) == static_occ && m.StaticInflated(c, u) == static_inf && m.Blocked(c, u) == blocked &&
                      m.Blocked(m.CellCenter(c), u) == blocked && (st != CellState::kOccupied || inflated);
      if (!ok && bad++ == 0) first = "cell " + Str(c);
    }
  });
  EXPECT_EQ(bad, 0) << first;
  EXPECT_GT(counts[static_cast<int>(CellState::kUnknown)], 1000);
  EXPECT_GT(counts[static_cast<int>(CellState::kFree)], 500);
  EXPECT_GT(counts[static_cast<int>(CellState::kOccupied)], 300);
  EXPECT_GT(dynamic, 50);
  // An unknown, uninflated, non-dynamic cell; and cells outside the window.
  const Cell unknown = m.CellOf(Eigen::Vector3d(-1.5, -1.5, -0.8));
  ASSERT_EQ(m.StaticState(unknown), CellState::kUnknown);
  ASSERT_EQ(m.InflationCount(unknown), 0);
  ASSERT_FALSE(m.DynamicOccupied(unknown));
  EXPECT_TRUE(m.Blocked(unknown, UnknownIs::kOccupied));
  EXPECT_FALSE(m.Blocked(unknown, UnknownIs::kFree));
  for (const Eigen::Vector3d& p : {Eigen::Vector3d(2.2, 0, 0), Eigen::Vector3d(0, -2.3, 0), Eigen::Vector3d(0, 0, 1.2), Eigen::Vector3d(50, 50, 50)}) {
    const Cell c = m.CellOf(p);
    ASSERT_FALSE(m.InWindow(c)) << Str(p);
    EXPECT_EQ(m.StaticState(c), CellState::kUnknown);
    EXPECT_EQ(m.StaticProbability(c), 0.5);
    EXPECT_EQ(m.InflationCount(c), 0);
    EXPECT_FALSE(m.DynamicOccupied(c));
    EXPECT_TRUE(m.Blocked(p, UnknownIs::kOccupied)) << Str(p);
    EXPECT_FALSE(m.Blocked(p, UnknownIs::kFree)) << Str(p);
    EXPECT_TRUE(m.StaticOccupied(c, UnknownIs::kOccupied));
    EXPECT_FALSE(m.StaticOccupied(c, UnknownIs::kFree));
  }
}

// The semantics checked: the centers of the occupied cells that meet the box [lo, hi] (the cell
// of lo to the cell of hi per axis), clipped to the window. A cell partly inside the box is
// included (the conservative choice for a corridor), so a center may lie up to half a cell
// outside the box; every occupied center strictly inside the box is always included.
TEST(OccupancyMapQueries, StaticOccupiedPointsMatchesBruteForce) {
  QueryScene s;
  const OccupancyMap& m = s.map;
  const double res = m.options().resolution_m;
  const std::vector<Cell> occupied = SolidCells(m);  // the occupied cells and the extruded ones
  ASSERT_GT(occupied.size(), 300U);
  ASSERT_GT(occupied.size(), OccupiedCells(m).size());
  std::mt19937_64 rng(707);
  std::vector<Eigen::Vector3d> out;
  int nonempty = 0;
  for (int i = 0; i < 60; ++i) {
    Eigen::Vector3d lo = Uniform(rng, Eigen::Vector3d(-0.5, -2.5, -1.3), Eigen::Vector3d(1.8, 0.6, 0.6));
    Eigen::Vector3d hi = lo + Uniform(rng, Eigen::Vector3d::Constant(0.05), Eigen::Vector3d(1.2, 1.2, 1.0));
    if (i == 0) {  // everything
      lo = Eigen::Vector3d::Constant(-100.0);
      hi = Eigen::Vector3d::Constant(100.0);
    }
    if (i == 1) std::swap(lo, hi);  // an inverted box is empty
    m.StaticOccupiedPoints(lo, hi, out);
    std::vector<std::int64_t> got;
    for (const Eigen::Vector3d& p : out) {
      const Cell c = FloorCell(p, res);
      EXPECT_LT((p - Center(c, res)).norm(), 1e-9) << "not a cell center: " << Str(p);
      got.push_back(Key(c));
    }
    std::vector<std::int64_t> expect;
    int strictly_inside = 0;
    for (const Cell& c : occupied) {
      const Eigen::Vector3d clo = CellLo(c, res);
      const Eigen::Vector3d chi = CellHi(c, res);
      const bool meets = (clo.array() <= hi.array()).all() && (chi.array() > lo.array()).all();
      if (meets) expect.push_back(Key(c));
      const Eigen::Vector3d cc = Center(c, res);
      if ((cc.array() >= lo.array()).all() && (cc.array() <= hi.array()).all()) {
        ++strictly_inside;
        EXPECT_NE(std::find(got.begin(), got.end(), Key(c)), got.end()) << "missing center " << Str(cc);
      }
    }
    std::sort(got.begin(), got.end());
    std::sort(expect.begin(), expect.end());
    EXPECT_EQ(std::adjacent_find(got.begin(), got.end()), got.end()) << "duplicates";
    EXPECT_EQ(got, expect) << "box " << Str(lo) << " - " << Str(hi);
    nonempty += !expect.empty() && strictly_inside > 0;
    if (i == 0) {
      EXPECT_EQ(got.size(), occupied.size());
    }
    if (i == 1) {
      EXPECT_TRUE(out.empty());
    }
  }
  EXPECT_GT(nonempty, 20);
}

TEST(OccupancyMapQueries, LineOfSight) {
  QueryScene s;
  const OccupancyMap& m = s.map;
  const Eigen::Vector3d o = s.origin;
  // One of the wall points, exactly as the map saw it.
  const Eigen::Vector3d wall_point = Eigen::Vector3f(1.0371F, -0.5F + 0.025F * 21 + 0.0013F, -0.3F + 0.025F * 13 + 0.0011F).cast<double>();
  // Along a mapped ray, stopping 0.4 m before the wall: known free, not inflated.
  const Eigen::Vector3d before = o + (wall_point - o) * 0.6;
  EXPECT_TRUE(m.LineOfSight(o, before, UnknownIs::kFree));
  EXPECT_TRUE(m.LineOfSight(o, before, UnknownIs::kOccupied));
  // Into the inflation band in front of the wall (inflated, not occupied): blocked.
  const Eigen::Vector3d band = o + (wall_point - o) * 0.78;
  ASSERT_NE(m.StaticState(m.CellOf(band)), CellState::kOccupied);
  ASSERT_TRUE(m.StaticInflated(m.CellOf(band), UnknownIs::kFree));
  EXPECT_FALSE(m.LineOfSight(o, band, UnknownIs::kFree));
  // Through the wall, and beside it within the inflation radius.
  EXPECT_FALSE(m.LineOfSight(o, Eigen::Vector3d(1.6, 0.1, 0.05), UnknownIs::kFree));
  EXPECT_FALSE(m.LineOfSight(Eigen::Vector3d(1.05, 0.72, -0.63), Eigen::Vector3d(1.05, 0.72, 0.63), UnknownIs::kFree));
  // Far from everything: free when unknown is free, blocked when unknown is occupied.
  const Eigen::Vector3d a(-1.43, -1.61, -0.71);
  const Eigen::Vector3d b(-0.21, -1.37, 0.52);
  EXPECT_TRUE(m.LineOfSight(a, b, UnknownIs::kFree));
  EXPECT_FALSE(m.LineOfSight(a, b, UnknownIs::kOccupied));
  // Through the dynamic track only.
  EXPECT_FALSE(m.LineOfSight(Eigen::Vector3d(-1.7, 0.7, 0.02), Eigen::Vector3d(-0.3, 0.7, 0.02), UnknownIs::kFree));
  // Leaving the window: unknown outside.
  EXPECT_TRUE(m.LineOfSight(a, Eigen::Vector3d(-3.1, -1.5, -0.7), UnknownIs::kFree));
  EXPECT_FALSE(m.LineOfSight(a, Eigen::Vector3d(-3.1, -1.5, -0.7), UnknownIs::kOccupied));
}

// ---------------------------------------------------------------------------------------------
// 8. Bad inputs.

bool Mentions(const Status& s, const std::string& word) { return !s.ok() && s.message().find(word) != std::string::npos; }

TEST(OccupancyMapErrors, InvalidOptionsThrowAndValidateNamesTheField) {
  struct Case {
    std::string field;
    MapOptions o;
  };
  std::vector<Case> cases;
  const auto add = [&](const std::string& field, auto&& edit) {
    MapOptions o;
    edit(o);
    cases.push_back({field, o});
  };
  add("resolution_m", [](MapOptions& o) { o.resolution_m = 0.0; });
  add("resolution_m", [](MapOptions& o) { o.resolution_m = kNaN; });
  add("resolution_m", [](MapOptions& o) { o.resolution_m = -0.1; });
  add("p_occ", [](MapOptions& o) { o.p_occ = 0.4; });
  add("p_hit", [](MapOptions& o) { o.p_hit = 0.3; });
  add("p_miss", [](MapOptions& o) { o.p_miss = 0.6; });
  add("p_free", [](MapOptions& o) { o.p_free = kNaN; });
  add("p_min", [](MapOptions& o) { o.p_min = 0.6; });
  add("p_max", [](MapOptions& o) { o.p_max = 0.3; });
  add("window_size_m", [](MapOptions& o) { o.window_size_m = Eigen::Vector3d(1000.0, 1000.0, 30.0); });  // 3e10 cells
  add("window_size_m", [](MapOptions& o) { o.window_size_m = Eigen::Vector3d(kInf, 10.0, 10.0); });
  add("window_size_m", [](MapOptions& o) { o.window_size_m = Eigen::Vector3d(0.0, 10.0, 10.0); });
  add("inflation_radius_m", [](MapOptions& o) { o.inflation_radius_m = -0.1; });
  add("speed_inflation_s", [](MapOptions& o) { o.speed_inflation_s = kNaN; });
  add("horizon_s", [](MapOptions& o) { o.horizon_s = -1.0; });
  add("slide_threshold_m", [](MapOptions& o) { o.slide_threshold_m = 0.0; });
  add("ray_range_m", [](MapOptions& o) { o.ray_range_m = kInf; });
  add("far_hit_range_m", [](MapOptions& o) { o.far_hit_range_m = -1.0; });
  add("far_hit_range_m", [](MapOptions& o) { o.far_hit_range_m = kNaN; });
  for (const Case& c : cases) {
    const Status s = c.o.Validate();
    EXPECT_TRUE(Mentions(s, c.field)) << c.field << ": " << s.message();
    bool threw = false;
    try {
      const OccupancyMap m(c.o);
    } catch (const Error& e) {
      threw = true;
      EXPECT_NE(std::string(e.what()).find(c.field), std::string::npos) << e.what();
    }
    EXPECT_TRUE(threw) << c.field;
  }
  EXPECT_TRUE(MapOptions{}.Validate().ok());
  EXPECT_TRUE(SmallOptions(0.2).Validate().ok());
}

TEST(OccupancyMapErrors, UpdatesBeforeSetRobotPositionAreRefused) {
  OccupancyMap map(SmallOptions(0.1));
  EXPECT_TRUE(Mentions(map.InsertStaticPoints(Eigen::Vector3d::Zero(), {Eigen::Vector3f(1.0F, 0.0F, 0.0F)}), "SetRobotPosition"));
  const TrackedObstacle t = MakeTrack(1, Eigen::Vector3d(1, 0, 0), Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero(), Eigen::Vector3d::Constant(0.1), 0.0);
  EXPECT_TRUE(Mentions(map.UpdateDynamic({t}, 0.0), "SetRobotPosition"));
  EXPECT_EQ(DynamicCells(map), 0);
  EXPECT_TRUE(OccupiedCells(map).empty());
}

TEST(OccupancyMapErrors, BadRobotPositionsAreRefusedAndChangeNothing) {
  OccupancyMap map(SmallOptions(0.1));
  EXPECT_TRUE(Mentions(map.SetRobotPosition(Eigen::Vector3d(kNaN, 0, 0)), "not finite"));
  EXPECT_TRUE(Mentions(map.SetRobotPosition(Eigen::Vector3d(0, kInf, 0)), "not finite"));
  EXPECT_TRUE(Mentions(map.SetRobotPosition(Eigen::Vector3d(0, 0, -2e6)), "1e6"));
  ASSERT_TRUE(map.SetRobotPosition(Eigen::Vector3d(0.5, 0.5, 0.5)).ok());
  const Cell w = map.window_min();
  EXPECT_TRUE(Mentions(map.SetRobotPosition(Eigen::Vector3d(kNaN, kNaN, kNaN)), "robot position"));
  EXPECT_TRUE(Mentions(map.SetRobotPosition(Eigen::Vector3d(3e6, 0, 0)), "robot position"));
  EXPECT_EQ(map.window_min(), w);
}

// Fixed bug (minor, contract mismatch), kept as a regression test: the header says SetRobotPosition refuses a position "farther
// than 1e6 m from the world origin", but the code tests the largest coordinate (|p|_inf), so
// (8e5, 8e5, 0), 1.13e6 m from the origin, is accepted.
TEST(OccupancyMapErrors, RobotFartherThan1e6mFromTheOriginIsRefused) {
  OccupancyMap map(SmallOptions(0.1));
  const Eigen::Vector3d p(8e5, 8e5, 0.0);
  ASSERT_GT(p.norm(), 1e6);
  EXPECT_FALSE(map.SetRobotPosition(p).ok()) << "a robot " << p.norm() << " m from the origin";
}

TEST(OccupancyMapErrors, BadPointBatchesAreRefusedAndChangeNothing) {
  OccupancyMap map(SmallOptions(0.1));
  ASSERT_TRUE(map.SetRobotPosition(Eigen::Vector3d(0.05, 0.05, 0.05)).ok());
  const Eigen::Vector3d origin(0.07, 0.03, 0.02);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const float inf = std::numeric_limits<float>::infinity();
  const Points good = {Eigen::Vector3f(1.03F, 0.21F, 0.11F), Eigen::Vector3f(-0.73F, 0.41F, -0.31F)};
  Points with_nan = good;
  with_nan.push_back(Eigen::Vector3f(0.5F, nan, 0.2F));
  with_nan.push_back(Eigen::Vector3f(0.3F, 0.2F, 0.1F));
  const Status s = map.InsertStaticPoints(origin, with_nan);
  EXPECT_TRUE(Mentions(s, "point 2")) << s.message();
  EXPECT_TRUE(Mentions(s, "not finite")) << s.message();
  EXPECT_TRUE(Mentions(map.InsertStaticPoints(origin, {Eigen::Vector3f(inf, 0.0F, 0.0F)}), "not finite"));
  // Nothing was written by the refused batches.
  int known = 0;
  WindowIndex(map).ForEach([&](const Cell& c) { known += map.StaticState(c) != CellState::kUnknown; });
  EXPECT_EQ(known, 0);
  EXPECT_TRUE(Mentions(map.InsertStaticPoints(Eigen::Vector3d(2.5, 0.0, 0.0), good), "outside the window"));
  EXPECT_TRUE(Mentions(map.InsertStaticPoints(Eigen::Vector3d(0.0, 0.0, -1.2), good), "outside the window"));
  EXPECT_TRUE(Mentions(map.InsertStaticPoints(Eigen::Vector3d(kNaN, 0.0, 0.0), good), "origin"));
  EXPECT_TRUE(map.InsertStaticPoints(origin, good).ok());
  EXPECT_TRUE(map.InsertStaticPoints(origin, {}).ok());  // an empty batch is fine
  EXPECT_EQ(map.StaticState(map.CellOf(Eigen::Vector3d(1.03, 0.21, 0.11))), CellState::kOccupied);
}

TEST(OccupancyMapErrors, BadTracksAreRefusedAndLeaveTheDynamicLayer) {
  OccupancyMap map(SmallOptions(0.1));
  ASSERT_TRUE(map.SetRobotPosition(Eigen::Vector3d(0.05, 0.05, 0.05)).ok());
  const TrackedObstacle good = MakeTrack(1, Eigen::Vector3d(1, 0, 0), Eigen::Vector3d(0, 1, 0), Eigen::Vector3d::Zero(), Eigen::Vector3d::Constant(0.1), 0.0);
  ASSERT_TRUE(map.UpdateDynamic({good}, 0.0).ok());
  const int marked = DynamicCells(map);
  ASSERT_GT(marked, 0);
  std::vector<TrackedObstacle> bad;
  for (int k = 0; k < 3; ++k) {
    TrackedObstacle t = good;
    t.id = 10 + k;
    t.prediction.coeffs[k] = Eigen::Vector3d(0.0, kNaN, 0.0);
    bad.push_back(t);
  }
  {
    TrackedObstacle t = good;
    t.id = 20;
    t.box.half_size = Eigen::Vector3d(0.1, -0.05, 0.1);
    bad.push_back(t);
  }
  {
    TrackedObstacle t = good;
    t.id = 21;
    t.box.half_size = Eigen::Vector3d(kNaN, 0.1, 0.1);
    bad.push_back(t);
  }
  {
    TrackedObstacle t = good;
    t.id = 22;
    t.prediction.t0_s = kInf;
    bad.push_back(t);
  }
  for (const double last_seen : {kNaN, kInf, -kInf}) {
    TrackedObstacle t = good;
    t.id = 23 + static_cast<std::uint32_t>(bad.size());
    t.last_seen_s = last_seen;
    bad.push_back(t);
  }
  for (const TrackedObstacle& t : bad) {
    const Status s = map.UpdateDynamic({good, t}, 0.0);
    EXPECT_TRUE(Mentions(s, "track " + std::to_string(t.id))) << "track " << t.id << ": " << s.message();
    EXPECT_EQ(DynamicCells(map), marked) << "a refused update must not change the layer";
  }
  EXPECT_TRUE(Mentions(map.UpdateDynamic({good}, kNaN), "time"));
  EXPECT_TRUE(map.UpdateDynamic({}, 0.0).ok());
  EXPECT_EQ(DynamicCells(map), 0);
}

// A track far outside the window marks nothing and does not disturb the window.
TEST(OccupancyMapDynamic, TrackOutsideTheWindowMarksNothing) {
  OccupancyMap map(SmallOptions(0.1));
  ASSERT_TRUE(map.SetRobotPosition(Eigen::Vector3d(0.05, 0.05, 0.05)).ok());
  const TrackedObstacle cv = MakeTrack(1, Eigen::Vector3d(40, -30, 5), Eigen::Vector3d(1, 1, 0), Eigen::Vector3d::Zero(), Eigen::Vector3d::Constant(0.3), 0.0);
  const TrackedObstacle curved = MakeTrack(2, Eigen::Vector3d(-40, 30, 5), Eigen::Vector3d(1, 1, 0), Eigen::Vector3d(1, -1, 0), Eigen::Vector3d::Constant(0.3), 0.0);
  ASSERT_TRUE(map.UpdateDynamic({cv, curved}, 0.0).ok());
  EXPECT_EQ(DynamicCells(map), 0);
  EXPECT_EQ(map.stats().dynamic_cells, 0U);
}

// ---------------------------------------------------------------------------------------------
// 9. Memory.

TEST(OccupancyMapMemory, DefaultWindowIsBelow100MB) {
  const OccupancyMap map;  // 20 x 20 x 6 m at 0.1 m
  ASSERT_EQ(map.size(), Eigen::Vector3i(200, 200, 60));
  const std::size_t cells = 200U * 200U * 60U;
  EXPECT_LT(map.MemoryBytes(), 100U * 1000U * 1000U);
  // At least a log-odds float, an inflation counter and the two state bytes per cell are counted.
  EXPECT_GE(map.MemoryBytes(), cells * (sizeof(float) + sizeof(std::uint16_t) + 2));
}


// Review findings: probabilities at 0.5 made unknown cells free; LineOfSight took NaN and
// walked outside the window.
TEST(OccupancyMapReview, HalfProbabilitiesAndHugeSlideThresholdsAreRefused) {
  MapOptions o;
  o.p_free = 0.5;
  EXPECT_NE(o.Validate().message().find("p_free"), std::string::npos);
  o = MapOptions{};
  o.p_occ = 0.5;
  EXPECT_NE(o.Validate().message().find("p_occ"), std::string::npos);
  o = MapOptions{};
  o.slide_threshold_m = 15.0;
  EXPECT_NE(o.Validate().message().find("slide_threshold_m"), std::string::npos);
  o = MapOptions{};
  o.ray_range_m = 1e9;
  EXPECT_NE(o.Validate().message().find("ray_range_m"), std::string::npos);
}

TEST(OccupancyMapReview, LineOfSightOutsideTheWindowAndBadInput) {
  OccupancyMap map(SmallOptions(0.1));
  ASSERT_TRUE(map.SetRobotPosition({0.05, 0.05, 1.05}).ok());
  const Eigen::Vector3d a(0.05, 0.05, 1.05);
  EXPECT_FALSE(map.LineOfSight(a, Eigen::Vector3d(NAN, 0, 0), UnknownIs::kFree));
  // Leaving the window: unknown beyond it.
  const Eigen::Vector3d far(1e7, 3.0, 1.0);
  EXPECT_TRUE(map.LineOfSight(a, far, UnknownIs::kFree));   // clipped, cheap
  EXPECT_FALSE(map.LineOfSight(a, far, UnknownIs::kOccupied));
  // Wholly outside.
  EXPECT_TRUE(map.LineOfSight(Eigen::Vector3d(50, 50, 1), Eigen::Vector3d(60, 50, 1), UnknownIs::kFree));
  EXPECT_FALSE(map.LineOfSight(Eigen::Vector3d(50, 50, 1), Eigen::Vector3d(60, 50, 1), UnknownIs::kOccupied));
  // An obstacle inside the window on the clipped part still blocks.
  ASSERT_TRUE(map.InsertStaticPoints(a, {Eigen::Vector3f(1.05F, 0.05F, 1.05F)}).ok());
  EXPECT_FALSE(map.LineOfSight(a, Eigen::Vector3d(1e7, 0.05, 1.05), UnknownIs::kFree));
}

TEST(OccupancyMapQueries, StaticOccupiedPointsAfterSlidesMatchesTheCellStates) {
  // The box scan walks the ring buffer's z runs in place: check it where every axis wraps.
  OccupancyMap m(SmallOptions(0.1));
  std::mt19937_64 rng(99);
  Eigen::Vector3d robot(0.05, 0.05, 0.05);
  ASSERT_TRUE(m.SetRobotPosition(robot).ok());
  for (int step = 0; step < 6; ++step) {
    robot += Eigen::Vector3d(0.37, -0.29, 0.41);
    ASSERT_TRUE(m.SetRobotPosition(robot).ok());
    Points pts;
    for (int i = 0; i < 300; ++i) pts.push_back(Uniform(rng, robot - Eigen::Vector3d::Constant(0.9), robot + Eigen::Vector3d::Constant(0.9)).cast<float>());
    ASSERT_TRUE(m.InsertStaticPoints(robot, pts).ok());
  }
  ASSERT_GT(m.stats().slides, 0U);
  std::vector<Eigen::Vector3d> out;
  for (int i = 0; i < 30; ++i) {
    const Eigen::Vector3d lo = Uniform(rng, robot - Eigen::Vector3d::Constant(1.5), robot + Eigen::Vector3d::Constant(0.5));
    const Eigen::Vector3d hi = lo + Uniform(rng, Eigen::Vector3d::Constant(0.1), Eigen::Vector3d::Constant(2.0));
    m.StaticOccupiedPoints(lo, hi, out);
    std::set<std::int64_t> got;
    for (const Eigen::Vector3d& p : out) got.insert(Key(m.CellOf(p)));
    EXPECT_EQ(got.size(), out.size());
    std::set<std::int64_t> expect;
    const Cell a = m.CellOf(lo), b = m.CellOf(hi);
    for (int x = a.x(); x <= b.x(); ++x)
      for (int y = a.y(); y <= b.y(); ++y)
        for (int z = a.z(); z <= b.z(); ++z)
          if (m.StaticState(Cell(x, y, z)) == CellState::kOccupied || m.StaticExtruded(Cell(x, y, z)))
            expect.insert(Key(Cell(x, y, z)));
    EXPECT_EQ(got, expect) << "box " << i;
  }
}

TEST(OccupancyMapReview, InfiniteBoxBoundsStillBound) {
  MapOptions o = SmallOptions(0.1);
  o.extrude_below_occupied = false;  // the one occupied cell alone
  OccupancyMap map(o);
  ASSERT_TRUE(map.SetRobotPosition({0.05, 0.05, 1.05}).ok());
  ASSERT_TRUE(map.InsertStaticPoints({0.05, 0.05, 1.05}, {Eigen::Vector3f(1.05F, 0.05F, 1.05F)}).ok());
  std::vector<Eigen::Vector3d> out;
  const double inf = std::numeric_limits<double>::infinity();
  map.StaticOccupiedPoints(Eigen::Vector3d::Constant(-inf), Eigen::Vector3d::Constant(inf), out);
  EXPECT_EQ(out.size(), 1u);
}


TEST(OccupancyMapDynamic, DynamicCellsListsEveryMarkedCellOnceAfterSlides) {
  // The replay's list of swept cells must be the layer itself, also where the ring buffer wraps
  // and where two tracks overlap.
  MapOptions o = SmallOptions(0.1);
  OccupancyMap m(o);
  std::mt19937_64 rng(7);
  Eigen::Vector3d robot(0.05, 0.05, 0.05);
  ASSERT_TRUE(m.SetRobotPosition(robot).ok());
  std::vector<Cell> listed;
  for (int step = 0; step < 6; ++step) {
    robot += Eigen::Vector3d(0.37, -0.29, 0.41);
    ASSERT_TRUE(m.SetRobotPosition(robot).ok());
    std::vector<TrackedObstacle> tracks;
    for (int i = 0; i < 3; ++i) tracks.push_back(RandomTrack(rng, Motion::kConstantVelocity, static_cast<std::uint32_t>(i + 1), 0.0));
    tracks.push_back(tracks.front());  // an overlap: its cells must be listed once
    tracks.back().id = 9;
    for (TrackedObstacle& t : tracks) {  // keep them near the robot
      t.prediction.coeffs[0] += robot;
      t.box.center_W += robot;
    }
    ASSERT_TRUE(m.UpdateDynamic(tracks, 0.2).ok());
    m.DynamicCells(listed);
    std::set<std::int64_t> got;
    for (const Cell& c : listed) got.insert(Key(c));
    EXPECT_EQ(got.size(), listed.size()) << "step " << step << ": a cell listed twice";
    std::set<std::int64_t> expect;
    WindowIndex(m).ForEach([&](const Cell& c) {
      if (m.DynamicOccupied(c)) expect.insert(Key(c));
    });
    EXPECT_GT(expect.size(), 0U) << "step " << step;
    EXPECT_EQ(got, expect) << "step " << step;
  }
  ASSERT_GT(m.stats().slides, 0U);
  m.ClearDynamic();
  m.DynamicCells(listed);
  EXPECT_TRUE(listed.empty());
}

// The AVX-512 packet walker against the scalar walk: the same cell states after every batch,
// bit for bit (both walk in the same float operations), and the same counts. The batches are
// made to hit the walkers' corners: rays along an axis, ends on cell corners and in the
// origin's cell, rays that leave the window (it is 2 m tall) or are cut at the range, a window
// whose ring buffer wraps (after slides), and batch sizes around the packets of 16 and pairs of
// them.
TEST(OccupancyMapSimdWalk, PacketWalkGivesTheCellsOfTheScalarWalk) {
  for (const bool dedupe : {true, false}) {
    MapOptions o = SmallOptions(0.1);
    o.ray_range_m = 1.5;
    o.dedupe_end_cells = dedupe;
    OccupancyMap simd(o);
    if (!simd.simd_ray_walk()) GTEST_SKIP() << "this CPU has no AVX-512F/CD: only the scalar walk runs here";
    o.simd_ray_walk = false;
    OccupancyMap scalar(o);
    ASSERT_FALSE(scalar.simd_ray_walk());
    std::mt19937_64 rng(dedupe ? 4242 : 4343);
    std::uniform_int_distribution<int> kind(0, 5);
    Eigen::Vector3d robot(0.03, -0.02, 0.01);
    const int sizes[] = {0, 1, 2, 15, 16, 17, 31, 32, 33, 47, 64, 200, 700};
    std::size_t visited = 0;
    int exits = 0;
    for (int batch = 0; batch < 60; ++batch) {
      robot += Uniform(rng, Eigen::Vector3d(-0.35, -0.35, -0.1), Eigen::Vector3d(0.35, 0.35, 0.1));
      ASSERT_TRUE(simd.SetRobotPosition(robot).ok());
      ASSERT_TRUE(scalar.SetRobotPosition(robot).ok());
      const Eigen::Vector3d origin = robot + Uniform(rng, 0.04);
      Points pts;
      const int count = sizes[batch % 13];
      for (int i = 0; i < count; ++i) {
        Eigen::Vector3d p;
        switch (kind(rng)) {
          case 0:  // along one axis
            p = origin;
            p[i % 3] += (i % 2 ? 1.0 : -1.0) * (0.05 + 1.6 * std::uniform_real_distribution<double>(0, 1)(rng));
            break;
          case 1:  // on a cell corner
            p = ((origin + Uniform(rng, 1.2)) / 0.1).array().round() * 0.1;
            break;
          case 2:  // in the origin's cell or next to it
            p = origin + Uniform(rng, 0.07);
            break;
          case 3:  // steep: out of the 2 m tall window
            p = origin + Uniform(rng, Eigen::Vector3d(-0.5, -0.5, -1.6), Eigen::Vector3d(0.5, 0.5, 1.6));
            break;
          default:  // anywhere, some beyond the range
            p = origin + Uniform(rng, 2.2);
        }
        // Its ray, cut to the range, ends outside the window: it leaves the window.
        const Eigen::Vector3d ray = p - origin;
        const Eigen::Vector3d cut =
            ray.norm() > o.ray_range_m ? Eigen::Vector3d(origin + ray * (o.ray_range_m / ray.norm())) : p;
        if (!simd.InWindow(simd.CellOf(cut))) ++exits;
        pts.push_back(p.cast<float>());
      }
      ASSERT_TRUE(simd.InsertStaticPoints(origin, pts).ok());
      ASSERT_TRUE(scalar.InsertStaticPoints(origin, pts).ok());
      ASSERT_EQ(simd.window_min(), scalar.window_min());
      EXPECT_EQ(simd.stats().cells_visited, scalar.stats().cells_visited) << "batch " << batch;
      EXPECT_EQ(simd.stats().cells_changed, scalar.stats().cells_changed) << "batch " << batch;
      EXPECT_EQ(simd.stats().cells_touched, scalar.stats().cells_touched) << "batch " << batch;
      visited += simd.stats().cells_visited;
      int differ = 0;
      WindowIndex(simd).ForEach([&](const Cell& c) {
        if (simd.StaticProbability(c) != scalar.StaticProbability(c) ||
            simd.InflationCount(c) != scalar.InflationCount(c)) {
          if (++differ <= 3)
            ADD_FAILURE() << "batch " << batch << ", cell " << Str(c) << ": " << simd.StaticProbability(c) << " vs "
                          << scalar.StaticProbability(c);
        }
      });
      ASSERT_EQ(differ, 0) << "batch " << batch << " (dedupe " << dedupe << ")";
    }
    EXPECT_GT(visited, 20000U);
    EXPECT_GT(exits, 100);
    EXPECT_GT(simd.stats().slides, 10U);
  }
}

}  // namespace
}  // namespace dynfly::map

// Dbscan (grid neighbour search) against an all-pairs reference written here (style.md item 9),
// plus its failure modes and edge cases (item 10). The contract (dbscan.hpp): a core point has
// at least min_points points within eps (itself included, the relation is <= eps); clusters are
// the connected components of core points; a border point (not core, within eps of a core)
// joins the cluster of the lowest-index core point within eps of it; every other point is
// noise (-1); cluster ids are numbered in the order of their lowest point index. The labels are
// thus fully determined, and the reference computes them exactly.
#include "dynfly/track/dbscan.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <numeric>
#include <random>
#include <set>
#include <string>
#include <vector>

#include "dynfly/core/status.hpp"

namespace dynfly::track {
namespace {

using Points = std::vector<Eigen::Vector3f>;

double Distance(const Eigen::Vector3f& a, const Eigen::Vector3f& b) {
  return (a.cast<double>() - b.cast<double>()).norm();
}

// All-pairs DBSCAN ground truth: core flags, connected components of the cores (union-find),
// and each point's neighbour list.
struct Reference {
  std::vector<std::vector<int>> neighbours;
  std::vector<char> core;
  std::vector<int> component;  // component of a core point, -1 for non-core
  int components = 0;
};

int FindRoot(std::vector<int>& parent, int i) {
  while (parent[i] != i) {
    parent[i] = parent[parent[i]];
    i = parent[i];
  }
  return i;
}

Reference BruteForce(const Points& points, double eps, int min_points) {
  const int n = static_cast<int>(points.size());
  Reference r;
  r.neighbours.resize(n);
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < n; ++j) {
      if (Distance(points[i], points[j]) <= eps) r.neighbours[i].push_back(j);
    }
  }
  r.core.resize(n);
  for (int i = 0; i < n; ++i) r.core[i] = static_cast<int>(r.neighbours[i].size()) >= min_points;
  std::vector<int> parent(n);
  std::iota(parent.begin(), parent.end(), 0);
  for (int i = 0; i < n; ++i) {
    if (!r.core[i]) continue;
    for (const int j : r.neighbours[i]) {
      if (r.core[j]) parent[FindRoot(parent, i)] = FindRoot(parent, j);
    }
  }
  r.component.assign(n, -1);
  std::map<int, int> root_to_component;
  for (int i = 0; i < n; ++i) {
    if (!r.core[i]) continue;
    const int root = FindRoot(parent, i);
    auto it = root_to_component.find(root);
    if (it == root_to_component.end()) it = root_to_component.emplace(root, r.components++).first;
    r.component[i] = it->second;
  }
  return r;
}

struct Census {
  int cores = 0, borders = 0, noise = 0, clusters = 0;
};

// Compares Dbscan's labels with the reference; returns what the cloud contained.
Census ExpectMatchesReference(const Points& points, double eps, int min_points, const std::vector<int>& labels,
                              int count, const std::string& where) {
  SCOPED_TRACE(where);
  const int n = static_cast<int>(points.size());
  const Reference ref = BruteForce(points, eps, min_points);
  Census census;
  census.clusters = ref.components;
  EXPECT_EQ(count, ref.components) << "cluster count";
  if (static_cast<int>(labels.size()) != n) {
    ADD_FAILURE() << "labels has " << labels.size() << " entries for " << n << " points";
    return census;
  }
  // Relabelling: cluster label <-> reference component must be a bijection on core points.
  std::map<int, int> label_to_component, component_to_label;
  std::set<int> used_labels;
  for (int i = 0; i < n; ++i) {
    EXPECT_GE(labels[i], -1);
    EXPECT_LT(labels[i], count);
    if (labels[i] >= 0) used_labels.insert(labels[i]);
    if (!ref.core[i]) continue;
    ++census.cores;
    if (labels[i] < 0) {
      ADD_FAILURE() << "core point " << i << " labelled noise";
      continue;
    }
    const auto a = label_to_component.emplace(labels[i], ref.component[i]).first;
    EXPECT_EQ(a->second, ref.component[i]) << "cluster " << labels[i] << " spans two components (point " << i << ")";
    const auto b = component_to_label.emplace(ref.component[i], labels[i]).first;
    EXPECT_EQ(b->second, labels[i]) << "component " << ref.component[i] << " split over two clusters (point " << i
                                    << ")";
  }
  EXPECT_EQ(static_cast<int>(used_labels.size()), count) << "some cluster label has no point";
  // Exact labels: border points follow their lowest-index core neighbour, and clusters are
  // numbered by their lowest point index.
  std::vector<int> component_of(n, -1);
  for (int i = 0; i < n; ++i) {
    if (ref.core[i]) {
      component_of[i] = ref.component[i];
      continue;
    }
    for (const int j : ref.neighbours[i]) {  // ascending indices
      if (ref.core[j]) {
        component_of[i] = ref.component[j];
        break;
      }
    }
  }
  std::map<int, int> numbering;
  std::vector<int> expected(n, -1);
  for (int i = 0; i < n; ++i) {
    if (component_of[i] < 0) continue;
    const auto it = numbering.emplace(component_of[i], static_cast<int>(numbering.size())).first;
    expected[i] = it->second;
  }
  int mismatches = 0;
  for (int i = 0; i < n; ++i) {
    if (labels[i] != expected[i] && ++mismatches <= 5) {
      ADD_FAILURE() << "point " << i << (ref.core[i] ? " (core)" : " (not core)") << ": label " << labels[i]
                    << ", expected " << expected[i];
    }
  }
  EXPECT_EQ(mismatches, 0);
  for (int i = 0; i < n; ++i) {
    if (ref.core[i]) continue;
    bool near_core = false;
    bool label_of_near_core = false;
    for (const int j : ref.neighbours[i]) {
      if (!ref.core[j]) continue;
      near_core = true;
      if (labels[j] == labels[i]) label_of_near_core = true;
    }
    if (near_core) {
      ++census.borders;
      EXPECT_GE(labels[i], 0) << "border point " << i << " labelled noise";
      EXPECT_TRUE(label_of_near_core) << "border point " << i << " has cluster " << labels[i]
                                      << ", not the cluster of a core point within eps";
    } else {
      ++census.noise;
      EXPECT_EQ(labels[i], -1) << "noise point " << i << " labelled " << labels[i];
    }
  }
  return census;
}

// Three draws in a fixed order (function arguments are evaluated in an unspecified order).
template <class Distribution>
Eigen::Vector3d Draw3(Distribution& d, std::mt19937_64& rng) {
  const double x = d(rng);
  const double y = d(rng);
  const double z = d(rng);
  return {x, y, z};
}

// Gaussian blobs around random centers (negative coordinates included) plus uniform noise.
Points RandomCloud(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> box(-4.0, 4.0);
  std::uniform_int_distribution<int> blob_count(2, 5), blob_size(20, 70);
  std::uniform_real_distribution<double> spread(0.1, 0.4);
  Points points;
  const int blobs = blob_count(rng);
  for (int b = 0; b < blobs; ++b) {
    const Eigen::Vector3d c = Draw3(box, rng);
    std::normal_distribution<double> g(0.0, spread(rng));
    const int k = blob_size(rng);
    for (int i = 0; i < k; ++i) points.push_back((c + Draw3(g, rng)).cast<float>());
  }
  for (int i = 0; i < 100; ++i) points.push_back(Draw3(box, rng).cast<float>());
  std::shuffle(points.begin(), points.end(), rng);
  return points;
}

// No pair within 1e-6 of eps: the float/double rounding of a distance cannot flip the relation,
// so the comparison with the reference is well posed.
bool WellPosed(const Points& points, double eps) {
  for (std::size_t i = 0; i < points.size(); ++i) {
    for (std::size_t j = i + 1; j < points.size(); ++j) {
      if (std::abs(Distance(points[i], points[j]) - eps) < 1e-6) return false;
    }
  }
  return true;
}

TEST(Dbscan, MatchesAllPairsReferenceOnRandomClouds) {
  Dbscan dbscan;  // reused across clouds: it keeps its buffers
  Census total;
  int runs = 0;
  for (std::uint64_t seed = 1; seed <= 8; ++seed) {
    std::mt19937_64 rng(seed);
    const Points points = RandomCloud(rng);
    for (const double eps : {0.15, 0.3, 0.5, 1.0}) {
      ASSERT_TRUE(WellPosed(points, eps)) << "seed " << seed << " eps " << eps;
      for (const int min_points : {1, 3, 5, 10, 20}) {
        std::vector<int> labels{7, 7, 7};  // stale content must be overwritten
        const int count = dbscan.Run(points, eps, min_points, labels);
        const std::string where = "seed " + std::to_string(seed) + " n " + std::to_string(points.size()) + " eps " +
                                  std::to_string(eps) + " min_points " + std::to_string(min_points);
        const Census c = ExpectMatchesReference(points, eps, min_points, labels, count, where);
        total.cores += c.cores;
        total.borders += c.borders;
        total.noise += c.noise;
        total.clusters += c.clusters;
        ++runs;
      }
    }
  }
  // The clouds must exercise every category, or the comparison proves little.
  EXPECT_GT(total.cores, 0);
  EXPECT_GT(total.borders, 100);
  EXPECT_GT(total.noise, 100);
  EXPECT_GT(total.clusters, runs);
}

// Tall thin structures (poles, people): long columns of cells, with neighbours in the columns
// around at every height, so the skipping of cells beyond +-2 in z is exercised.
TEST(Dbscan, MatchesAllPairsReferenceOnVerticalPoles) {
  Dbscan dbscan;
  for (std::uint64_t seed = 1; seed <= 4; ++seed) {
    std::mt19937_64 rng(seed);
    std::uniform_real_distribution<double> base(-1.0, 1.0), height(0.0, 3.0);
    std::normal_distribution<double> jitter(0.0, 0.05);
    Points points;
    for (int pole = 0; pole < 4; ++pole) {
      const double x = base(rng);
      const double y = base(rng);
      for (int i = 0; i < 60; ++i) {
        const double dx = jitter(rng);
        const double dy = jitter(rng);
        points.push_back(Eigen::Vector3d(x + dx, y + dy, height(rng)).cast<float>());
      }
    }
    for (const double eps : {0.1, 0.25}) {
      ASSERT_TRUE(WellPosed(points, eps)) << "seed " << seed << " eps " << eps;
      for (const int min_points : {2, 4}) {
        std::vector<int> labels;
        const int count = dbscan.Run(points, eps, min_points, labels);
        ExpectMatchesReference(points, eps, min_points, labels, count,
                               "poles seed " + std::to_string(seed) + " eps " + std::to_string(eps) + " min_points " + std::to_string(min_points));
      }
    }
  }
}

TEST(Dbscan, EmptyInputHasNoCluster) {
  Dbscan dbscan;
  std::vector<int> labels{1, 2, 3};
  EXPECT_EQ(dbscan.Run({}, 0.35, 5, labels), 0);
  EXPECT_TRUE(labels.empty());
}

TEST(Dbscan, NonFinitePointThrows) {
  Dbscan dbscan;
  std::vector<int> labels;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const float inf = std::numeric_limits<float>::infinity();
  for (const Eigen::Vector3f& bad : {Eigen::Vector3f(nan, 0, 0), Eigen::Vector3f(0, inf, 0), Eigen::Vector3f(0, 0, -inf)}) {
    Points points{{0, 0, 0}, {0.1F, 0, 0}, bad, {0.2F, 0, 0}};
    EXPECT_THROW(dbscan.Run(points, 0.35, 2, labels), dynfly::Error);
  }
  // Still usable afterwards.
  EXPECT_EQ(dbscan.Run({{0, 0, 0}, {0.1F, 0, 0}}, 0.35, 2, labels), 1);
}

TEST(Dbscan, NonPositiveEpsThrows) {
  Dbscan dbscan;
  std::vector<int> labels;
  const Points points{{0, 0, 0}, {0.1F, 0, 0}};
  for (const double eps : {0.0, -0.0, -0.35, std::numeric_limits<double>::quiet_NaN()}) {
    EXPECT_THROW(dbscan.Run(points, eps, 2, labels), dynfly::Error) << "eps " << eps;
    EXPECT_THROW(dbscan.Run({}, eps, 2, labels), dynfly::Error) << "empty input, eps " << eps;
  }
}

TEST(Dbscan, PointsExactlyEpsApartAreNeighbours) {
  // Coordinates and eps exactly representable, so the distance is exactly eps. The chain crosses
  // cell boundaries (cell size eps) and zero.
  Dbscan dbscan;
  std::vector<int> labels;
  const Points line{{-1.25F, 0, 0}, {-0.75F, 0, 0}, {-0.25F, 0, 0}, {0.25F, 0, 0}, {0.75F, 0, 0}};
  // min_points 3: the three inner points are core (self + two neighbours), the ends are border.
  ASSERT_EQ(dbscan.Run(line, 0.5, 3, labels), 1);
  EXPECT_EQ(labels, std::vector<int>(5, 0));
  // Just below the spacing nothing is a neighbour.
  EXPECT_EQ(dbscan.Run(line, 0.5 - 1e-6, 2, labels), 0);
  EXPECT_EQ(labels, std::vector<int>(5, -1));

  // A diagonal pair exactly eps apart, in different cells along x and y: 0.375^2 + 0.5^2 = 0.625^2.
  const Points diagonal{{-0.125F, -0.25F, 1.0F}, {0.25F, 0.25F, 1.0F}};
  EXPECT_EQ(dbscan.Run(diagonal, 0.625, 2, labels), 1);
  EXPECT_EQ(labels, (std::vector<int>{0, 0}));
  // A pair apart on all three axes: |(0.5, 1.0, 1.0)| = sqrt(0.25 + 1 + 1) = 1.5 exactly.
  const Points three_axes{{-0.25F, -0.5F, -0.5F}, {0.25F, 0.5F, 0.5F}};
  EXPECT_EQ(dbscan.Run(three_axes, 1.5, 2, labels), 1);
  EXPECT_EQ(dbscan.Run(three_axes, 1.5 - 1e-9, 2, labels), 0);
}

TEST(Dbscan, NegativeCoordinates) {
  Dbscan dbscan;
  std::vector<int> labels;
  // A tight group deep in the negative octant and a chain straddling zero on every axis.
  Points points;
  for (int i = 0; i < 6; ++i) points.emplace_back(-100.0F - 0.05F * i, -250.0F, -37.5F + 0.01F * i);
  for (int i = -3; i <= 3; ++i) points.emplace_back(0.2F * i, -0.2F * i, 0.1F * i);
  const int count = dbscan.Run(points, 0.35, 3, labels);
  EXPECT_EQ(count, 2);
  for (int i = 1; i < 6; ++i) EXPECT_EQ(labels[i], labels[0]);
  for (int i = 7; i < 13; ++i) EXPECT_EQ(labels[i], labels[6]);
  EXPECT_NE(labels[0], labels[6]);
  ExpectMatchesReference(points, 0.35, 3, labels, count, "negative coordinates");
}

TEST(Dbscan, BlobsFartherThanEpsApartAreTwoClusters) {
  Dbscan dbscan;
  std::vector<int> labels;
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(-0.15, 0.15);
  Points points;
  for (int i = 0; i < 40; ++i) points.push_back(Draw3(u, rng).cast<float>());
  // x ranges over [-0.15, 0.15] and [0.75, 1.05]: the gap along x alone is 0.6 > eps.
  for (int i = 0; i < 40; ++i) points.push_back((Eigen::Vector3d(0.9, 0.0, 0.0) + Draw3(u, rng)).cast<float>());
  EXPECT_EQ(dbscan.Run(points, 0.35, 5, labels), 2);
  for (int i = 0; i < 40; ++i) EXPECT_EQ(labels[i], labels[0]);
  for (int i = 40; i < 80; ++i) EXPECT_EQ(labels[i], labels[40]);
  EXPECT_NE(labels[0], labels[40]);
  // A bridge of core points joins them.
  for (int k = 1; k <= 5; ++k) {
    for (int r = 0; r < 5; ++r) points.emplace_back(0.15F * k, 0.01F * r, 0.0F);
  }
  EXPECT_EQ(dbscan.Run(points, 0.35, 5, labels), 1);
}

TEST(Dbscan, BorderPointJoinsTheClusterOfItsLowestIndexCoreNeighbour) {
  // Two groups of 5 core points at x <= -0.9 and x >= 0.9 (1.8 apart: two clusters with eps 0.95),
  // and a point at 0 within eps of one core of each group but with only 3 neighbours: a border
  // point of both. It joins the cluster of its lowest-index core neighbour.
  Dbscan dbscan;
  std::vector<int> labels;
  Points points{{0, 0, 0}};
  for (int i = 0; i < 5; ++i) points.emplace_back(-0.9F - 0.1F * i, 0.0F, 0.0F);
  for (int i = 0; i < 5; ++i) points.emplace_back(0.9F + 0.1F * i, 0.0F, 0.0F);
  ASSERT_EQ(dbscan.Run(points, 0.95, 5, labels), 2);
  EXPECT_NE(labels[1], labels[6]);
  EXPECT_EQ(labels[0], labels[1]);  // core 1 (left) has a lower index than core 6 (right)
  EXPECT_EQ(labels[0], 0);          // the cluster holding point 0 is numbered first
  ExpectMatchesReference(points, 0.95, 5, labels, 2, "left first");
  std::swap_ranges(points.begin() + 1, points.begin() + 6, points.begin() + 6);
  ASSERT_EQ(dbscan.Run(points, 0.95, 5, labels), 2);
  EXPECT_EQ(labels[0], labels[1]);  // now the right group holds core 1
  EXPECT_GT(points[1].x(), 0.0F);
}

TEST(Dbscan, MinPointsCountsThePointItself) {
  Dbscan dbscan;
  std::vector<int> labels;
  const Points pair{{0, 0, 0}, {0.1F, 0, 0}};
  EXPECT_EQ(dbscan.Run(pair, 0.35, 2, labels), 1);  // each has itself and the other
  EXPECT_EQ(dbscan.Run(pair, 0.35, 3, labels), 0);
  const Points single{{5, 5, 5}};
  EXPECT_EQ(dbscan.Run(single, 0.35, 1, labels), 1);  // min_points 1: every point is core
  EXPECT_EQ(labels, std::vector<int>{0});
}

TEST(Dbscan, CellKeysOfNeighbouringCellsAreDistinct) {
  // The grid must not alias the 27 cells around any cell, negative indices included, and the
  // packed keys must sort like (x, y, z).
  for (const int base : {-1000000, -3, -1, 0, 1, 7, 1000000}) {
    std::vector<CellIndex> cells;
    for (int dx = -1; dx <= 1; ++dx) {
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dz = -1; dz <= 1; ++dz) cells.push_back({base + dx, base - dy, base + 2 * dz});
      }
    }
    CellPacker packer;
    ASSERT_TRUE(packer.Fit(cells));
    std::set<std::uint64_t> keys;
    for (const CellIndex& c : cells) keys.insert(packer.Key(c.x, c.y, c.z));
    EXPECT_EQ(keys.size(), 27u) << "base " << base;
    for (const CellIndex& a : cells) {
      for (const CellIndex& b : cells) EXPECT_EQ(a < b, packer.Key(a.x, a.y, a.z) < packer.Key(b.x, b.y, b.z));
    }
  }
}

}  // namespace
}  // namespace dynfly::track

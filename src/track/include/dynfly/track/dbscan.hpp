// DBSCAN clustering of the dynamic points (spec 20 section 2.1).
//
// A point is a core point if at least min_points points (itself included) lie within eps of
// it. Clusters are the connected components of core points under the eps relation; a border
// point (not core, within eps of a core point) joins the cluster of the lowest-index core
// point within eps of it; all other points are noise (-1). Cluster ids are numbered in the
// order of their lowest point index, so the result does not depend on the traversal.
// Method (Gunawan's grid DBSCAN): cells of side eps / sqrt(3), so that all points of one cell
// are within eps of each other; a cell with min_points points is all core; cells are joined
// by one core pair within eps (union-find), each test stopping at the first pair found.
// Cost: O(n log n) for sorting plus O(n k) distance tests in the worst case, typically far
// fewer thanks to the early exits.
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

namespace dynfly::track {

// A grid cell, ordered lexicographically by (x, y, z): no key packing, so no wrap-around.
struct CellIndex {
  int x = 0, y = 0, z = 0;
  auto operator<=>(const CellIndex&) const = default;
};

// The cell of p in a grid of cell size 1 / inv_cell; coordinates must stay within +-1e9 cells.
CellIndex CellOfPoint(const Eigen::Vector3f& p, double inv_cell);

class Dbscan {
 public:
  // labels[i]: cluster 0..count-1 or -1 for noise. Returns the cluster count.
  // Throws dynfly::Error if eps is not positive, or a point is not finite or beyond 1e9
  // cells of the origin.
  int Run(const std::vector<Eigen::Vector3f>& points, double eps_m, int min_points, std::vector<int>& labels);

 private:
  struct CellRange {
    std::uint64_t key;
    CellIndex cell;
    int begin, end;  // into keyed_
  };
  int Root(int c);

  std::vector<std::pair<std::uint64_t, int>> keyed_;  // (packed cell key, point) sorted
  std::vector<CellIndex> point_cell_;
  std::vector<CellRange> cells_;
  std::vector<int> cell_of_;       // cell of each point
  std::vector<int> neighbour_begin_, neighbours_;  // neighbour cells of each cell (CSR)
  std::vector<char> core_;
  std::vector<int> parent_;        // union-find over cells
  std::vector<int> cell_has_core_;
};

// Packs cells relative to a corner into 64-bit keys that sort like (x, y, z), for sorting
// (integer keys sort several times faster than tuples). A frame spanning more than 2^21 - 8
// cells on an axis cannot be packed: Fit() returns false.
struct CellPacker {
  CellIndex origin;  // a corner two cells below the smallest cell, so neighbours at -2 pack
  bool Fit(const std::vector<CellIndex>& cells);
  std::uint64_t Key(int x, int y, int z) const {
    return (static_cast<std::uint64_t>(x - origin.x) << 42) | (static_cast<std::uint64_t>(y - origin.y) << 21) |
           static_cast<std::uint64_t>(z - origin.z);
  }
};

}  // namespace dynfly::track

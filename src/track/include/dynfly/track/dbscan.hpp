// DBSCAN clustering of the dynamic points (spec 20 section 2.1).
//
// A point is a core point if at least min_points points (itself included) lie within eps of
// it. Clusters are the connected components of core points under the eps relation; a border
// point (not core, within eps of a core point) joins the cluster of the lowest-index core
// point within eps of it; all other points are noise (-1). Cluster ids are numbered in the
// order of their lowest point index, so the result does not depend on the traversal.
// Method (Gunawan's grid DBSCAN): cells of side eps / sqrt(3), so that all points of one cell
// are within eps of each other; a cell with min_points points is all core; cells are joined
// by one core pair within eps (union-find), each test stopping at the first pair found. The
// neighbours of a cell lie in the 5 x 5 x 5 block around it, visited as 5 runs of consecutive
// cells of the sorted order (the columns x+dx, y-2..y+2 for each dx).
// Cost: O(n log n) for sorting plus O(n k) distance tests in the worst case, typically far
// fewer thanks to the early exits.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "dynfly/core/fast_math.hpp"

namespace dynfly::track {

// A grid cell, ordered lexicographically by (x, y, z): no key packing, so no wrap-around.
struct CellIndex {
  int x = 0, y = 0, z = 0;
  auto operator<=>(const CellIndex&) const = default;
};

// The cell of p in a grid of cell size 1 / inv_cell; coordinates must stay within +-1e9 cells.
inline CellIndex CellOfPoint(const Eigen::Vector3f& p, double inv_cell) {
  return {FloorToInt(p.x() * inv_cell), FloorToInt(p.y() * inv_cell), FloorToInt(p.z() * inv_cell)};
}

// A hash of a cell in [0, 2^bits) for open-addressing tables (1 <= bits <= 32): the high bits
// of a multiplicative mix, which depend on every bit of the three indices.
inline std::size_t CellHash(int x, int y, int z, int bits) {
  const std::uint64_t k = (static_cast<std::uint64_t>(static_cast<std::uint32_t>(x)) * 0x9E3779B97F4A7C15ULL) ^
                          (static_cast<std::uint64_t>(static_cast<std::uint32_t>(y)) * 0xC2B2AE3D27D4EB4FULL) ^
                          (static_cast<std::uint64_t>(static_cast<std::uint32_t>(z)) * 0x165667B19E3779F9ULL);
  return static_cast<std::size_t>((k * 0xD6E8FEB86659FD93ULL) >> (64 - bits));
}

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
  struct CellRun {
    int first, last;  // consecutive cells [first, last) of cells_
  };
  int Root(int c);

  std::vector<std::pair<std::uint64_t, int>> keyed_;  // (packed cell key, point) sorted
  std::vector<CellIndex> point_cell_;
  std::vector<CellRange> cells_;
  std::vector<int> cell_of_;       // cell of each point
  std::vector<Eigen::Vector3d> sorted_;  // the points in keyed_ order
  std::vector<CellRun> columns_;         // cells of each column (x, y)
  std::vector<int> column_of_cell_;
  std::vector<std::uint64_t> column_key_;  // key of each column's first cell with z = 0
  std::vector<int> run_begin_;           // neighbour columns of each column (CSR)
  std::vector<CellRun> runs_;
  std::vector<char> core_;               // per point in keyed_ order
  std::vector<int> parent_;        // union-find over cells
  std::vector<int> cell_has_core_;
  std::vector<int> provisional_;         // root cell of each point's cluster, -1: noise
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

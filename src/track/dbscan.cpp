#include "dynfly/track/dbscan.hpp"

#include <algorithm>
#include <cmath>

#include "dynfly/core/status.hpp"

namespace dynfly::track {

bool CellPacker::Fit(const std::vector<CellIndex>& cells) {
  if (cells.empty()) return true;
  CellIndex lo = cells.front();
  CellIndex hi = cells.front();
  for (const CellIndex& c : cells) {
    lo = {std::min(lo.x, c.x), std::min(lo.y, c.y), std::min(lo.z, c.z)};
    hi = {std::max(hi.x, c.x), std::max(hi.y, c.y), std::max(hi.z, c.z)};
  }
  constexpr std::int64_t kSpan = (1 << 21) - 8;
  if (static_cast<std::int64_t>(hi.x) - lo.x > kSpan || static_cast<std::int64_t>(hi.y) - lo.y > kSpan ||
      static_cast<std::int64_t>(hi.z) - lo.z > kSpan) {
    return false;
  }
  origin = {lo.x - 2, lo.y - 2, lo.z - 2};
  return true;
}

int Dbscan::Root(int c) {
  while (parent_[c] != c) {
    parent_[c] = parent_[parent_[c]];
    c = parent_[c];
  }
  return c;
}

int Dbscan::Run(const std::vector<Eigen::Vector3f>& points, double eps_m, int min_points, std::vector<int>& labels) {
  if (!(eps_m > 0.0) || !std::isfinite(eps_m)) throw Error("dbscan eps_m must be finite and > 0");
  const int n = static_cast<int>(points.size());
  labels.assign(n, -1);
  if (n == 0) return 0;
  const double side = eps_m / std::sqrt(3.0);
  const double inv = 1.0 / side;
  const double eps2 = eps_m * eps_m;
  point_cell_.resize(n);
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3f& p = points[i];
    if (!p.allFinite()) throw Error("dbscan: point " + std::to_string(i) + " is not finite");
    if (p.cwiseAbs().cast<double>().maxCoeff() * inv > 1e9) throw Error("dbscan: point " + std::to_string(i) + " is beyond 1e9 cells");
    point_cell_[i] = CellOfPoint(p, inv);
  }
  CellPacker packer;
  if (!packer.Fit(point_cell_)) throw Error("dbscan: the points span more than 2^21 cells of eps/sqrt(3) on an axis");
  keyed_.resize(n);
  for (int i = 0; i < n; ++i) keyed_[i] = {packer.Key(point_cell_[i].x, point_cell_[i].y, point_cell_[i].z), i};
  std::sort(keyed_.begin(), keyed_.end());
  cells_.clear();
  cell_of_.resize(n);
  for (int k = 0; k < n; ++k) {
    if (k == 0 || keyed_[k].first != keyed_[k - 1].first) cells_.push_back({keyed_[k].first, point_cell_[keyed_[k].second], k, k});
    cells_.back().end = k + 1;
    cell_of_[keyed_[k].second] = static_cast<int>(cells_.size() - 1);
  }
  const int m = static_cast<int>(cells_.size());
  // The points in cell order, so that every distance test reads contiguous memory.
  sorted_.resize(n);
  for (int k = 0; k < n; ++k) sorted_[k] = points[keyed_[k].second].cast<double>();
  // Neighbour cells: eps spans less than 2 cells of side eps/sqrt(3), so the neighbours of a
  // cell lie in the 5 x 5 x 5 block around it. Cells are sorted by (x, y, z), so a column
  // (x, y) is a run of consecutive cells, and so are the five columns (x+dx, y-2..y+2) of one
  // dx, whose points are consecutive too: the block is visited as 5 runs of cells, found once
  // per column by two forward cursors per dx (columns come in key order, so the cursors only
  // advance) and shared by the column's cells; the cells of those runs beyond z +- 2 are
  // skipped by every loop over them (they are more than 2 sides = 1.15 eps away).
  columns_.clear();
  column_key_.clear();
  column_of_cell_.resize(m);
  const int zfield = packer.origin.z;  // Key(x, y, zfield): the first key of column (x, y)
  for (int c = 0; c < m; ++c) {
    const CellIndex& cc = cells_[c].cell;
    if (c == 0 || cc.x != cells_[c - 1].cell.x || cc.y != cells_[c - 1].cell.y) {
      columns_.push_back({c, c});
      column_key_.push_back(packer.Key(cc.x, cc.y, zfield));
    }
    columns_.back().last = c + 1;
    column_of_cell_[c] = static_cast<int>(columns_.size() - 1);
  }
  const int nc = static_cast<int>(columns_.size());
  run_begin_.assign(nc + 1, 0);
  runs_.clear();
  int lo_cursor[5] = {};
  int hi_cursor[5] = {};
  for (int k = 0; k < nc; ++k) {
    const CellIndex& cc = cells_[columns_[k].first].cell;
    for (int dx = -2; dx <= 2; ++dx) {
      const std::uint64_t lo = packer.Key(cc.x + dx, cc.y - 2, zfield);
      const std::uint64_t hi = packer.Key(cc.x + dx, cc.y + 3, zfield);
      int& a = lo_cursor[dx + 2];
      int& b = hi_cursor[dx + 2];
      while (a < nc && column_key_[a] < lo) ++a;
      if (b < a) b = a;
      while (b < nc && column_key_[b] < hi) ++b;
      if (a < b) runs_.push_back({columns_[a].first, columns_[b - 1].last});
    }
    run_begin_[k + 1] = static_cast<int>(runs_.size());
  }
  const auto within = [&](int i, int j) { return (sorted_[i] - sorted_[j]).squaredNorm() <= eps2; };
  // Cells of a run beyond z +- 2 are more than 2 sides (1.15 eps) away: skipped before any test.
  const auto near_z = [&](int c, int d) { return std::abs(cells_[d].cell.z - cells_[c].cell.z) <= 2; };

  // Core points (indices into the sorted order): a full cell is all core; otherwise count
  // neighbours up to min_points, the own cell's points counted without a test.
  core_.assign(n, 0);
  cell_has_core_.assign(m, 0);
  for (int c = 0; c < m; ++c) {
    const CellRange& cc = cells_[c];
    const int own = cc.end - cc.begin;
    const int col = column_of_cell_[c];
    for (int i = cc.begin; i < cc.end; ++i) {
      int count = own;
      for (int q = run_begin_[col]; q < run_begin_[col + 1] && count < min_points; ++q) {
        for (int d = runs_[q].first; d < runs_[q].last && count < min_points; ++d) {
          if (d == c || !near_z(c, d)) continue;  // the own cell is counted already
          for (int j = cells_[d].begin; j < cells_[d].end && count < min_points; ++j) count += within(i, j);
        }
      }
      if (count >= min_points) {
        core_[i] = 1;
        cell_has_core_[c] = 1;
      }
    }
  }
  // Join cells with core points through one core pair within eps.
  parent_.resize(m);
  for (int c = 0; c < m; ++c) parent_[c] = c;
  for (int c = 0; c < m; ++c) {
    if (!cell_has_core_[c]) continue;
    const int col = column_of_cell_[c];
    const int rc = Root(c);  // stays the root: joined roots are hung below it
    for (int q = run_begin_[col]; q < run_begin_[col + 1]; ++q) {
      for (int d = std::max(runs_[q].first, c + 1); d < runs_[q].last; ++d) {
        if (!cell_has_core_[d] || !near_z(c, d)) continue;
        const int rd = Root(d);
        if (rd == rc) continue;
        bool joined = false;
        for (int i = cells_[c].begin; i < cells_[c].end && !joined; ++i) {
          if (!core_[i]) continue;
          for (int j = cells_[d].begin; j < cells_[d].end && !joined; ++j) joined = core_[j] && within(i, j);
        }
        if (joined) parent_[rd] = rc;
      }
    }
  }
  // Core labels by root; border points take the lowest-index core point within eps.
  std::vector<int>& root_label = cell_has_core_;  // reused: label per root cell, -1 unset
  std::fill(root_label.begin(), root_label.end(), -1);
  provisional_.assign(n, -1);  // by original point index
  for (int k = 0; k < n; ++k) {
    if (core_[k]) provisional_[keyed_[k].second] = Root(cell_of_[keyed_[k].second]);
  }
  for (int c = 0; c < m; ++c) {
    for (int i = cells_[c].begin; i < cells_[c].end; ++i) {
      if (core_[i]) continue;
      int best = -1;  // original index of the chosen core point
      const int col = column_of_cell_[c];
      for (int q = run_begin_[col]; q < run_begin_[col + 1]; ++q) {
        for (int d = runs_[q].first; d < runs_[q].last; ++d) {
          if (!near_z(c, d)) continue;
          for (int j = cells_[d].begin; j < cells_[d].end; ++j) {
            const int orig = keyed_[j].second;
            if (core_[j] && (best < 0 || orig < best) && within(i, j)) best = orig;
          }
        }
      }
      if (best >= 0) provisional_[keyed_[i].second] = provisional_[best];
    }
  }
  // Number clusters by their lowest point index.
  int clusters = 0;
  for (int i = 0; i < n; ++i) {
    const int r = provisional_[i];
    if (r < 0) continue;
    if (root_label[r] < 0) root_label[r] = clusters++;
    labels[i] = root_label[r];
  }
  return clusters;
}

}  // namespace dynfly::track

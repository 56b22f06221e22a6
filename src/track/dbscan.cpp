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

CellIndex CellOfPoint(const Eigen::Vector3f& p, double inv_cell) {
  return {static_cast<int>(std::floor(p.x() * inv_cell)), static_cast<int>(std::floor(p.y() * inv_cell)),
          static_cast<int>(std::floor(p.z() * inv_cell))};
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
  // Neighbour cells: offsets up to 2 per axis (eps spans less than 2 cells of side eps/sqrt 3)
  // whose nearest corners are within eps. Cells are sorted by (x, y, z), so for each (dx, dy)
  // the cells (x+dx, y+dy, z-2..z+2) start at a key that grows with the cell: one cursor per
  // (dx, dy) walks forward through the sorted cells, no searching.
  neighbour_begin_.assign(m + 1, 0);
  neighbours_.clear();
  int cursor[25] = {};
  const auto gap = [](int d) { return std::max(std::abs(d) - 1, 0); };
  for (int c = 0; c < m; ++c) {
    const CellIndex& cc = cells_[c].cell;
    for (int dx = -2, slot = 0; dx <= 2; ++dx) {
      for (int dy = -2; dy <= 2; ++dy, ++slot) {
        const std::uint64_t lo = packer.Key(cc.x + dx, cc.y + dy, cc.z - 2);
        int& it = cursor[slot];
        while (it < m && cells_[it].key < lo) ++it;
        for (int k = it; k < m && cells_[k].cell.x == cc.x + dx && cells_[k].cell.y == cc.y + dy && cells_[k].cell.z <= cc.z + 2;
             ++k) {
          const int dz = cells_[k].cell.z - cc.z;
          const int g2 = gap(dx) * gap(dx) + gap(dy) * gap(dy) + gap(dz) * gap(dz);
          if (g2 * side * side <= eps2) neighbours_.push_back(k);
        }
      }
    }
    neighbour_begin_[c + 1] = static_cast<int>(neighbours_.size());
  }
  const auto within = [&](int i, int j) { return (points[i] - points[j]).cast<double>().squaredNorm() <= eps2; };

  // Core points: a full cell is all core; otherwise count neighbours up to min_points.
  core_.assign(n, 0);
  cell_has_core_.assign(m, 0);
  for (int c = 0; c < m; ++c) {
    const CellRange& cc = cells_[c];
    const int own = cc.end - cc.begin;
    for (int k = cc.begin; k < cc.end; ++k) {
      const int i = keyed_[k].second;
      int count = own;  // every point of the cell is within eps, itself included
      for (int q = neighbour_begin_[c]; q < neighbour_begin_[c + 1] && count < min_points; ++q) {
        const int d = neighbours_[q];
        if (d == c) continue;
        for (int kk = cells_[d].begin; kk < cells_[d].end && count < min_points; ++kk) count += within(i, keyed_[kk].second);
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
    for (int q = neighbour_begin_[c]; q < neighbour_begin_[c + 1]; ++q) {
      const int d = neighbours_[q];
      if (d <= c || !cell_has_core_[d] || Root(c) == Root(d)) continue;
      bool joined = false;
      for (int k = cells_[c].begin; k < cells_[c].end && !joined; ++k) {
        const int i = keyed_[k].second;
        if (!core_[i]) continue;
        for (int kk = cells_[d].begin; kk < cells_[d].end && !joined; ++kk) {
          const int j = keyed_[kk].second;
          joined = core_[j] && within(i, j);
        }
      }
      if (joined) parent_[Root(d)] = Root(c);
    }
  }
  // Core labels by root; border points take the lowest-index core point within eps.
  std::vector<int>& root_label = cell_has_core_;  // reused: label per root cell, -1 unset
  std::fill(root_label.begin(), root_label.end(), -1);
  std::vector<int> provisional(n, -1);
  for (int i = 0; i < n; ++i) {
    if (core_[i]) provisional[i] = Root(cell_of_[i]);
  }
  for (int i = 0; i < n; ++i) {
    if (core_[i]) continue;
    const int c = cell_of_[i];
    int best = -1;
    for (int q = neighbour_begin_[c]; q < neighbour_begin_[c + 1]; ++q) {
      const int d = neighbours_[q];
      for (int kk = cells_[d].begin; kk < cells_[d].end; ++kk) {
        const int j = keyed_[kk].second;
        if (core_[j] && (best < 0 || j < best) && within(i, j)) best = j;
      }
    }
    if (best >= 0) provisional[i] = provisional[best];
  }
  // Number clusters by their lowest point index.
  int clusters = 0;
  for (int i = 0; i < n; ++i) {
    const int r = provisional[i];
    if (r < 0) continue;
    if (root_label[r] < 0) root_label[r] = clusters++;
    labels[i] = root_label[r];
  }
  return clusters;
}

}  // namespace dynfly::track

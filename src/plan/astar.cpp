#include "dynfly/plan/astar.hpp"

#include <algorithm>
#include <array>
#include <cmath>

#include "dynfly/core/time.hpp"

namespace dynfly::plan {
namespace {

struct Move {
  int dx, dy, dz;
  float cost;  // in cells
};

// The 26 neighbour moves; index order is the parent code stored per node.
const std::array<Move, 26>& Moves() {
  static const std::array<Move, 26> moves = [] {
    std::array<Move, 26> m{};
    int k = 0;
    for (int dx = -1; dx <= 1; ++dx)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dz = -1; dz <= 1; ++dz) {
          if (dx == 0 && dy == 0 && dz == 0) continue;
          m[k++] = {dx, dy, dz, static_cast<float>(std::sqrt(static_cast<double>(dx * dx + dy * dy + dz * dz)))};
        }
    return m;
  }();
  return moves;
}

constexpr float kSqrt2m1 = 0.41421356f;       // sqrt 2 - 1
constexpr float kSqrt3mSqrt2 = 0.31783725f;   // sqrt 3 - sqrt 2

}  // namespace

const char* ToString(SearchStatus s) {
  switch (s) {
    case SearchStatus::kFound: return "found";
    case SearchStatus::kNoPath: return "no_path";
    case SearchStatus::kStartBlocked: return "start_blocked";
    case SearchStatus::kGoalBlocked: return "goal_blocked";
    case SearchStatus::kBudgetExceeded: return "budget_exceeded";
    case SearchStatus::kInvalidInput: return "invalid_input";
  }
  return "unknown";
}

Status SearchOptions::Validate() const {
  Status s = check::First(
      {check::InRange("tie_breaker", tie_breaker, 0.0, 0.5),
       check::InRange("heuristic_weight", heuristic_weight, 1.0, 10.0),
       check::InRange("max_expansions", max_expansions, 1, 1e9), check::InRange("max_time_ms", max_time_ms, 0.0, 1e6),
       check::Finite("bounds_min_m", bounds_min_m), check::Finite("bounds_max_m", bounds_max_m),
       check::InRange("goal_margin_m", goal_margin_m, 0.0, 100.0), check::InRange("max_snap_m", max_snap_m, 0.0, 10.0),
       check::InRange("clearance_weight", clearance_weight, 0.0, 100.0),
       check::InRange("clearance_near_m", clearance_near_m, 0.0, 5.0),
       check::InRange("clearance_far_m", clearance_far_m, 0.0, 5.0),
       check::InRange("clearance_range_m", clearance_range_m, 0.0, 1e4)});
  if (!s.ok()) return s;
  if (clearance_far_m < clearance_near_m) {
    return Status::Invalid("clearance_far_m " + FormatFieldValue(clearance_far_m) + " must be >= clearance_near_m " +
                           FormatFieldValue(clearance_near_m));
  }
  if (!(bounds_max_m.array() >= bounds_min_m.array()).all()) {
    return Status::Invalid("bounds_max_m " + FormatFieldValue(bounds_max_m) + " must be >= bounds_min_m " +
                           FormatFieldValue(bounds_min_m) + " on every axis");
  }
  return Status::Ok();
}

AStar::AStar(const map::OccupancyMap& map, const SearchOptions& options)
    : map_(map), options_(options), unknown_(options.unknown()), n_(map.size()) {
  options_.Validate().ThrowIfError("SearchOptions");
  const std::size_t cells = static_cast<std::size_t>(n_.x()) * n_.y() * n_.z();
  nodes_.assign(cells, Node{0.0f, kUntouched});
  parent_.assign(cells, 0);
  level_.assign(cells, 0);
  clearance_ = ClearanceProbes(map.options().resolution_m, options_.clearance_near_m, options_.clearance_far_m);
  const float w = static_cast<float>(options_.clearance_weight);
  level_factor_ = {1.0f, 1.0f + 0.5f * w, 1.0f + w};
  touched_.resize(cells);
  heap_.resize(std::min<std::size_t>(cells, 26u * static_cast<std::size_t>(options_.max_expansions) + 1));
  h_scale_ = static_cast<float>(options_.heuristic_weight * (1.0 + options_.tie_breaker));
  const int r = static_cast<int>(std::floor(options_.max_snap_m / map.options().resolution_m + 1e-9));
  for (int x = -r; x <= r; ++x)
    for (int y = -r; y <= r; ++y)
      for (int z = -r; z <= r; ++z)
        if (x * x + y * y + z * z <= r * r) snap_offsets_.emplace_back(x, y, z);
  std::stable_sort(snap_offsets_.begin(), snap_offsets_.end(),
                   [](const Eigen::Vector3i& a, const Eigen::Vector3i& b) { return a.squaredNorm() < b.squaredNorm(); });
}

std::size_t AStar::MemoryBytes() const {
  return nodes_.capacity() * sizeof(Node) + parent_.capacity() + level_.capacity() +
         touched_.capacity() * sizeof(std::uint32_t) + heap_.capacity() * sizeof(HeapEntry) +
         snap_offsets_.capacity() * sizeof(Eigen::Vector3i);
}

bool AStar::Passable(int ux, int uy, int uz) const {
  return !map_.BlockedLocal(map_.LocalOfWindow(ux, uy, uz), unknown_);
}

bool AStar::Snap(Eigen::Vector3i& u) const {
  for (const Eigen::Vector3i& o : snap_offsets_) {
    const Eigen::Vector3i v = u + o;
    if (!InBox(v)) continue;
    if (Passable(v.x(), v.y(), v.z())) {
      u = v;
      return true;
    }
  }
  return false;
}

float AStar::Heuristic(int ux, int uy, int uz) const {
  int d[3] = {std::abs(ux - goal_u_.x()), std::abs(uy - goal_u_.y()), std::abs(uz - goal_u_.z())};
  if (d[0] < d[1]) std::swap(d[0], d[1]);
  if (d[1] < d[2]) std::swap(d[1], d[2]);
  if (d[0] < d[1]) std::swap(d[0], d[1]);
  return h_scale_ * (static_cast<float>(d[0]) + kSqrt2m1 * static_cast<float>(d[1]) + kSqrt3mSqrt2 * static_cast<float>(d[2]));
}

void AStar::SiftUp(std::uint32_t pos) {
  const HeapEntry e = heap_[pos];
  while (pos > 0) {
    const std::uint32_t parent = (pos - 1) / 2;
    if (heap_[parent].f <= e.f) break;
    heap_[pos] = heap_[parent];
    nodes_[heap_[pos].id].state = pos + 1;
    pos = parent;
  }
  heap_[pos] = e;
  nodes_[e.id].state = pos + 1;
}

void AStar::SiftDown(std::uint32_t pos) {
  const HeapEntry e = heap_[pos];
  while (true) {
    std::uint32_t child = 2 * pos + 1;
    if (child >= heap_size_) break;
    if (child + 1 < heap_size_ && heap_[child + 1].f < heap_[child].f) ++child;
    if (heap_[child].f >= e.f) break;
    heap_[pos] = heap_[child];
    nodes_[heap_[pos].id].state = pos + 1;
    pos = child;
  }
  heap_[pos] = e;
  nodes_[e.id].state = pos + 1;
}

void AStar::HeapPush(std::uint32_t id, float f) {
  heap_[heap_size_] = {f, id};
  SiftUp(heap_size_++);
}

void AStar::HeapDecrease(std::uint32_t pos, float f) {
  heap_[pos].f = f;
  SiftUp(pos);
}

std::uint32_t AStar::HeapPop() {
  const std::uint32_t id = heap_[0].id;
  --heap_size_;
  if (heap_size_ > 0) {
    heap_[0] = heap_[heap_size_];
    SiftDown(0);
  }
  nodes_[id].state = kClosed;
  return id;
}

void AStar::ResetTouched() {
  for (std::size_t i = 0; i < touched_count_; ++i) nodes_[touched_[i]] = Node{0.0f, kUntouched};
  touched_count_ = 0;
  heap_size_ = 0;
}

void AStar::Search(const Eigen::Vector3d& start_W, const Eigen::Vector3d& goal_W, SearchResult& result) {
  SteadyTimer timer;
  result.path.clear();
  result.path.reserve(4096);
  result.message.clear();
  result.goal_projected = result.start_snapped = result.goal_snapped = false;
  result.cost_m = 0.0;
  result.expansions = 0;
  const auto finish = [&](SearchStatus status, const char* message) {
    ResetTouched();
    result.status = status;
    result.message = message;
    if (status != SearchStatus::kFound) result.path.clear();
    result.time_ms = timer.ElapsedMs();
  };
  if (!start_W.allFinite() || !goal_W.allFinite()) return finish(SearchStatus::kInvalidInput, "non-finite start or goal");

  const double res = map_.options().resolution_m;
  const Eigen::Vector3i wmin = map_.window_min();
  const Eigen::Vector3d base_W = wmin.cast<double>() * res;
  const Eigen::Vector3d top_W = (wmin + n_).cast<double>() * res;
  // The flight box, as the window-relative cells whose centers lie in it.
  for (int k = 0; k < 3; ++k) {
    const double lo_c = std::clamp((options_.bounds_min_m[k] - base_W[k]) / res - 0.5, -1.0, n_[k] + 1.0);
    const double hi_c = std::clamp((options_.bounds_max_m[k] - base_W[k]) / res - 0.5, -2.0, n_[k] + 1.0);
    lo_u_[k] = std::max(0, static_cast<int>(std::ceil(lo_c - 1e-9)));
    hi_u_[k] = std::min(n_[k] - 1, static_cast<int>(std::floor(hi_c + 1e-9)));
  }
  if ((hi_u_.array() < lo_u_.array()).any()) return finish(SearchStatus::kInvalidInput, "the flight box does not meet the map window");

  const map::OccupancyMap::Cell start_cell = map_.CellOf(start_W);
  if (!map_.InWindow(start_cell)) return finish(SearchStatus::kInvalidInput, "start outside the map window");
  Eigen::Vector3i start_u = start_cell - wmin;
  if (!InBox(start_u)) {
    start_u = start_u.cwiseMax(lo_u_).cwiseMin(hi_u_);
    result.start_snapped = true;
  }

  // Local goal: the goal if it lies in the window shrunk by the margin and in the flight box,
  // else the farthest point of the segment start -> goal that does.
  Eigen::Vector3d lo = base_W.array() + options_.goal_margin_m;
  Eigen::Vector3d hi = top_W.array() - options_.goal_margin_m;
  lo = lo.cwiseMax(base_W + (lo_u_.cast<double>().array() + 0.5).matrix() * res);
  hi = hi.cwiseMin(base_W + (hi_u_.cast<double>().array() + 0.5).matrix() * res);
  hi = hi.cwiseMax(lo);
  Eigen::Vector3d local_goal = goal_W;
  if ((goal_W.array() < lo.array()).any() || (goal_W.array() > hi.array()).any()) {
    result.goal_projected = true;
    const Eigen::Vector3d d = goal_W - start_W;
    double t = 1.0;
    for (int k = 0; k < 3; ++k) {
      if (d[k] > 1e-12) t = std::min(t, (hi[k] - start_W[k]) / d[k]);
      if (d[k] < -1e-12) t = std::min(t, (lo[k] - start_W[k]) / d[k]);
    }
    local_goal = (start_W + std::max(0.0, t) * d).cwiseMax(lo).cwiseMin(hi);
  }
  Eigen::Vector3i goal_u = map_.CellOf(local_goal) - wmin;
  goal_u = goal_u.cwiseMax(lo_u_).cwiseMin(hi_u_);

  if (!Passable(start_u.x(), start_u.y(), start_u.z())) {
    if (!Snap(start_u)) return finish(SearchStatus::kStartBlocked, "no free cell within max_snap_m of the start");
    result.start_snapped = true;
  }
  if (!Passable(goal_u.x(), goal_u.y(), goal_u.z())) {
    if (!Snap(goal_u)) return finish(SearchStatus::kGoalBlocked, "no free cell within max_snap_m of the goal");
    result.goal_snapped = true;
  }
  const auto center_of = [&](const Eigen::Vector3i& u) { return map_.CellCenter(wmin + u); };
  result.local_goal_W = result.goal_snapped ? center_of(goal_u) : local_goal;

  goal_u_ = goal_u;
  const int ny = n_.y(), nz = n_.z();
  const auto id_of = [&](int x, int y, int z) { return static_cast<std::uint32_t>((x * ny + y) * nz + z); };
  const auto& moves = Moves();
  std::array<std::int32_t, 26> delta{};
  for (int k = 0; k < 26; ++k) delta[k] = (moves[k].dx * ny + moves[k].dy) * nz + moves[k].dz;

  const std::uint32_t start_id = id_of(start_u.x(), start_u.y(), start_u.z());
  const std::uint32_t goal_id = id_of(goal_u.x(), goal_u.y(), goal_u.z());
  heap_size_ = 0;
  nodes_[start_id].g = 0.0f;
  touched_[touched_count_++] = start_id;
  HeapPush(start_id, Heuristic(start_u.x(), start_u.y(), start_u.z()));
  const std::uint32_t heap_capacity = static_cast<std::uint32_t>(heap_.size());
  const bool with_clearance = options_.clearance_weight > 0.0;
  const double range_cells = options_.clearance_range_m / res;
  const double range2_cells = range_cells * range_cells;
  bool found = false;
  while (heap_size_ > 0) {
    const std::uint32_t id = HeapPop();
    if (id == goal_id) {
      found = true;
      break;
    }
    if (++result.expansions > options_.max_expansions ||
        ((result.expansions & 1023) == 0 && options_.max_time_ms > 0.0 && timer.ElapsedMs() > options_.max_time_ms)) {
      return finish(SearchStatus::kBudgetExceeded, "the search budget (max_expansions or max_time_ms) ran out");
    }
    const int ux = static_cast<int>(id) / (ny * nz);
    const int uy = (static_cast<int>(id) / nz) % ny;
    const int uz = static_cast<int>(id) % nz;
    const float g = nodes_[id].g;
    const bool interior = ux > lo_u_.x() && uy > lo_u_.y() && uz > lo_u_.z() && ux < hi_u_.x() && uy < hi_u_.y() && uz < hi_u_.z();
    for (int k = 0; k < 26; ++k) {
      const Move& m = moves[k];
      const int vx = ux + m.dx, vy = uy + m.dy, vz = uz + m.dz;
      if (!interior && !InBox(Eigen::Vector3i(vx, vy, vz))) continue;
      const std::uint32_t nid = static_cast<std::uint32_t>(static_cast<std::int32_t>(id) + delta[k]);
      Node& nb = nodes_[nid];
      if (nb.state == kClosed) continue;
      if (nb.state == kUntouched) {
        touched_[touched_count_++] = nid;
        if (!Passable(vx, vy, vz)) {
          nb.state = kClosed;  // blocked: never open it in this search
          continue;
        }
        if (heap_size_ >= heap_capacity) {
          return finish(SearchStatus::kBudgetExceeded, "the open set outgrew its capacity");
        }
        level_[nid] = 0;
        if (with_clearance) {
          const int dx = vx - start_u.x(), dy = vy - start_u.y(), dz = vz - start_u.z();
          if (static_cast<double>(dx * dx + dy * dy + dz * dz) <= range2_cells) {
            level_[nid] = static_cast<std::uint8_t>(clearance_.Level(map_, vx, vy, vz, unknown_));
          }
        }
        const float ng = g + m.cost * level_factor_[level_[nid]];
        nb.g = ng;
        parent_[nid] = static_cast<std::uint8_t>(k);
        HeapPush(nid, ng + Heuristic(vx, vy, vz));
        continue;
      }
      const float ng = g + m.cost * level_factor_[level_[nid]];
      if (ng < nb.g) {
        const std::uint32_t pos = nb.state - 1;
        const float h = heap_[pos].f - nb.g;
        nb.g = ng;
        parent_[nid] = static_cast<std::uint8_t>(k);
        HeapDecrease(pos, ng + h);
      }
    }
  }
  if (!found) return finish(SearchStatus::kNoPath, "the goal is not reachable from the start in the window");

  // Walk the parents back to the start.
  // (The search's g holds the clearance-weighted cost; cost_m is the grid length.)
  double length_cells = 0.0;
  std::uint32_t id = goal_id;
  while (true) {
    const int ux = static_cast<int>(id) / (ny * nz);
    const int uy = (static_cast<int>(id) / nz) % ny;
    const int uz = static_cast<int>(id) % nz;
    result.path.push_back(center_of(Eigen::Vector3i(ux, uy, uz)));
    if (id == start_id) break;
    length_cells += moves[parent_[id]].cost;
    id = static_cast<std::uint32_t>(static_cast<std::int32_t>(id) - delta[parent_[id]]);
  }
  result.cost_m = length_cells * res;
  std::reverse(result.path.begin(), result.path.end());
  // The exact ends where they lie in the end cells.
  if (!result.start_snapped) result.path.front() = start_W;
  if (!result.goal_snapped) {
    if (result.path.size() == 1) result.path.push_back(result.local_goal_W);
    else result.path.back() = result.local_goal_W;
  }
  finish(SearchStatus::kFound, "");
}

}  // namespace dynfly::plan

// Speed of the front end and the corridors (Release, one core). Run: build/bench/plan_benchmarks
// Targets (issue 6): A* plus pruning over a 20 x 20 x 6 m window at 0.1 m in paper_scene2
// clutter: median <= 1 ms, 99th percentile <= 5 ms (the counters median_ms and p99_ms, over
// searches from several positions in several clutter draws); one corridor polytope from 5,000
// static points <= 0.1 ms.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <memory>
#include <random>

#include "dynfly/core/time.hpp"
#include "dynfly/plan/astar.hpp"
#include "dynfly/plan/corridor.hpp"
#include "dynfly/sim/scene.hpp"
#include "dynfly/sim/world.hpp"

namespace dynfly::plan {
namespace {

// The static layer of a paper_scene2 clutter draw as a perfect sensor would leave it: every
// window cell whose center is within half a cell of a static surface (box interiors and the
// ground's top layer included), with the window centered at `center`.
struct SceneMap {
  std::unique_ptr<map::OccupancyMap> map;
  std::vector<Eigen::Vector3d> starts;
};

SceneMap BuildSceneMap(std::uint64_t seed, const Eigen::Vector3d& center) {
  const sim::Scene scene = sim::LoadScene("paper_scene2");
  sim::World world(scene.Instantiate(seed));
  map::MapOptions o;  // 20 x 20 x 6 m at 0.1 m, d_rad 0.3 m
  o.ray_range_m = 100.0;
  SceneMap s;
  s.map = std::make_unique<map::OccupancyMap>(o);
  s.map->SetRobotPosition(center).ThrowIfError();
  std::vector<Eigen::Vector3f> pts;
  const Eigen::Vector3i lo = s.map->window_min(), n = s.map->size();
  for (int x = 0; x < n.x(); ++x)
    for (int y = 0; y < n.y(); ++y)
      for (int z = 0; z < n.z(); ++z) {
        const Eigen::Vector3d c = s.map->CellCenter(lo + Eigen::Vector3i(x, y, z));
        if (c.z() > -0.1 && world.InStatic(c, 0.5 * o.resolution_m)) pts.push_back(c.cast<float>());
      }
  s.map->InsertStaticPoints(center, pts).ThrowIfError();
  // Start positions along the flight line at the altitude of the scene, moved off obstacles.
  for (double x = center.x() - 8.0; x <= center.x() + 1.0; x += 1.5) {
    for (double y : {-1.0, 0.0, 1.0}) {
      const Eigen::Vector3d p(x, y, scene.start_W.z());
      if (!s.map->Blocked(p, map::UnknownIs::kFree)) s.starts.push_back(p);
    }
  }
  return s;
}

std::vector<SceneMap>& SceneMaps() {
  static std::vector<SceneMap> maps = [] {
    std::vector<SceneMap> m;
    for (std::uint64_t seed = 1; seed <= 4; ++seed) m.push_back(BuildSceneMap(seed, Eigen::Vector3d(13.05, 0.05, 2.05)));
    return m;
  }();
  return maps;
}

double Percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<std::size_t>(q * static_cast<double>(v.size() - 1) + 0.5))];
}

// A* from each start to the scene's goal (30, 0, 2), projected onto the window border, then
// pruning; round-robin over the maps and starts. Argument 1: the default clearance cost (and
// the pruning that keeps it, as the Navigator runs them); 0: clearance_weight 0.
void BM_AStarPrunePaperScene2(benchmark::State& state) {
  auto& maps = SceneMaps();
  SearchOptions so;
  if (state.range(0) == 0) so.clearance_weight = 0.0;
  std::vector<std::unique_ptr<AStar>> searchers;
  for (auto& m : maps) searchers.push_back(std::make_unique<AStar>(*m.map, so));
  SearchResult r;
  Path pruned;
  pruned.reserve(4096);
  std::vector<double> ms;
  std::size_t k = 0, found = 0, expansions = 0, nodes = 0;
  const Eigen::Vector3d goal(30.0, 0.0, 2.0);
  for (auto _ : state) {
    const std::size_t mi = k % maps.size();
    const auto& starts = maps[mi].starts;
    const Eigen::Vector3d& start = starts[(k / maps.size()) % starts.size()];
    SteadyTimer timer;
    searchers[mi]->Search(start, goal, r);
    if (r.status == SearchStatus::kFound)
      PrunePath(*maps[mi].map, r.path, map::UnknownIs::kFree, pruned, searchers[mi]->clearance());
    ms.push_back(timer.ElapsedMs());
    benchmark::DoNotOptimize(pruned.data());
    found += r.status == SearchStatus::kFound;
    expansions += static_cast<std::size_t>(r.expansions);
    nodes += pruned.size();
    ++k;
  }
  state.counters["median_ms"] = Percentile(ms, 0.5);
  state.counters["p99_ms"] = Percentile(ms, 0.99);
  state.counters["max_ms"] = Percentile(ms, 1.0);
  state.counters["found_frac"] = static_cast<double>(found) / static_cast<double>(k);
  state.counters["expansions"] = static_cast<double>(expansions) / static_cast<double>(k);
  state.counters["pruned_nodes"] = static_cast<double>(nodes) / static_cast<double>(std::max<std::size_t>(found, 1));
  state.counters["memory_mb"] = static_cast<double>(searchers[0]->MemoryBytes()) / 1e6;
}
BENCHMARK(BM_AStarPrunePaperScene2)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

// One polytope around a 2 m seed on the flight line from 5,000 static points of the scene's
// clutter near it (a random subset of the occupied cells in the seed's box).
void BM_Polytope5000Points(benchmark::State& state) {
  auto& s = SceneMaps()[0];
  CorridorBuilder builder;
  std::vector<Eigen::Vector3d> pts;
  // A seed in free space: the first start with 2 m of free line ahead.
  Eigen::Vector3d a = s.starts.front(), b = a + Eigen::Vector3d(2.0, 0, 0);
  for (const Eigen::Vector3d& p : s.starts) {
    if (s.map->LineOfSight(p, p + Eigen::Vector3d(2.0, 0, 0), map::UnknownIs::kFree)) {
      a = p;
      b = p + Eigen::Vector3d(2.0, 0, 0);
      break;
    }
  }
  const double grow = builder.options().box_margin_m + builder.options().inflation_m;
  s.map->StaticOccupiedPoints(a.cwiseMin(b).array() - grow - 3.0, a.cwiseMax(b).array() + grow + 3.0, pts);
  std::mt19937_64 rng(1);
  std::shuffle(pts.begin(), pts.end(), rng);
  if (pts.size() > 5000) pts.resize(5000);
  Polytope poly;
  for (auto _ : state) {
    benchmark::DoNotOptimize(builder.Build(a, b, pts, &a, poly));
  }
  state.counters["points"] = static_cast<double>(pts.size());
  state.counters["planes"] = static_cast<double>(poly.planes.size());
}
BENCHMARK(BM_Polytope5000Points)->Unit(benchmark::kMicrosecond);

// The back end's two polytopes for a robot on a pruned path, gathering the static points from
// the map (what runs at 100 Hz).
void BM_CorridorAlongPath(benchmark::State& state) {
  auto& s = SceneMaps()[0];
  AStar astar(*s.map);
  CorridorBuilder builder;
  std::vector<Path> paths;
  for (const Eigen::Vector3d& start : s.starts) {
    const SearchResult r = astar.Search(start, Eigen::Vector3d(30, 0, 2));
    if (r.status != SearchStatus::kFound) continue;
    Path pruned;
    PrunePath(*s.map, r.path, map::UnknownIs::kFree, pruned);
    paths.push_back(pruned);
  }
  Corridor corridor;
  std::size_t k = 0, points = 0, rows = 0;
  for (auto _ : state) {
    const Path& p = paths[k % paths.size()];
    builder.BuildAlongPath(*s.map, p, p.front(), corridor);
    points += static_cast<std::size_t>(corridor.obstacle_points);
    rows += corridor.polytopes[0].planes.size() + (corridor.count > 1 ? corridor.polytopes[1].planes.size() : 0);
    ++k;
  }
  state.counters["points"] = static_cast<double>(points) / static_cast<double>(k);
  state.counters["planes_both"] = static_cast<double>(rows) / static_cast<double>(k);
}
BENCHMARK(BM_CorridorAlongPath)->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace dynfly::plan

BENCHMARK_MAIN();

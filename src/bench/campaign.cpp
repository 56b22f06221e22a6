#include "dynfly/bench/campaign.hpp"

#include <algorithm>
#include <atomic>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <sstream>
#include <thread>

#include <nlohmann/json.hpp>

#include "dynfly/core/stats.hpp"
#include "dynfly/core/time.hpp"

#ifndef DYNFLY_BUILD_TYPE
#define DYNFLY_BUILD_TYPE "unknown"
#endif

namespace dynfly::bench {

const char* BuildCommit();  // build_commit.cpp, generated at build time (cmake/BuildCommit.cmake)

namespace {

nlohmann::json StatJson(const Stat& s) {
  return {{"mean", s.mean}, {"median", s.median}, {"p99", s.p99}, {"max", s.max}, {"count", s.count}};
}

void Append(std::vector<double>& into, const std::vector<double>& from) { into.insert(into.end(), from.begin(), from.end()); }

}  // namespace

Stat Summarize(std::vector<double> v) {
  Stat s;
  s.count = v.size();
  if (v.empty()) return s;
  std::sort(v.begin(), v.end());
  double sum = 0;
  for (double x : v) sum += x;
  s.mean = sum / static_cast<double>(v.size());
  s.median = QuantileOfSorted(v, 0.5);
  s.p99 = QuantileOfSorted(v, 0.99);
  s.max = v.back();
  return s;
}

std::string TrialSummaryJson(const TrialResult& r) {
  nlohmann::json j;
  j["scene"] = r.scene;
  j["planner"] = r.planner;
  j["seed"] = r.seed;
  j["success"] = r.success;
  j["outcome"] = sim::OutcomeName(r.outcome);
  j["reason"] = r.reason;
  j["t_flight_s"] = r.t_flight_s;
  j["v_max_mps"] = r.v_max_mps;
  j["mean_speed_mps"] = r.mean_speed_mps;
  j["path_length_m"] = r.path_length_m;
  j["jerk_integral"] = r.jerk_integral;
  j["min_clearance_m"] = std::min(r.min_static_clearance_m, r.min_moving_clearance_m);
  j["min_static_clearance_m"] = r.min_static_clearance_m;
  j["min_moving_clearance_m"] = r.min_moving_clearance_m;
  j["end_p_W"] = {r.end_p_W.x(), r.end_p_W.y(), r.end_p_W.z()};
  j["frames"] = r.nav.frames;
  j["ticks"] = r.nav.ticks;
  j["replans"] = r.nav.replans;
  j["astar_failures"] = r.nav.astar_failures;
  j["qp_failures"] = r.nav.qp_failures;
  j["corridor_narrowed"] = r.nav.corridor_narrowed;
  j["corridor_drops"] = r.nav.corridor_drops;
  j["holds"] = r.nav.holds;
  j["refused_frames"] = r.nav.refused_frames;
  j["latency_measured"] = r.latency_measured;
  const double tp = static_cast<double>(r.det_tp), fp = static_cast<double>(r.det_fp), fn = static_cast<double>(r.det_fn);
  j["detection"] = {{"iou", tp + fp + fn > 0 ? tp / (tp + fp + fn) : 0.0},
                    {"precision", tp + fp > 0 ? tp / (tp + fp) : 0.0},
                    {"recall", tp + fn > 0 ? tp / (tp + fn) : 0.0}};
  const StageSamples& t = r.times;
  j["t_per_ms"] = Summarize(t.perception).mean;
  j["t_replan_ms"] = Summarize(t.replan).mean;
  j["stages_ms"] = {{"detect", StatJson(Summarize(t.detect))},     {"track", StatJson(Summarize(t.track))},
                    {"map", StatJson(Summarize(t.map))},           {"astar", StatJson(Summarize(t.astar))},
                    {"corridor", StatJson(Summarize(t.corridor))}, {"qp", StatJson(Summarize(t.qp))},
                    {"mpc", StatJson(Summarize(t.mpc))},           {"flatness", StatJson(Summarize(t.flatness))},
                    {"perception", StatJson(Summarize(t.perception))}, {"replan", StatJson(Summarize(t.replan))},
                    {"latency", StatJson(Summarize(t.latency))}};
  return j.dump(2);
}

CellSummary SummarizeCell(const std::vector<const TrialResult*>& trials) {
  CellSummary c;
  if (trials.empty()) return c;
  c.scene = trials.front()->scene;
  c.planner = trials.front()->planner;
  StageSamples all;
  double tp = 0, fp = 0, fn = 0;
  c.min_clearance_m = 1e9;
  for (const TrialResult* t : trials) {
    ++c.trials;
    switch (t->outcome) {
      case sim::Outcome::kSuccess: ++c.successes; break;
      case sim::Outcome::kCollisionStatic: ++c.collisions_static; break;
      case sim::Outcome::kCollisionMoving: ++c.collisions_moving; break;
      case sim::Outcome::kTimeout: ++c.timeouts; break;
      default: ++c.other_failures; break;
    }
    if (t->success) {
      c.t_flight_s += t->t_flight_s;
      c.v_max_mps += t->v_max_mps;
      c.path_length_m += t->path_length_m;
      c.mean_speed_mps += t->mean_speed_mps;
      c.jerk_integral += t->jerk_integral;
    } else {
      c.failures.emplace_back(t->seed, std::string(sim::OutcomeName(t->outcome)) + ": " + t->reason);
    }
    c.v_max_overall_mps = std::max(c.v_max_overall_mps, t->v_max_mps);
    c.min_clearance_m = std::min({c.min_clearance_m, t->min_static_clearance_m, t->min_moving_clearance_m});
    c.qp_failures += t->nav.qp_failures;
    c.corridor_narrowed += t->nav.corridor_narrowed;
    c.corridor_drops += t->nav.corridor_drops;
    c.ticks += t->nav.ticks;
    tp += static_cast<double>(t->det_tp);
    fp += static_cast<double>(t->det_fp);
    fn += static_cast<double>(t->det_fn);
    const StageSamples& s = t->times;
    Append(all.detect, s.detect);
    Append(all.track, s.track);
    Append(all.map, s.map);
    Append(all.astar, s.astar);
    Append(all.corridor, s.corridor);
    Append(all.qp, s.qp);
    Append(all.mpc, s.mpc);
    Append(all.flatness, s.flatness);
    Append(all.perception, s.perception);
    Append(all.replan, s.replan);
    Append(all.latency, s.latency);
  }
  if (c.successes > 0) {
    const double k = c.successes;
    c.t_flight_s /= k;
    c.v_max_mps /= k;
    c.path_length_m /= k;
    c.mean_speed_mps /= k;
    c.jerk_integral /= k;
  }
  c.success_rate = static_cast<double>(c.successes) / c.trials;
  c.det_iou = tp + fp + fn > 0 ? tp / (tp + fp + fn) : 0.0;
  c.det_precision = tp + fp > 0 ? tp / (tp + fp) : 0.0;
  c.det_recall = tp + fn > 0 ? tp / (tp + fn) : 0.0;
  c.detect = Summarize(all.detect);
  c.track = Summarize(all.track);
  c.map = Summarize(all.map);
  c.astar = Summarize(all.astar);
  c.corridor = Summarize(all.corridor);
  c.qp = Summarize(all.qp);
  c.mpc = Summarize(all.mpc);
  c.flatness = Summarize(all.flatness);
  c.perception = Summarize(all.perception);
  c.replan = Summarize(all.replan);
  c.latency = Summarize(all.latency);
  c.t_per_ms = c.perception.mean;
  c.t_replan_ms = c.replan.mean;
  return c;
}

CampaignResult RunCampaign(const CampaignOptions& options, const std::function<void(int, int)>& progress) {
  if (options.trials < 1) throw Error("trials must be at least 1");
  if (options.jobs < 1) throw Error("jobs must be at least 1");
  if (options.scenes.empty() || options.planners.empty()) throw Error("give at least one scene and one planner");
  std::vector<sim::Scene> scenes;
  for (const std::string& s : options.scenes) scenes.push_back(sim::LoadScene(s));
  std::vector<system::Planner> planners;
  for (const std::string& p : options.planners) planners.push_back(system::ParsePlanner(p));
  struct Job {
    std::size_t scene, planner;
    std::uint64_t seed;
  };
  std::vector<Job> jobs;
  for (std::size_t s = 0; s < scenes.size(); ++s)
    for (std::size_t p = 0; p < planners.size(); ++p)
      for (int i = 0; i < options.trials; ++i) jobs.push_back({s, p, options.seed + static_cast<std::uint64_t>(i)});

  CampaignResult result;
  result.options = options;
  result.trials.resize(jobs.size());
  std::atomic<std::size_t> next{0};
  std::atomic<int> done{0};
  std::mutex mutex;
  std::string first_error;
  SteadyTimer wall;
  const auto worker = [&] {
    while (true) {
      const std::size_t k = next.fetch_add(1);
      if (k >= jobs.size()) return;
      TrialOptions to;
      to.planner = planners[jobs[k].planner];
      to.seed = jobs[k].seed;
      to.latency = options.latency;
      try {
        result.trials[k] = RunTrial(scenes[jobs[k].scene], to);
        // Keep the flown path at 10 Hz for the top views; drop the rest of the states.
        auto& traj = result.trials[k].trajectory;
        std::vector<VehicleState> decimated;
        double last = -1.0;
        for (const VehicleState& s : traj) {
          if (s.t_s - last >= 0.1 - 1e-9) {
            decimated.push_back(s);
            last = s.t_s;
          }
        }
        traj.swap(decimated);
      } catch (const std::exception& e) {
        std::lock_guard<std::mutex> lock(mutex);
        if (first_error.empty()) first_error = e.what();
      }
      const int d = ++done;
      if (progress) {
        std::lock_guard<std::mutex> lock(mutex);
        progress(d, static_cast<int>(jobs.size()));
      }
    }
  };
  std::vector<std::thread> threads;
  for (int j = 0; j < std::min<int>(options.jobs, static_cast<int>(jobs.size())); ++j) threads.emplace_back(worker);
  for (std::thread& t : threads) t.join();
  if (!first_error.empty()) throw Error("a trial failed to run: " + first_error);
  result.wall_s = wall.ElapsedMs() / 1000.0;
  for (std::size_t s = 0; s < scenes.size(); ++s)
    for (std::size_t p = 0; p < planners.size(); ++p) {
      std::vector<const TrialResult*> cell;
      for (std::size_t k = 0; k < jobs.size(); ++k)
        if (jobs[k].scene == s && jobs[k].planner == p) cell.push_back(&result.trials[k]);
      result.cells.push_back(SummarizeCell(cell));
    }
  return result;
}

std::string FormatTable(const CampaignResult& r) {
  std::ostringstream o;
  char buf[256];
  const auto& cells = r.cells;
  o << "| metric |";
  for (const CellSummary& c : cells) o << " " << c.scene << ": " << c.planner << " |";
  o << "\n|---|";
  for (std::size_t i = 0; i < cells.size(); ++i) o << "---|";
  o << "\n";
  const auto row = [&](const char* name, const std::function<std::string(const CellSummary&)>& f) {
    o << "| " << name << " |";
    for (const CellSummary& c : cells) o << " " << f(c) << " |";
    o << "\n";
  };
  const auto num = [&](double v, const char* fmt) {
    std::snprintf(buf, sizeof(buf), fmt, v);
    return std::string(buf);
  };
  row("r (success rate)", [&](const CellSummary& c) { return num(c.success_rate, "%.2f") + " (" + std::to_string(c.successes) + "/" + std::to_string(c.trials) + ")"; });
  row("T_per (ms)", [&](const CellSummary& c) { return c.planner == "ipc" ? std::string("--") : num(c.t_per_ms, "%.2f"); });
  row("T_replan (ms)", [&](const CellSummary& c) { return num(c.t_replan_ms, "%.2f"); });
  row("T_flight (s), successful", [&](const CellSummary& c) { return c.successes ? num(c.t_flight_s, "%.2f") : std::string("--"); });
  row("v_max (m/s), successful", [&](const CellSummary& c) { return c.successes ? num(c.v_max_mps, "%.2f") : std::string("--"); });
  row("collisions static / moving", [&](const CellSummary& c) { return std::to_string(c.collisions_static) + " / " + std::to_string(c.collisions_moving); });
  row("timeouts", [&](const CellSummary& c) { return std::to_string(c.timeouts); });
  row("min clearance (m)", [&](const CellSummary& c) { return num(c.min_clearance_m, "%.2f"); });
  row("latency median / p99 (ms)", [&](const CellSummary& c) { return num(c.latency.median, "%.2f") + " / " + num(c.latency.p99, "%.2f"); });
  row("QP median / p99 (ms)", [&](const CellSummary& c) { return num(c.qp.median, "%.3f") + " / " + num(c.qp.p99, "%.3f"); });
  row("QP fallbacks / corridor narrowed / dropped / ticks", [&](const CellSummary& c) {
    return std::to_string(c.qp_failures) + " / " + std::to_string(c.corridor_narrowed) + " / " +
           std::to_string(c.corridor_drops) + " / " + std::to_string(c.ticks);
  });
  row("detection IoU", [&](const CellSummary& c) { return c.planner == "ipc" ? std::string("--") : num(c.det_iou, "%.2f"); });
  return o.str();
}

std::string MachineJson() {
  nlohmann::json m;
  std::string cpu = "unknown";
  std::ifstream info("/proc/cpuinfo");
  for (std::string line; std::getline(info, line);) {
    if (line.rfind("model name", 0) == 0) {
      cpu = line.substr(line.find(':') + 2);
      break;
    }
  }
  m["cpu"] = cpu;
  m["cores"] = std::thread::hardware_concurrency();
  m["compiler"] = std::string("g++ ") + __VERSION__;
  m["build_type"] = DYNFLY_BUILD_TYPE;
  m["commit"] = BuildCommit();
  return m.dump();
}

void WriteCampaign(const CampaignResult& r, const std::string& out_dir) {
  std::filesystem::create_directories(out_dir);
  const auto open = [&](const char* name) {
    const std::string path = (std::filesystem::path(out_dir) / name).string();
    std::ofstream f(path);
    if (!f) throw Error(path + ": cannot write");
    return f;
  };
  nlohmann::json results = nlohmann::json::array();
  for (const CellSummary& c : r.cells) {
    nlohmann::json j;
    j["scene"] = c.scene;
    j["planner"] = c.planner;
    j["trials"] = c.trials;
    j["successes"] = c.successes;
    j["success_rate"] = c.success_rate;
    j["t_per_ms"] = c.t_per_ms;
    j["t_replan_ms"] = c.t_replan_ms;
    j["t_flight_s"] = c.t_flight_s;
    j["t_flight_over"] = "successful trials";
    j["v_max_mps"] = c.v_max_mps;
    j["v_max_overall_mps"] = c.v_max_overall_mps;
    j["collisions"] = {{"static", c.collisions_static}, {"moving", c.collisions_moving}};
    j["timeouts"] = c.timeouts;
    j["other_failures"] = c.other_failures;
    j["min_clearance_m"] = c.min_clearance_m;
    j["path_length_m"] = c.path_length_m;
    j["mean_speed_mps"] = c.mean_speed_mps;
    j["jerk_integral"] = c.jerk_integral;
    j["qp_failures"] = c.qp_failures;
    j["corridor_narrowed"] = c.corridor_narrowed;
    j["corridor_drops"] = c.corridor_drops;
    j["ticks"] = c.ticks;
    j["detection"] = {{"iou", c.det_iou}, {"precision", c.det_precision}, {"recall", c.det_recall}};
    j["stages_ms"] = {{"detect", StatJson(c.detect)},     {"track", StatJson(c.track)},   {"map", StatJson(c.map)},
                      {"astar", StatJson(c.astar)},       {"corridor", StatJson(c.corridor)}, {"qp", StatJson(c.qp)},
                      {"mpc", StatJson(c.mpc)},           {"flatness", StatJson(c.flatness)},
                      {"perception", StatJson(c.perception)}, {"replan", StatJson(c.replan)}};
    j["latency_ms"] = StatJson(c.latency);
    nlohmann::json fails = nlohmann::json::array();
    for (const auto& [seed, reason] : c.failures) fails.push_back({{"seed", seed}, {"reason", reason}});
    j["failures"] = fails;
    results.push_back(j);
  }
  nlohmann::json doc;
  doc["results"] = results;
  doc["machine"] = nlohmann::json::parse(MachineJson());
  doc["trials_per_cell"] = r.options.trials;
  doc["base_seed"] = r.options.seed;
  doc["jobs"] = r.options.jobs;
  doc["latency"] = r.options.latency;
  doc["wall_s"] = r.wall_s;
  open("results.json") << doc.dump(2) << "\n";

  auto csv = open("trials.csv");
  csv << "scene,planner,seed,outcome,success,t_flight_s,v_max_mps,mean_speed_mps,path_length_m,min_static_clearance_m,"
         "min_moving_clearance_m,t_per_ms,t_replan_ms,latency_median_ms,qp_failures,corridor_narrowed,corridor_drops,"
         "ticks,reason\n";
  for (const TrialResult& t : r.trials) {
    std::string reason = t.reason;
    std::replace(reason.begin(), reason.end(), '"', '\'');
    csv << t.scene << "," << t.planner << "," << t.seed << "," << sim::OutcomeName(t.outcome) << ","
        << (t.success ? 1 : 0) << "," << t.t_flight_s << "," << t.v_max_mps << "," << t.mean_speed_mps << ","
        << t.path_length_m << "," << t.min_static_clearance_m << "," << t.min_moving_clearance_m << ","
        << Summarize(t.times.perception).mean << "," << Summarize(t.times.replan).mean << ","
        << Summarize(t.times.latency).median << "," << t.nav.qp_failures << "," << t.nav.corridor_narrowed << ","
        << t.nav.corridor_drops << "," << t.nav.ticks << ",\"" << reason << "\"\n";
  }
  auto traj = open("trajectories.csv");
  traj << "scene,planner,seed,t_s,x,y,z,speed_mps\n";
  for (const TrialResult& t : r.trials)
    for (const VehicleState& s : t.trajectory)
      traj << t.scene << "," << t.planner << "," << t.seed << "," << s.t_s << "," << s.T_WB.p.x() << "," << s.T_WB.p.y() << ","
           << s.T_WB.p.z() << "," << s.v_WB_W.norm() << "\n";
}

}  // namespace dynfly::bench

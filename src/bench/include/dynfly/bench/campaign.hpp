// Campaigns of closed-loop trials and their reports (spec 50): scenes x planners x trials,
// trials run in parallel threads (each trial is one thread: its stage times are computation on
// one core), the paper's Table I with the planners side by side, results.json (the keys of
// spec 50 and a machine block), trials.csv, and the flown trajectories for the plots.
#pragma once

#include <functional>
#include <string>
#include <vector>

#include "dynfly/bench/trial.hpp"

namespace dynfly::bench {

struct Stat {
  double mean = 0.0, median = 0.0, p99 = 0.0, max = 0.0;
  std::size_t count = 0;
};
Stat Summarize(std::vector<double> v);

// The summary of one trial as JSON text (`dynfly run`'s summary.json).
std::string TrialSummaryJson(const TrialResult& r);

struct CampaignOptions {
  std::vector<std::string> scenes{"paper_scene1"};
  std::vector<std::string> planners{"dynipc"};
  int trials = 30;                 // per (scene, planner); the paper's protocol
  std::uint64_t seed = 1;          // trial i uses seed + i, the same for every planner
  int jobs = 1;                    // trials in parallel (threads)
  std::string latency = "none";
};

// One (scene, planner) cell of the table, over its trials.
struct CellSummary {
  std::string scene, planner;
  int trials = 0, successes = 0, collisions_static = 0, collisions_moving = 0, timeouts = 0, other_failures = 0;
  double success_rate = 0.0;
  double t_per_ms = 0.0, t_replan_ms = 0.0;  // means over every frame / replanning of every trial
  double t_flight_s = 0.0;                   // mean over the SUCCESSFUL trials (as the paper)
  double v_max_mps = 0.0;                    // mean over the successful trials of each trial's maximum speed
  double v_max_overall_mps = 0.0;            // the largest speed of any trial
  double min_clearance_m = 0.0;              // the smallest clearance of any trial (static or moving)
  double path_length_m = 0.0, mean_speed_mps = 0.0, jerk_integral = 0.0;  // means over successful trials
  std::uint64_t qp_failures = 0, corridor_narrowed = 0, corridor_drops = 0, ticks = 0;
  double det_iou = 0.0, det_precision = 0.0, det_recall = 0.0;  // summed over the trials
  Stat detect, track, map, astar, corridor, qp, mpc, flatness, perception, replan, latency;
  std::vector<std::pair<std::uint64_t, std::string>> failures;  // seed, reason
};

struct CampaignResult {
  CampaignOptions options;
  std::vector<TrialResult> trials;  // scene-major, then planner, then seed
  std::vector<CellSummary> cells;   // scene-major, then planner
  double wall_s = 0.0;
};

// Runs every trial. `progress(done, total)` is called after each trial (from the worker that ran
// it, serialized). Throws dynfly::Error for an unknown scene or planner before any trial runs.
CampaignResult RunCampaign(const CampaignOptions& options, const std::function<void(int, int)>& progress = {});
CellSummary SummarizeCell(const std::vector<const TrialResult*>& trials);

// The paper's Table I layout: one row per metric, one column per (scene, planner).
std::string FormatTable(const CampaignResult& r);
// Writes results.json, trials.csv and trajectories.csv into out_dir (created).
void WriteCampaign(const CampaignResult& r, const std::string& out_dir);
// CPU model, cores, compiler, build type, commit: the machine block of results.json (JSON text).
std::string MachineJson();

}  // namespace dynfly::bench

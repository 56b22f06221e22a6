// The replay of a flight (docs/replay.md): `DIR/replay.jsonl`, one JSON object per line.
// Line 1 is the header (scene, planner, seed, start, goal, bounds, ground, the static
// primitives, the moving objects' names and shapes). Then one "frame" record per sensor frame
// the Navigator processed, in time order: vehicle state, the frame's points (decimated to at
// most max_points, in W) with the detector's label and the truth, the true moving objects, the
// tracks with their predicted centers over the horizon, the reference path, the corridor
// polytopes as half-spaces, the MPC's predicted positions, the command, and the stage times.
// The last line is the "end" record (outcome, reason, where it ended).
#pragma once

#include <cstdint>
#include <fstream>
#include <string>
#include <vector>

#include "dynfly/bench/trial.hpp"

namespace dynfly::bench {

class ReplayWriter {
 public:
  // Opens DIR/replay.jsonl (DIR is created). Throws dynfly::Error if it cannot be written.
  ReplayWriter(const std::string& dir, const sim::Scene& scene, const TrialOptions& options, int max_points = 1500);
  // The observer for RunTrial: writes a frame record whenever a frame was processed.
  TrialObserver Observer();
  // The final record.
  void Finish(const TrialResult& result);
  const std::string& path() const { return path_; }
  std::uint64_t records() const { return records_; }

 private:
  void WriteFrame(const sim::Simulator& sim, const system::Navigator& nav, const sim::SensorFrame& frame,
                  const RateThrustCommand* cmd);  // cmd nullptr: no tick followed the frame
  std::string path_;
  std::ofstream out_;
  int max_points_;
  std::uint64_t records_ = 0;
  static constexpr int kDynBlock = 2;                // dynamic-layer cells per displayed block edge
  static constexpr std::size_t kMaxDynBlocks = 4000;  // blocks per frame record
  std::vector<map::OccupancyMap::Cell> dyn_cells_;   // reused buffers
  std::vector<Eigen::Vector3i> dyn_blocks_;
};

}  // namespace dynfly::bench

// Sensor recordings in a SemanticKITTI-style layout (docs/recording.md), so the detector and
// tracker evaluations run the same way on simulated and on real data.
//
//   DIR/velodyne/NNNNNN.bin   float32 x, y, z, time offset [s]; sensor frame S at the stamp
//   DIR/labels/NNNNNN.label   uint32 per point: low 16 bits 9 static / 251 moving, high 16 the object id
//   DIR/poses.txt             KITTI 3x4 row-major T_WS per frame, as odometry measured it
//   DIR/poses_true.txt        the same, ground truth
//   DIR/times.txt             frame stamps [s]
//   DIR/calib.txt             Tr (identity: poses are sensor poses) and T_BS
//   DIR/objects.csv           true state of every moving object at every frame time
//   DIR/sequence.json         scene, seed, sensor and counts
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "dynfly/sim/simulator.hpp"

namespace dynfly::sim {

struct RecordOptions {
  std::string out_dir;
  std::uint64_t seed = 0;
  double duration_s = 0.0;  // 0: the whole flight (straight: length / speed), capped by time_limit_s
  double speed_mps = 0.0;   // 0: the scene's reference_speed_mps (straight line only)
  // The flight to record: empty for the straight start-to-goal line; otherwise the vehicle's
  // states of a flight already flown (a closed-loop trial's true trajectory), followed
  // kinematically with the same seed, so the world moves as it did in that flight.
  std::vector<VehicleState> flown;
  std::string flown_by;  // who flew `flown` (e.g. "dynipc-oracle"), for sequence.json
  Status Validate() const;
};

struct RecordSummary {
  std::uint64_t frames = 0;
  std::uint64_t points = 0;
  std::uint64_t moving_points = 0;
  std::uint64_t rays = 0;
  double sim_duration_s = 0.0;
  double wall_s = 0.0;       // total wall time, including writing files
  double sim_wall_s = 0.0;   // wall time of the simulation alone (sensors + world + vehicle)
  TrialStatus status;        // what the recorded path met (collisions do not stop a recording)
};

// Flies the vehicle kinematically along the straight start-to-goal line, or along the states
// of `options.flown`, and writes the sensor stream. Throws dynfly::Error on invalid options or
// when a file cannot be written.
RecordSummary Record(const Scene& scene, const RecordOptions& options);

}  // namespace dynfly::sim

// Simulated odometry (spec 10): by default the true pose and velocity; optionally Gaussian
// noise, a fixed delay and random dropouts, to test robustness.
#pragma once

#include <deque>
#include <optional>
#include <random>
#include <vector>

#include "dynfly/core/options.hpp"
#include "dynfly/core/state.hpp"

namespace dynfly::sim {

struct OdometryOptions {
  double rate_hz = 100.0;             // measurement rate; LIO output rate class
  double position_noise_m = 0.0;      // Gaussian sigma per axis; 0: ground truth (the paper)
  double velocity_noise_mps = 0.0;    // Gaussian sigma per axis
  double attitude_noise_rad = 0.0;    // Gaussian sigma of a small rotation per axis
  double delay_s = 0.0;               // a measurement of time t is delivered at t + delay
  double dropout_probability = 0.0;   // chance that a measurement is lost

  template <class Self, class V>
  static void VisitFields(Self& s, V& v) {
    v("rate_hz", s.rate_hz, "Hz", "measurement rate");
    v("position_noise_m", s.position_noise_m, "m", "Gaussian position noise sigma per axis");
    v("velocity_noise_mps", s.velocity_noise_mps, "m/s", "Gaussian velocity noise sigma per axis");
    v("attitude_noise_rad", s.attitude_noise_rad, "rad", "Gaussian attitude noise sigma per axis");
    v("delay_s", s.delay_s, "s", "delivery delay of each measurement");
    v("dropout_probability", s.dropout_probability, "-", "probability that a measurement is lost");
  }
  Status Validate() const;
};

class OdometrySource {
 public:
  OdometrySource(const OdometryOptions& options, std::uint64_t seed);

  // Time of the next measurement [s].
  double NextMeasurementTimeS() const { return static_cast<double>(next_index_) / options_.rate_hz; }
  // Takes the measurement of the true state (at NextMeasurementTimeS) and queues it for delivery.
  void Measure(const VehicleState& truth);
  // A noisy measurement of `truth` now, not queued (what a recording stores for a frame).
  Odometry Corrupt(const VehicleState& truth);
  // Appends to `out` every queued measurement due by t_s (measurement time + delay <= t_s).
  void Deliver(double t_s, std::vector<Odometry>& out);

  std::size_t dropped() const { return dropped_; }

 private:
  OdometryOptions options_;
  std::mt19937_64 rng_;
  std::uint64_t next_index_ = 0;
  std::deque<Odometry> queue_;
  std::size_t dropped_ = 0;
};

}  // namespace dynfly::sim

// Time: simulated/sensor time is a double in seconds (spec 00); compute time is measured with a
// steady clock and reported separately.
#pragma once

#include <chrono>

namespace dynfly {

// Measures compute time with std::chrono::steady_clock.
class SteadyTimer {
 public:
  SteadyTimer() : start_(Clock::now()) {}
  void Restart() { start_ = Clock::now(); }
  double ElapsedS() const { return std::chrono::duration<double>(Clock::now() - start_).count(); }
  double ElapsedMs() const { return 1e3 * ElapsedS(); }

 private:
  using Clock = std::chrono::steady_clock;
  Clock::time_point start_;
};

}  // namespace dynfly

// Small numeric helpers for hot loops.
#pragma once

namespace dynfly {

// floor() as an int without a libm call (the baseline x86-64 target has no SSE4.1 round).
// Precondition: the result fits in an int.
inline int FloorToInt(double x) {
  const int i = static_cast<int>(x);
  return i - (x < static_cast<double>(i) ? 1 : 0);
}
inline int FloorToInt(float x) {
  const int i = static_cast<int>(x);
  return i - (x < static_cast<float>(i) ? 1 : 0);
}

}  // namespace dynfly

// Sample quantiles, one definition for every report (the benchmark tables, run summaries,
// eval-detect and eval-track): linear interpolation between the order statistics,
// x_(floor(h)) + (h - floor(h)) (x_(floor(h)+1) - x_(floor(h))) with h = q (n - 1) over the
// sorted sample (Hyndman and Fan's type 7, numpy's default). The median of an even count is the
// mean of the middle two; q = 0 and q = 1 give the minimum and the maximum.
#pragma once

#include <vector>

namespace dynfly {

// `sorted` in ascending order; q is clamped to [0, 1] (NaN: 0.5); an empty sample gives 0.
// O(1).
double QuantileOfSorted(const std::vector<double>& sorted, double q);
// The same over an unsorted sample (sorted here: O(n log n)).
double Quantile(std::vector<double> values, double q);

}  // namespace dynfly

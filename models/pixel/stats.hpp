// Per-shot counters with the Monte Carlo standard error of their mean. Shots are
// independent (each window starts from an independent stationary state), so the
// shot-to-shot spread gives the error directly.
#pragma once

#include <cmath>
#include <cstdint>

namespace dtof::pixel {

__extension__ using uint128 = unsigned __int128;

// Exact integer sums, so that partial statistics (the workers of `run -j`)
// merge into exactly the statistic of all their shots, in any grouping.
struct CountStat {
  std::uint64_t n = 0, sum = 0;
  uint128 sum_sq = 0;
  void add(std::uint64_t x) {
    ++n;
    sum += x;
    sum_sq += static_cast<uint128>(x) * x;
  }
  void add(const CountStat& o) {
    n += o.n;
    sum += o.sum;
    sum_sq += o.sum_sq;
  }
  double mean() const { return n ? static_cast<double>(sum) / static_cast<double>(n) : 0.0; }
  double stderr_mean() const {
    if (n < 2) return 0.0;
    const double m = mean();
    const double var =
        std::fmax(0.0, (static_cast<double>(sum_sq) - static_cast<double>(n) * m * m) /
                           static_cast<double>(n - 1));
    return std::sqrt(var / static_cast<double>(n));
  }
};

}  // namespace dtof::pixel

// Per-shot counters with the Monte Carlo standard error of their mean. Shots are
// independent (each window starts from an independent stationary state), so the
// shot-to-shot spread gives the error directly.
#pragma once

#include <cmath>
#include <cstdint>

namespace dtof::pixel {

struct CountStat {
  std::uint64_t n = 0;
  double sum = 0, sum_sq = 0;
  void add(double x) {
    ++n;
    sum += x;
    sum_sq += x * x;
  }
  double mean() const { return n ? sum / static_cast<double>(n) : 0.0; }
  double stderr_mean() const {
    if (n < 2) return 0.0;
    const double m = mean();
    const double var =
        std::fmax(0.0, (sum_sq - static_cast<double>(n) * m * m) / static_cast<double>(n - 1));
    return std::sqrt(var / static_cast<double>(n));
  }
};

}  // namespace dtof::pixel

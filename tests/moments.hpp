// Mean and standard error of the mean of a per-window count, for the kernel
// tests' comparisons with closed forms.
#pragma once

#include <algorithm>
#include <cmath>

struct Moments {
  double n = 0, sum = 0, sum2 = 0;
  void add(double x) {
    n += 1;
    sum += x;
    sum2 += x * x;
  }
  double mean() const { return sum / n; }
  double se() const {
    const double m = mean();
    return std::sqrt(std::max(0.0, sum2 / n - m * m) / (n - 1));
  }
};

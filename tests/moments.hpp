// Sample moments and the k-sigma check of the statistical tests. A check is a
// function returning an AssertionResult, so that the positive test and its
// negative twin (the same check on a deliberately wrong model, which must fail)
// run the very same code.
#pragma once

#include <gtest/gtest.h>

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

// |observed - expected| <= k se, with the numbers in the message either way.
inline ::testing::AssertionResult within_sigmas(double observed, double expected, double se,
                                                double k = 3) {
  const double z = (observed - expected) / se;
  auto result = std::fabs(observed - expected) <= k * se ? ::testing::AssertionSuccess()
                                                         : ::testing::AssertionFailure();
  return result << observed << " against " << expected << " +- " << k << " x " << se << " (" << z
                << " se)";
}

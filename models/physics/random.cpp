#include "physics/random.hpp"

#include <cmath>

namespace dtof::rng {

double Rng::normal() {
  // Marsaglia polar method.
  for (;;) {
    const double u = 2.0 * uniform() - 1.0, v = 2.0 * uniform() - 1.0;
    const double s = u * u + v * v;
    if (s > 0.0 && s < 1.0) return u * std::sqrt(-2.0 * std::log(s) / s);
  }
}

std::uint64_t Rng::poisson(double mean) {
  if (!(mean > 0.0)) return 0;
  if (mean < 12.0) {
    // Inversion by sequential search: exact, cheap for small means.
    double p = std::exp(-mean), cdf = p, u = uniform();
    std::uint64_t k = 0;
    while (u > cdf && p > 0.0) {
      ++k;
      p *= mean / static_cast<double>(k);
      cdf += p;
    }
    return k;
  }
  // PTRS: transformed rejection with squeeze (Hoermann 1993), exact for mean >= 10.
  // Its constants depend on the mean only, and a run asks with the same mean
  // every shot (the impinging photons): kept for the last mean, per thread.
  struct Setup {
    double mean = -1, loglam = 0, b = 0, a = 0, invalpha = 0, vr = 0;
  };
  thread_local Setup c;
  if (mean != c.mean) {
    const double slam = std::sqrt(mean);
    c.mean = mean;
    c.loglam = std::log(mean);
    c.b = 0.931 + 2.53 * slam;
    c.a = -0.059 + 0.02483 * c.b;
    c.invalpha = 1.1239 + 1.1328 / (c.b - 3.4);
    c.vr = 0.9277 - 3.6224 / (c.b - 2.0);
  }
  const double loglam = c.loglam, b = c.b, a = c.a, invalpha = c.invalpha, vr = c.vr;
  for (;;) {
    const double u = uniform() - 0.5, v = uniform();
    const double us = 0.5 - std::fabs(u);
    const double k = std::floor((2.0 * a / us + b) * u + mean + 0.43);
    if (us >= 0.07 && v <= vr) return static_cast<std::uint64_t>(k);
    if (k < 0.0 || (us < 0.013 && v > us)) continue;
    if (std::log(v) + std::log(invalpha) - std::log(a / (us * us) + b) <=
        -mean + k * loglam - std::lgamma(k + 1.0))
      return static_cast<std::uint64_t>(k);
  }
}

}  // namespace dtof::rng

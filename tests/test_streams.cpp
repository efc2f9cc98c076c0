// Random-access photon streams: Poisson statistics, exact echo sampling, and
// independence of the photons from the order in which they are asked for.
#include <gtest/gtest.h>

#include <algorithm>
#include <utility>
#include <vector>
#include <cmath>

#include "physics/random.hpp"
#include "pixel/photon_source.hpp"

namespace {

// Asymptotic p-value of the one-sample Kolmogorov-Smirnov statistic D for n
// samples (Stephens' small-n correction; Boost 1.74 has no KS distribution).
double ks_p_value(double d, double n) {
  const double x = (std::sqrt(n) + 0.12 + 0.11 / std::sqrt(n)) * d;
  double p = 0;
  for (int k = 1; k <= 100; ++k) p += 2 * ((k % 2) ? 1 : -1) * std::exp(-2.0 * k * k * x * x);
  return std::clamp(p, 0.0, 1.0);
}

using dtof::pixel::kNever;
using dtof::pixel::PhotonKind;
using dtof::pixel::PhotonSourceConfig;
using dtof::pixel::PhotonStream;
using dtof::pixel::PoissonStream;

TEST(Streams, PoissonCountsHaveMeanAndVarianceOfTheRate) {
  const double rate = 3.7e8, window = 100e-9, mu = rate * window;  // 37 per window
  const int n = 20000;
  double sum = 0, sum_sq = 0;
  PoissonStream s;
  for (int i = 0; i < n; ++i) {
    s.reset(rate, dtof::rng::hash_words({1, static_cast<std::uint64_t>(i)}));
    int k = 0;
    for (double t = s.next_after(0, window); t != kNever; t = s.next_after(t, window)) ++k;
    sum += k;
    sum_sq += double(k) * k;
  }
  const double mean = sum / n, var = sum_sq / n - mean * mean;
  EXPECT_NEAR(mean, mu, 3 * std::sqrt(mu / n));
  // Var of the sample variance of a Poisson: ~ (mu + 2 mu^2) / n.
  EXPECT_NEAR(var, mu, 3 * std::sqrt((mu + 2 * mu * mu) / n));
}

TEST(Streams, SkippingAheadGivesTheSamePhotons) {
  PhotonSourceConfig cfg;
  cfg.background_rate_hz = 1e9;
  cfg.echo = {50.0, 20e-9};
  const dtof::phys::Envelope env{dtof::phys::EnvelopeParams{}};
  PhotonStream a(env, cfg), b(env, cfg);
  const dtof::rng::StreamKey key{3, 1, 2, 4};
  a.reset(key);
  b.reset(key);
  const std::vector<double> all = a.all_before(64e-9);
  // Ask b only for the first photon after a few scattered instants.
  for (double x : {30e-9, 1e-9, 19.9e-9, 45e-9, 0.0}) {
    const double t = b.next_after(x, 64e-9);
    const auto it = std::upper_bound(all.begin(), all.end(), x);
    EXPECT_EQ(t, it == all.end() ? kNever : *it) << x;
  }
}

TEST(Streams, PhotonsAreTaggedWithTheStreamTheyCameFrom) {
  // The merged stream is the union of a background-only and an echo-only one
  // (same keys), and each photon carries the kind of the stream it came from.
  const dtof::phys::Envelope env{dtof::phys::EnvelopeParams{}};
  PhotonSourceConfig both, background, echo;
  both.background_rate_hz = background.background_rate_hz = 2e8;
  both.echo = echo.echo = {20.0, 20e-9};
  const dtof::rng::StreamKey key{5, 0, 1, 7};
  std::vector<std::pair<double, PhotonKind>> tagged, expected;
  for (auto* cfg : {&background, &echo}) {
    PhotonStream s(env, *cfg);
    s.reset(key);
    for (double t : s.all_before(64e-9))
      expected.emplace_back(t, cfg == &echo ? PhotonKind::echo : PhotonKind::background);
  }
  std::sort(expected.begin(), expected.end());
  PhotonStream s(env, both);
  s.reset(key);
  s.for_each_before(64e-9, [&](double t, PhotonKind k) { tagged.emplace_back(t, k); });
  std::size_t echoes = 0;
  for (const auto& p : tagged) echoes += p.second == PhotonKind::echo;
  EXPECT_GT(echoes, 5u);
  EXPECT_GT(tagged.size() - echoes, 5u);
  EXPECT_EQ(tagged, expected);
}

TEST(Streams, EchoTimesFollowTheEnvelope) {
  // One-sample Kolmogorov-Smirnov test of echo arrival times against the
  // Gaussian envelope delayed by the time of flight.
  dtof::phys::EnvelopeParams pulse;
  pulse.fwhm_s = 250e-12;
  const dtof::phys::Envelope env(pulse);
  PhotonSourceConfig cfg;
  cfg.echo = {3.0, 12.5e-9};
  PhotonStream s(env, cfg);
  std::vector<double> t;
  for (std::uint64_t shot = 0; t.size() < 20000; ++shot) {
    s.reset({9, 0, 0, shot});
    for (double x : s.all_before(64e-9)) t.push_back(x);
  }
  std::sort(t.begin(), t.end());
  double d = 0;
  const double n = static_cast<double>(t.size());
  for (std::size_t i = 0; i < t.size(); ++i) {
    const double f = env.cdf(t[i] - 12.5e-9);
    d = std::max({d, f - i / n, (i + 1) / n - f});
  }
  const double p_value = ks_p_value(d, n);
  EXPECT_GT(p_value, 1e-3) << "D = " << d;
}

TEST(Streams, EnvelopeFromSamplesInvertsItsCdf) {
  dtof::phys::EnvelopeParams pulse;
  pulse.shape = dtof::phys::PulseShape::file;
  pulse.file_time_s = {0, 1e-10, 3e-10, 6e-10};
  pulse.file_power = {0, 2, 1, 0};
  const dtof::phys::Envelope env(pulse);
  for (double p : {1e-9, 0.01, 0.2, 0.5, 0.77, 0.999999})
    EXPECT_NEAR(env.cdf(env.quantile(p)), p, 1e-12) << p;
}

TEST(Random, PoissonSamplerMeanAndVarianceAcrossRegimes) {
  for (double mu : {0.3, 4.0, 11.9, 12.0, 250.0, 1e6}) {
    dtof::rng::Rng rng(dtof::rng::hash_words({42, static_cast<std::uint64_t>(mu * 10)}));
    const int n = 200000;
    double sum = 0, sum_sq = 0;
    for (int i = 0; i < n; ++i) {
      const double k = static_cast<double>(rng.poisson(mu));
      sum += k;
      sum_sq += k * k;
    }
    const double mean = sum / n, var = sum_sq / n - mean * mean;
    EXPECT_NEAR(mean, mu, 3 * std::sqrt(mu / n)) << mu;
    EXPECT_NEAR(var, mu, 3 * std::sqrt((mu + 2 * mu * mu) / n)) << mu;
  }
}

}  // namespace

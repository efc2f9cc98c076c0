// Random-access photon streams: Poisson statistics, exact echo sampling, and
// independence of the photons from the order in which they are asked for.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <utility>
#include <vector>

#include "moments.hpp"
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

struct PoissonCheck {
  ::testing::AssertionResult mean, variance;
};

// n counts from draw(i) against the mean and the variance of Poisson(mu), each
// within 3 standard errors: the mean's sqrt(mu / n), the sample variance's
// ~ sqrt((mu + 2 mu^2) / n).
template <class Draw>
PoissonCheck poisson_moments_fit(Draw draw, double mu, int n) {
  double sum = 0, sum_sq = 0;
  for (int i = 0; i < n; ++i) {
    const double k = draw(i);
    sum += k;
    sum_sq += k * k;
  }
  const double mean = sum / n, var = sum_sq / n - mean * mean;
  return {within_sigmas(mean, mu, std::sqrt(mu / n)) << " (mean, mu " << mu << ")",
          within_sigmas(var, mu, std::sqrt((mu + 2 * mu * mu) / n))
              << " (variance, mu " << mu << ")"};
}

// Photons of a PoissonStream in a window, the stream's rate given per window i.
template <class Rate>
PoissonCheck stream_counts_fit(Rate rate_of_window) {
  const double rate = 3.7e8, window = 100e-9;  // 37 per window
  PoissonStream s;
  return poisson_moments_fit(
      [&](int i) {
        s.reset(rate_of_window(i, rate), dtof::rng::hash_words({1, static_cast<std::uint64_t>(i)}));
        int k = 0;
        for (double t = s.next_after(0, window); t != kNever; t = s.next_after(t, window)) ++k;
        return static_cast<double>(k);
      },
      rate * window, 20000);
}

TEST(Streams, PoissonCountsHaveMeanAndVarianceOfTheRate) {
  const PoissonCheck r = stream_counts_fit([](int, double rate) { return rate; });
  EXPECT_TRUE(r.mean);
  EXPECT_TRUE(r.variance);
}

// The negative twins: a stream at 2 % more than the rate fails the mean; one
// whose rate alternates between 0.5 and 1.5 times it (the right mean, the
// variance of a mixture, mu + mu^2 / 4) fails the variance.
TEST(Streams, PoissonCountCheckDetectsAWrongRateOrSpread) {
  EXPECT_FALSE(stream_counts_fit([](int, double rate) { return 1.02 * rate; }).mean);
  const PoissonCheck mixed =
      stream_counts_fit([](int i, double rate) { return (i % 2 ? 0.5 : 1.5) * rate; });
  EXPECT_TRUE(mixed.mean);
  EXPECT_FALSE(mixed.variance);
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

// Over many slots (about 1000 points, 16 per slot), in any order: exactly at a
// point, between points, back before points already passed, across slot ends.
TEST(Streams, PoissonStreamAnswersAnyQueryOrderAlike) {
  const double rate = 1e10, limit = 100e-9;
  PoissonStream a, b;
  a.reset(rate, 77);
  b.reset(rate, 77);
  std::vector<double> all;
  for (double t = a.next_after(-1.0, limit); t != kNever; t = a.next_after(t, limit))
    all.push_back(t);
  ASSERT_GT(all.size(), 800u);
  ASSERT_TRUE(std::is_sorted(all.begin(), all.end()));
  dtof::rng::Rng pick(5);
  for (int i = 0; i < 3000; ++i) {
    const std::size_t j = pick.next() % all.size();
    const double x = i % 3 == 0 ? all[j] : all[j] - (i % 3 == 1 ? 1e-13 : 0.0) * pick.uniform();
    const auto it = std::upper_bound(all.begin(), all.end(), x);
    ASSERT_EQ(b.next_after(x, limit), it == all.end() ? kNever : *it) << "query " << i;
  }
}

// The cached key hash is StreamKey::hash, for every shot and SPAD it is asked for.
TEST(Random, KeyHasherGivesTheStreamKeyHash) {
  dtof::rng::KeyHasher keys;
  for (std::uint64_t spad : {0ULL, 1ULL, 1ULL, 0ULL})
    for (std::uint64_t shot : {0ULL, 5ULL, 1ULL << 40}) {
      dtof::rng::StreamKey k{15, 2, spad, shot, dtof::rng::Purpose::dark};
      EXPECT_EQ(keys(k, dtof::rng::Purpose::dark), k.hash());
      k.purpose = dtof::rng::Purpose::echo;
      EXPECT_EQ(keys(k, dtof::rng::Purpose::echo, 3), k.hash(3));
      // In two steps: up to the shot, then the purpose.
      EXPECT_EQ(dtof::rng::KeyHasher::of(keys.shot(k), dtof::rng::Purpose::echo, 3), k.hash(3));
      k.purpose = dtof::rng::Purpose::spad_state;
      EXPECT_EQ(dtof::rng::KeyHasher::of(keys.shot(k), dtof::rng::Purpose::spad_state), k.hash());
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

// One-sample Kolmogorov-Smirnov test of echo arrival times, from a stream of
// time of flight `tof_s` and pulse FWHM `fwhm_s`, against the Gaussian envelope
// of 250 ps FWHM delayed by 12.5 ns.
::testing::AssertionResult echo_times_fit(double tof_s, double fwhm_s) {
  dtof::phys::EnvelopeParams pulse;
  pulse.fwhm_s = fwhm_s;
  PhotonSourceConfig cfg;
  cfg.echo = {3.0, tof_s};
  const dtof::phys::Envelope envelope(pulse);  // the stream keeps a reference
  PhotonStream s(envelope, cfg);
  std::vector<double> t;
  for (std::uint64_t shot = 0; t.size() < 20000; ++shot) {
    s.reset({9, 0, 0, shot});
    for (double x : s.all_before(64e-9)) t.push_back(x);
  }
  std::sort(t.begin(), t.end());
  dtof::phys::EnvelopeParams model;
  model.fwhm_s = 250e-12;
  const dtof::phys::Envelope env(model);
  double d = 0;
  const double n = static_cast<double>(t.size());
  for (std::size_t i = 0; i < t.size(); ++i) {
    const double f = env.cdf(t[i] - 12.5e-9);
    d = std::max({d, f - i / n, (i + 1) / n - f});
  }
  const double p_value = ks_p_value(d, n);
  return (p_value > 1e-3 ? ::testing::AssertionSuccess() : ::testing::AssertionFailure())
         << "D = " << d << ", p = " << p_value;
}

TEST(Streams, EchoTimesFollowTheEnvelope) { EXPECT_TRUE(echo_times_fit(12.5e-9, 250e-12)); }

// The negative twins: echoes 10 ps late, or of a 10 % wider pulse, fail.
TEST(Streams, EchoTimesCheckDetectsAWrongDelayOrWidth) {
  EXPECT_FALSE(echo_times_fit(12.51e-9, 250e-12));
  EXPECT_FALSE(echo_times_fit(12.5e-9, 275e-12));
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

const double kRegimes[] = {0.3, 4.0, 11.9, 12.0, 250.0, 1e6};

// The exact sampler's counts for mean mu times factor(i), against Poisson(mu).
template <class Factor>
PoissonCheck sampler_fits(double mu, Factor factor) {
  dtof::rng::Rng rng(dtof::rng::hash_words({42, static_cast<std::uint64_t>(mu * 10)}));
  return poisson_moments_fit(
      [&](int i) { return static_cast<double>(rng.poisson(mu * factor(i))); }, mu, 200000);
}

TEST(Random, PoissonSamplerMeanAndVarianceAcrossRegimes) {
  for (double mu : kRegimes) {
    const PoissonCheck r = sampler_fits(mu, [](int) { return 1.0; });
    EXPECT_TRUE(r.mean);
    EXPECT_TRUE(r.variance);
  }
}

// The negative twins, as for the streams: 2 % too high a mean fails the mean; a
// mixture of 0.5 and 1.5 times mu fails the variance.
TEST(Random, PoissonSamplerCheckDetectsAWrongMeanOrSpread) {
  for (double mu : kRegimes) {
    EXPECT_FALSE(sampler_fits(mu, [](int) { return 1.02; }).mean);
    const PoissonCheck mixed = sampler_fits(mu, [](int i) { return i % 2 ? 0.5 : 1.5; });
    EXPECT_TRUE(mixed.mean);
    EXPECT_FALSE(mixed.variance);
  }
}

}  // namespace

// Readout layer: distance estimators on synthetic histograms, Coates pile-up
// correction, performance assessment and the uncertainty of every figure.
// Fixed seeds; statistical tolerances are k standard errors of theory.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <functional>
#include <limits>
#include <optional>
#include <vector>

#include "moments.hpp"
#include "physics/constants.hpp"
#include "physics/random.hpp"
#include "readout/assessment.hpp"
#include "readout/estimators.hpp"
#include "readout/pileup.hpp"
#include "readout/readout.hpp"

namespace {

using namespace dtof::readout;
using dtof::rng::Rng;

// ------------------------------------------------------------- helpers -----

// Table 1 of the seed: 250 ps LSB, 8 bits, 250 ps FWHM pulse, 1500 ps FWHM jitter.
constexpr double kLsb = 250e-12;
constexpr std::size_t kBins = 256;
const double kLaserSigma = 250e-12 / dtof::phys::kFwhmPerSigma;
const double kJitterSigma = 1500e-12 / dtof::phys::kFwhmPerSigma;

EstimatorConfig table1_config() {
  EstimatorConfig c;
  c.laser_sigma_s = kLaserSigma;
  c.jitter_sigma_s = kJitterSigma;
  return c;
}

// One synthetic measurement: times of all histogrammed events and their histogram.
struct Synthetic {
  std::vector<double> times_s;
  Histogram histogram{std::vector<double>(kBins, 0.0), kLsb};
  void add(double t) {
    if (!(t >= 0 && t < histogram.range_s())) return;  // out of range: not histogrammed
    times_s.push_back(t);
    histogram.counts[static_cast<std::size_t>(t / kLsb)] += 1;
  }
};

// `echoes` Gaussian echo times around tof (laser and jitter) plus Poisson
// background of `background_per_bin` per bin, uniform; no pile-up.
Synthetic synthetic(Rng& rng, double tof_s, std::uint64_t echoes, double background_per_bin) {
  Synthetic s;
  for (std::uint64_t i = 0; i < echoes; ++i)
    s.add(tof_s + kLaserSigma * rng.normal() + kJitterSigma * rng.normal());
  const std::uint64_t nb = rng.poisson(background_per_bin * kBins);
  for (std::uint64_t i = 0; i < nb; ++i) s.add(rng.uniform() * s.histogram.range_s());
  return s;
}

// Times replaced by the centres of their TDC codes (what a TDC alone reports).
std::vector<double> bin_centres(const std::vector<double>& times_s) {
  std::vector<double> out;
  for (double t : times_s) out.push_back((std::floor(t / kLsb) + 0.5) * kLsb);
  return out;
}

// Sample mean and standard deviation with the standard errors of a Gaussian
// sample, computed here independently of the library under test.
struct Sample {
  std::vector<double> x;
  double mean() const {
    double s = 0;
    for (double v : x) s += v;
    return s / static_cast<double>(x.size());
  }
  double sd() const {
    const double m = mean();
    double s = 0;
    for (double v : x) s += (v - m) * (v - m);
    return std::sqrt(s / static_cast<double>(x.size() - 1));
  }
  double se_mean() const { return sd() / std::sqrt(static_cast<double>(x.size())); }
  double se_sd() const { return sd() / std::sqrt(2.0 * static_cast<double>(x.size() - 1)); }
};

// The sample's mean within 3 standard errors of the truth (+ rounding: the peak
// can be the same bin in every measurement, a zero spread).
::testing::AssertionResult mean_is(const Sample& s, double truth) {
  return within_sigmas(s.mean(), truth, std::max(s.se_mean(), 1e-9 * kLsb));
}

// -------------------------------------------------------------- names ------

TEST(Estimators, NamesRoundTripAndAllExpandsToEach) {
  for (Estimator e : expand(Estimator::all)) EXPECT_EQ(parse_estimator(estimator_name(e)), e);
  EXPECT_EQ(parse_estimator("all"), Estimator::all);
  EXPECT_EQ(expand(Estimator::all).size(), 4u);
  EXPECT_EQ(expand(Estimator::centroid), std::vector<Estimator>{Estimator::centroid});
  EXPECT_THROW(parse_estimator("median"), std::invalid_argument);
  const Histogram h{{0, 1, 0}, kLsb};
  EXPECT_THROW(estimate_tof_s(Estimator::all, h, {}, table1_config()), std::invalid_argument);
}

TEST(Estimators, RejectsBadConfig) {
  const Histogram h{{0, 1, 0}, kLsb};
  EstimatorConfig c = table1_config();
  c.window_sigmas = 0;
  EXPECT_THROW(estimate_centroid(h, c), std::invalid_argument);
  c = table1_config();
  c.jitter_sigma_s = -1;
  EXPECT_THROW(estimate_matched_filter(h, c), std::invalid_argument);
  EXPECT_THROW(estimate_peak(Histogram{{0, 1, 0}, 0.0}), std::invalid_argument);
}

// ------------------------------------------------------- unbiasedness ------

// Each estimator over many synthetic measurements (echo + uniform background,
// the echo `delay_s` after tof_s): the mean estimate agrees with the true time
// of flight tof_s within 3 standard errors. The truth sits 0.3 LSB into a bin,
// except for the peak, whose estimate is a bin centre and so is biased by the
// truth's offset from it (zero only on average).
::testing::AssertionResult unbiased(Estimator e, double tof_s, double delay_s = 0) {
  Rng rng(0x5EED0000 + static_cast<std::uint64_t>(e));
  Sample est;
  for (int m = 0; m < 1000; ++m) {
    const Synthetic s = synthetic(rng, tof_s + delay_s, rng.poisson(200), 0.5);
    const auto t = estimate_tof_s(e, s.histogram, s.times_s, table1_config());
    if (!t) return ::testing::AssertionFailure() << "no estimate";
    est.x.push_back(*t);
  }
  std::printf("%-15s mean - truth = %+.3f ps +- %.3f ps, sd %.2f ps\n",
              std::string(estimator_name(e)).c_str(), (est.mean() - tof_s) * 1e12,
              est.se_mean() * 1e12, est.sd() * 1e12);
  return mean_is(est, tof_s) << " for " << estimator_name(e);
}

TEST(Estimators, PeakIsUnbiasedForATruthAtABinCentre) {
  EXPECT_TRUE(unbiased(Estimator::peak, 80.5 * kLsb));
}
TEST(Estimators, CentroidIsUnbiased) { EXPECT_TRUE(unbiased(Estimator::centroid, 80.3 * kLsb)); }
TEST(Estimators, MatchedFilterIsUnbiased) {
  EXPECT_TRUE(unbiased(Estimator::matched_filter, 80.3 * kLsb));
}
TEST(Estimators, MeanTimestampIsUnbiased) {
  EXPECT_TRUE(unbiased(Estimator::mean_timestamp, 80.3 * kLsb));
}

// The negative twins: echoes 20 ps (0.08 LSB) later than the truth fail the
// same check; for the peak (7 ps of standard error, a bin-centre estimate) 50 ps.
TEST(Estimators, UnbiasedCheckDetectsAShiftedEcho) {
  for (Estimator e : {Estimator::centroid, Estimator::matched_filter, Estimator::mean_timestamp})
    EXPECT_FALSE(unbiased(e, 80.3 * kLsb, 20e-12));
  EXPECT_FALSE(unbiased(Estimator::peak, 80.5 * kLsb, 50e-12));
}

// Noise-free echo (the exact expected histogram): the parabolic refinement of the
// matched filter lands within 0.005 LSB of the truth at any sub-bin position. For
// an echo sigma of 2.6 LSB the parabola's error on the Gaussian correlation peak
// is at most 0.0035 LSB (docs/readout.md).
TEST(Estimators, MatchedFilterRefinesBelowOneBin) {
  const EstimatorConfig c = table1_config();
  const double sigma = std::sqrt(kLaserSigma * kLaserSigma + kJitterSigma * kJitterSigma);
  for (double offset = 0; offset < 1.0; offset += 0.1) {
    const double tof = (80 + offset) * kLsb;
    Histogram h{std::vector<double>(kBins, 0.0), kLsb};
    for (std::size_t k = 0; k < kBins; ++k) {
      const auto cdf = [&](double t) {
        return 0.5 * std::erfc(-(t - tof) / (sigma * std::sqrt(2.0)));
      };
      h.counts[k] = 1000 * (cdf((k + 1.0) * kLsb) - cdf(k * kLsb));
    }
    EXPECT_NEAR(*estimate_matched_filter(h, c), tof, 0.005 * kLsb) << "offset " << offset;
  }
}

// ----------------------------------------------------------- precision -----

// No background, exactly n detections per measurement: the centroid and the mean
// of the timestamps have the spread of a mean of n single shots. The default
// window of +- 4 echo sigmas cuts 6e-5 of the shots: no visible narrowing. The
// measurements hold `detections` (n unless a twin says otherwise).
::testing::AssertionResult precision_fits(Estimator e, bool quantised_times,
                                          double single_shot_sigma,
                                          std::uint64_t detections = 200) {
  const std::uint64_t n = 200;
  Rng rng(0xC0FFEE + static_cast<std::uint64_t>(e) * 2 + quantised_times);
  Sample est;
  for (int m = 0; m < 2000; ++m) {
    const Synthetic s = synthetic(rng, 80.3 * kLsb, detections, 0.0);
    const auto times = quantised_times ? bin_centres(s.times_s) : s.times_s;
    est.x.push_back(*estimate_tof_s(e, s.histogram, times, table1_config()));
  }
  const double expected = single_shot_sigma / std::sqrt(static_cast<double>(n));
  std::printf("%-15s%s sd = %.3f ps +- %.3f ps, theory %.3f ps\n",
              std::string(estimator_name(e)).c_str(), quantised_times ? " (codes)" : "        ",
              est.sd() * 1e12, est.se_sd() * 1e12, expected * 1e12);
  return within_sigmas(est.sd(), expected, est.se_sd())
         << " for " << estimator_name(e) << (quantised_times ? " (bin centres)" : "");
}

TEST(Estimators, CentroidPrecisionIsTheSingleShotSpreadOverRootN) {
  EXPECT_TRUE(precision_fits(Estimator::centroid, false, echo_sigma_s(table1_config(), kLsb)));
}
TEST(Estimators, MeanTimestampPrecisionIsTheSingleShotSpreadOverRootN) {
  // Of TDC codes: laser, jitter and quantisation; of the unquantised times: no LSB term.
  EXPECT_TRUE(precision_fits(Estimator::mean_timestamp, true, echo_sigma_s(table1_config(), kLsb)));
  EXPECT_TRUE(precision_fits(Estimator::mean_timestamp, false,
                             std::sqrt(kLaserSigma * kLaserSigma + kJitterSigma * kJitterSigma)));
}

// The negative twin: measurements of 150 detections, not 200, fail the same
// check (a spread sqrt(4/3) = 1.15 times the expected one).
TEST(Estimators, PrecisionCheckDetectsAWrongDetectionCount) {
  EXPECT_FALSE(
      precision_fits(Estimator::centroid, false, echo_sigma_s(table1_config(), kLsb), 150));
  EXPECT_FALSE(
      precision_fits(Estimator::mean_timestamp, true, echo_sigma_s(table1_config(), kLsb), 150));
}

// ------------------------------------------------- Cramer-Rao bound -----

dtof::readout::EchoModel table1_echo(double signal, double background_per_bin) {
  EchoModel m;
  m.signal = signal;
  m.background_per_bin = background_per_bin;
  m.tof_s = 80.3 * kLsb;
  m.bins = kBins;
  m.lsb_s = kLsb;
  m.shape = table1_config();
  return m;
}

// Far from the edges and wide against a bin, the bound is the continuous one,
// sigma / sqrt(signal) (binning costs a relative 1 / (24 sigma^2) = 4e-4 at
// sigma = 10 bins); background only raises it; no signal, no bound.
TEST(CramerRao, ContinuousLimitAndBackground) {
  EchoModel m = table1_echo(200, 0);
  m.shape.laser_sigma_s = 10 * kLsb;
  m.shape.jitter_sigma_s = 0;
  m.tof_s = 128.3 * kLsb;
  EXPECT_NEAR(*tof_cramer_rao_s(m), 10 * kLsb / std::sqrt(200.0), 1e-3 * 10 * kLsb / 14.1);
  const double table1 = *tof_cramer_rao_s(table1_echo(200, 0));
  // Binned, the Table 1 echo (2.6 LSB of laser and jitter) is close to its
  // quantised spread over root n, the centroid's precision.
  EXPECT_NEAR(table1, echo_sigma_s(table1_config(), kLsb) / std::sqrt(200.0), 0.01 * table1);
  EXPECT_GT(*tof_cramer_rao_s(table1_echo(200, 0.5)), table1);
  EXPECT_GT(*tof_cramer_rao_s(table1_echo(200, 5)), *tof_cramer_rao_s(table1_echo(200, 0.5)));
  EXPECT_FALSE(tof_cramer_rao_s(table1_echo(0, 1)).has_value());
}

// The Gaussian-shaped filter, the matched filter of additive white noise (and
// dtofsim's before issue 13): the maximum of sum_i n_i g(i + 0.5 - tau) over the
// window, by bisection on its derivative. For the twin below.
double gaussian_correlation_peak(const Histogram& h) {
  const double sigma = echo_sigma_s(table1_config(), kLsb) / kLsb;
  const auto k = static_cast<double>(*peak_bin(h.counts));
  const auto slope = [&](double tau) {
    double d = 0;
    for (std::size_t i = 0; i < h.counts.size(); ++i) {
      const double x = (static_cast<double>(i) + 0.5 - tau) / sigma;
      if (std::fabs(x) < 4) d += h.counts[i] * x * std::exp(-0.5 * x * x);
    }
    return d;
  };
  double lo = k - 2, hi = k + 3;
  for (int i = 0; i < 60; ++i) (slope(0.5 * (lo + hi)) > 0 ? lo : hi) = 0.5 * (lo + hi);
  return 0.5 * (lo + hi) * kLsb;
}

// The spread of an estimator over 2000 synthetic Table 1 measurements (Poisson
// `signal` echoes, `background_per_bin`, no pile-up) against the Cramer-Rao
// bound: not below it (3 standard errors) and at most 10 % above it.
::testing::AssertionResult near_the_bound(const std::function<double(const Synthetic&)>& estimate,
                                          double signal, double background_per_bin) {
  Rng rng(0xB0B0 + static_cast<std::uint64_t>(background_per_bin * 10));
  Sample est;
  for (int m = 0; m < 2000; ++m)
    est.x.push_back(estimate(synthetic(rng, 80.3 * kLsb, rng.poisson(signal), background_per_bin)));
  const double bound = *tof_cramer_rao_s(table1_echo(signal, background_per_bin));
  std::printf("background %4.1f/bin: sd %.2f ps +- %.2f ps, bound %.2f ps (ratio %.3f)\n",
              background_per_bin, est.sd() * 1e12, est.se_sd() * 1e12, bound * 1e12,
              est.sd() / bound);
  if (est.sd() < bound - 3 * est.se_sd())
    return ::testing::AssertionFailure() << "below the bound: " << est.sd() << " < " << bound;
  if (est.sd() > 1.10 * bound)
    return ::testing::AssertionFailure()
           << "spread " << est.sd() / bound << " times the bound (at most 1.10)";
  return ::testing::AssertionSuccess();
}

// Issue 13: where pile-up is negligible the matched filter is within 10 % of the bound,
// with and without background (the centroid: 1.01, 1.15 and 1.66 times it at
// 0, 0.5 and 5 background counts per bin).
TEST(CramerRao, MatchedFilterIsWithinTenPercentOfTheBound) {
  const auto filter = [](const Synthetic& s) {
    return *estimate_matched_filter(s.histogram, table1_config());
  };
  for (double background : {0.0, 0.5, 5.0}) EXPECT_TRUE(near_the_bound(filter, 200, background));
}

// The twin: the Gaussian-shaped correlation filter spreads 24 % wider than the
// bound without background (sqrt(8 / 3^1.5) for a Gaussian echo), and fails.
TEST(CramerRao, BoundCheckRejectsTheGaussianShapedFilter) {
  const auto correlation = [](const Synthetic& s) {
    return gaussian_correlation_peak(s.histogram);
  };
  EXPECT_FALSE(near_the_bound(correlation, 200, 0.0));
}

// Fed the centres of the codes, the mean of the timestamps is the centroid.
TEST(Estimators, MeanTimestampOfCodeCentresEqualsTheCentroid) {
  Rng rng(11);
  for (int m = 0; m < 20; ++m) {
    const Synthetic s = synthetic(rng, 80.3 * kLsb, 100, 0.5);
    const double c = *estimate_centroid(s.histogram, table1_config());
    EXPECT_NEAR(*estimate_mean_timestamp(bin_centres(s.times_s), s.histogram, table1_config()), c,
                1e-9 * c);
  }
}

// ---------------------------------------------------------- edge cases -----

TEST(Estimators, EmptyHistogramHasNoEstimate) {
  for (const Histogram& h : {Histogram{{}, kLsb}, Histogram{std::vector<double>(kBins, 0.0), kLsb}})
    for (Estimator e : expand(Estimator::all))
      EXPECT_FALSE(estimate_tof_s(e, h, {}, table1_config()).has_value()) << estimator_name(e);
}

TEST(Estimators, AllCountsInOneBinGiveItsCentre) {
  for (std::size_t k : {std::size_t{0}, std::size_t{100}, kBins - 1}) {
    Histogram h{std::vector<double>(kBins, 0.0), kLsb};
    h.counts[k] = 50;
    const std::vector<double> times(50, (k + 0.5) * kLsb);
    for (Estimator e : expand(Estimator::all))
      EXPECT_NEAR(*estimate_tof_s(e, h, times, table1_config()), (k + 0.5) * kLsb,
                  1e-12 * kLsb * (k + 1.0))
          << estimator_name(e) << " bin " << k;
  }
}

TEST(Estimators, BackgroundOnlyNeverGivesNaN) {
  Rng rng(3);
  for (int m = 0; m < 200; ++m) {
    const Synthetic s = synthetic(rng, 0, 0, 0.05 * (m % 10));
    for (Estimator e : expand(Estimator::all)) {
      const auto t = estimate_tof_s(e, s.histogram, s.times_s, table1_config());
      if (t) {
        EXPECT_TRUE(std::isfinite(*t)) << estimator_name(e);
      }
    }
  }
}

// --------------------------------------------------------------- Coates ----

// First-event histogram under strong pile-up: per shot, Poisson(5) echo
// detections with a Gaussian spread and a uniform background of 0.5 detections
// per window; the TDC keeps the first. The raw histogram is skewed early; the
// Coates-corrected one is not. No jitter after the first-event selection: that
// would smear the first-event law and the correction would no longer be exact.
TEST(Coates, CorrectsTheEarlyBiasOfStrongPileUp) {
  const double tof = 80.5 * kLsb, sigma = 2 * kLsb, per_pulse = 5, background = 0.5;
  const std::uint64_t shots = 20000;
  const int measurements = 100;
  EstimatorConfig c;
  c.laser_sigma_s = sigma;
  Rng rng(0xC0A7E5);
  std::vector<Estimator> estimators{Estimator::peak, Estimator::centroid,
                                    Estimator::matched_filter};
  std::vector<Sample> raw(estimators.size()), corrected(estimators.size());
  for (int m = 0; m < measurements; ++m) {
    Histogram h{std::vector<double>(kBins, 0.0), kLsb};
    for (std::uint64_t s = 0; s < shots; ++s) {
      double first = rng.exponential() / background * h.range_s();
      for (std::uint64_t i = rng.poisson(per_pulse); i > 0; --i)
        first = std::fmin(first, tof + sigma * rng.normal());
      if (first >= 0 && first < h.range_s()) h.counts[static_cast<std::size_t>(first / kLsb)] += 1;
    }
    const Histogram fixed = coates_correct(h, shots);
    for (std::size_t i = 0; i < estimators.size(); ++i) {
      raw[i].x.push_back(*estimate_tof_s(estimators[i], h, {}, c));
      corrected[i].x.push_back(*estimate_tof_s(estimators[i], fixed, {}, c));
    }
  }
  for (std::size_t i = 0; i < estimators.size(); ++i) {
    SCOPED_TRACE(std::string(estimator_name(estimators[i])));
    const double raw_bias = raw[i].mean() - tof, fixed_bias = corrected[i].mean() - tof;
    std::printf("%-15s raw %+8.2f ps +- %.2f ps, corrected %+8.2f ps +- %.2f ps\n",
                std::string(estimator_name(estimators[i])).c_str(), raw_bias * 1e12,
                raw[i].se_mean() * 1e12, fixed_bias * 1e12, corrected[i].se_mean() * 1e12);
    EXPECT_LT(raw_bias, -5 * raw[i].se_mean());
    EXPECT_FALSE(mean_is(raw[i], tof));  // the negative twin of the next check
    EXPECT_TRUE(mean_is(corrected[i], tof));
  }
}

// Without pile-up (a tiny rate) the correction changes nothing beyond O(p^2).
TEST(Coates, LeavesALowRateHistogramAlone) {
  Histogram h{{1, 0, 3, 2, 0}, kLsb};
  const Histogram fixed = coates_correct(h, 1000000);
  ASSERT_EQ(fixed.counts.size(), h.counts.size());
  for (std::size_t k = 0; k < h.counts.size(); ++k) EXPECT_NEAR(fixed.counts[k], h.counts[k], 1e-4);
}

TEST(Coates, FormulaOnAHandExample) {
  // 10 shots: 4 stop in bin 0, 3 in bin 1, 0 in bin 2, 3 in bin 3 (= all remaining).
  const Histogram fixed = coates_correct(Histogram{{4, 3, 0, 3, 0, 0}, kLsb}, 10);
  ASSERT_EQ(fixed.counts.size(), 4u);  // after bin 3 no shot is left: bins dropped
  EXPECT_DOUBLE_EQ(fixed.counts[0], -10 * std::log1p(-0.4));
  EXPECT_DOUBLE_EQ(fixed.counts[1], -10 * std::log1p(-0.5));
  EXPECT_DOUBLE_EQ(fixed.counts[2], 0.0);
  EXPECT_DOUBLE_EQ(fixed.counts[3], 10 * std::log(2.0 * 3));  // p = 1 - 1 / (2 D)
}

TEST(Coates, ZeroShotsAndBadInput) {
  EXPECT_TRUE(coates_correct(Histogram{{0, 0, 0}, kLsb}, 0).counts.empty());
  EXPECT_FALSE(
      estimate_centroid(coates_correct(Histogram{{0, 0}, kLsb}, 0), table1_config()).has_value());
  EXPECT_THROW(coates_correct(Histogram{{2, 1}, kLsb}, 2), std::invalid_argument);
  const Histogram all_in_one = coates_correct(Histogram{{0, 5, 0}, kLsb}, 5);
  for (double x : all_in_one.counts) EXPECT_TRUE(std::isfinite(x));
}

// ------------------------------------------------------------- readout -----

TEST(Readout, DistancesOfOneMeasurementPerEstimator) {
  Measurement m{std::vector<std::uint64_t>(kBins, 0), kLsb, 100, {}};
  m.counts[100] = 40;
  m.counts[101] = 20;
  m.times_s.assign(40, 100.5 * kLsb);
  m.times_s.insert(m.times_s.end(), 20, 101.5 * kLsb);
  ReadoutConfig c{table1_config(), false, 0.1};
  const auto d = distances_m(m, Estimator::all, c);
  ASSERT_EQ(d.size(), 4u);
  const Histogram h = to_histogram(m.counts, kLsb);
  for (std::size_t i = 0; i < d.size(); ++i) {
    const Estimator e = expand(Estimator::all)[i];
    EXPECT_DOUBLE_EQ(*d[i], distance_m(*estimate_tof_s(e, h, m.times_s, c.estimator), 0.1))
        << estimator_name(e);
  }
  // With the correction, the estimators see the corrected histogram.
  c.pileup_correction = true;
  EXPECT_DOUBLE_EQ(*distances_m(m, Estimator::centroid, c).at(0),
                   distance_m(*estimate_centroid(coates_correct(h, 100), c.estimator), 0.1));
  EXPECT_FALSE(distances_m(Measurement{{}, kLsb, 0, {}}, Estimator::peak, c).at(0).has_value());
}

// ---------------------------------------------------------- assessment -----

TEST(Assessment, DistanceIsHalfTheLightPathMinusTheOffset) {
  EXPECT_DOUBLE_EQ(distance_m(2e-9, 0.0), 0.299792458);
  EXPECT_DOUBLE_EQ(distance_m(2e-9, 0.1), 0.299792458 - 0.1);
}

// Gaussian population of distances, 10 % undetected, true distance 1.5 m: every
// figure of the population with `bias` and `sd` agrees with the figure of the
// model population (model_bias, model_sd) within 3 of its own reported
// standard errors.
struct FigureCheck {
  ::testing::AssertionResult mean, precision, accuracy, correct_fraction;
};

FigureCheck gaussian_figures_fit(double bias, double sd, double model_bias, double model_sd) {
  const double truth = 1.5, sigma_r = 0.01;
  AssessmentConfig c{sigma_r, truth};
  Rng rng(21);
  std::vector<std::optional<double>> d;
  const int m = 5000;
  for (int i = 0; i < m; ++i)
    d.push_back(i % 10 == 9 ? std::nullopt : std::optional(truth + bias + sd * rng.normal()));
  const Assessment a = assess(d, c);
  EXPECT_EQ(a.measurements, 5000u);
  EXPECT_NEAR(a.detected_fraction.value, 0.9, 1e-12);
  // P(|x - truth| <= 3 sigma_r) for x ~ N(truth + bias, sd), times the detected 0.9.
  const double p = 0.9 * 0.5 *
                   (std::erf((3 * sigma_r - model_bias) / (model_sd * std::sqrt(2.0))) +
                    std::erf((3 * sigma_r + model_bias) / (model_sd * std::sqrt(2.0))));
  return {within_sigmas(a.mean_m.value, truth + model_bias, a.mean_m.stderr) << " (mean)",
          within_sigmas(a.precision_m.value, model_sd, a.precision_m.stderr) << " (precision)",
          within_sigmas(a.accuracy_m->value, model_bias, a.accuracy_m->stderr) << " (accuracy)",
          within_sigmas(a.correct_fraction_truth->value, p, a.correct_fraction_truth->stderr)
              << " (correct fraction)"};
}

TEST(Assessment, FiguresOfAGaussianPopulation) {
  const FigureCheck r = gaussian_figures_fit(0.002, 0.015, 0.002, 0.015);
  EXPECT_TRUE(r.mean);
  EXPECT_TRUE(r.precision);
  EXPECT_TRUE(r.accuracy);
  EXPECT_TRUE(r.correct_fraction);
}

// The negative twin: a population 1 mm further (4.5 se) and 10 % wider than the
// model fails every figure.
TEST(Assessment, FigureChecksDetectAWrongPopulation) {
  const FigureCheck r = gaussian_figures_fit(0.003, 0.0165, 0.002, 0.015);
  EXPECT_FALSE(r.mean);
  EXPECT_FALSE(r.precision);
  EXPECT_FALSE(r.accuracy);
  EXPECT_FALSE(r.correct_fraction);
}

// The reported standard errors are the spread of the figures over 1000
// independent repetitions of M measurements (within 3 standard errors of that
// spread). `outliers`: a tenth of the measurements has 5 times the spread
// (kurtosis 16), where sigma / sqrt(2 (M - 1)) is far too small for the precision.
struct Spreads {
  Sample mean, precision, truth_fraction, blind_fraction;                 // the figures
  Sample se_mean, se_precision, se_truth, se_blind, se_precision_normal;  // their reported errors
};

Spreads repeat_assessment(bool outliers, int m, std::uint64_t seed) {
  const double sigma_r = 0.01;
  const AssessmentConfig c{sigma_r, 0.0};
  Rng rng(seed);
  Spreads s;
  for (int r = 0; r < 1000; ++r) {
    std::vector<std::optional<double>> d;
    for (int i = 0; i < m; ++i) {
      const double scale = outliers && rng.uniform() < 0.1 ? 5.0 : 1.0;
      d.push_back(1.5 * sigma_r * scale * rng.normal());
    }
    const Assessment a = assess(d, c);
    s.mean.x.push_back(a.mean_m.value);
    s.precision.x.push_back(a.precision_m.value);
    s.truth_fraction.x.push_back(a.correct_fraction_truth->value);
    s.blind_fraction.x.push_back(a.correct_fraction_blind.value);
    s.se_mean.x.push_back(a.mean_m.stderr);
    s.se_precision.x.push_back(a.precision_m.stderr);
    s.se_truth.x.push_back(a.correct_fraction_truth->stderr);
    s.se_blind.x.push_back(a.correct_fraction_blind.stderr);
    s.se_precision_normal.x.push_back(a.precision_m.value / std::sqrt(2.0 * (m - 1)));
  }
  return s;
}

::testing::AssertionResult stderr_is_spread(const char* name, const Sample& values,
                                            const Sample& reported) {
  std::printf("%-24s spread %.5g +- %.2g, mean reported stderr %.5g\n", name, values.sd(),
              values.se_sd(), reported.mean());
  return within_sigmas(reported.mean(), values.sd(), values.se_sd()) << " " << name;
}

TEST(Assessment, ReportedStderrsAreTheSpreadOverRepetitions) {
  const Spreads s = repeat_assessment(false, 200, 32);
  EXPECT_TRUE(stderr_is_spread("mean", s.mean, s.se_mean));
  EXPECT_TRUE(stderr_is_spread("precision", s.precision, s.se_precision));
  EXPECT_TRUE(stderr_is_spread("correct_fraction_truth", s.truth_fraction, s.se_truth));
  EXPECT_TRUE(stderr_is_spread("correct_fraction_blind", s.blind_fraction, s.se_blind));
}

// The negative twin: the stderrs reported for M = 150 measurements (sqrt(4/3)
// = 1.15 times too large) fail against the spread at M = 200.
TEST(Assessment, StderrCheckDetectsTheStderrsOfAnotherM) {
  const Spreads s = repeat_assessment(false, 200, 32), wrong = repeat_assessment(false, 150, 34);
  EXPECT_FALSE(stderr_is_spread("mean", s.mean, wrong.se_mean));
  EXPECT_FALSE(stderr_is_spread("precision", s.precision, wrong.se_precision));
  EXPECT_FALSE(stderr_is_spread("correct_fraction_truth", s.truth_fraction, wrong.se_truth));
  EXPECT_FALSE(stderr_is_spread("correct_fraction_blind", s.blind_fraction, wrong.se_blind));
}

// The fourth-moment stderr of the precision is an estimate from one sample; with
// heavy tails it runs low at small M (measured: 0.93 of the spread at M = 200,
// 0.75 at M = 50, docs/readout.md), hence M = 1000 here. The normal-theory
// sigma / sqrt(2 (M - 1)) is the negative twin: far too small.
TEST(Assessment, PrecisionStderrHoldsForHeavyTails) {
  const Spreads s = repeat_assessment(true, 1000, 33);
  EXPECT_TRUE(stderr_is_spread("mean", s.mean, s.se_mean));
  EXPECT_TRUE(stderr_is_spread("precision", s.precision, s.se_precision));
  EXPECT_FALSE(stderr_is_spread("precision (normal theory)", s.precision, s.se_precision_normal));
  EXPECT_LT(s.se_precision_normal.mean(), s.precision.sd() - 5 * s.precision.se_sd());
}

// Correct fraction: blind and ground truth agree where the blind method's
// assumption holds (one bell around the truth) and differ where it does not.
struct Fractions {
  Fraction truth, blind;
  double combined_stderr() const { return std::hypot(truth.stderr, blind.stderr); }
  ::testing::AssertionResult agree() const {
    return within_sigmas(blind.value, truth.value, combined_stderr()) << " (blind against truth)";
  }
};

template <class Draw>
Fractions fractions_of(Draw draw, std::uint64_t seed) {
  const double sigma_r = 0.01;
  Rng rng(seed);
  std::vector<std::optional<double>> d;
  for (int i = 0; i < 20000; ++i) d.push_back(2.0 + draw(rng, sigma_r));
  const Assessment a = assess(d, AssessmentConfig{sigma_r, 2.0});
  const Fractions f{*a.correct_fraction_truth, a.correct_fraction_blind};
  std::printf("truth %.4f +- %.4f, blind %.4f +- %.4f\n", f.truth.value, f.truth.stderr,
              f.blind.value, f.blind.stderr);
  return f;
}

TEST(Assessment, BlindAgreesWithTruthOnAGaussianPopulation) {
  const Fractions f = fractions_of([](Rng& rng, double s) { return 1.5 * s * rng.normal(); }, 41);
  EXPECT_TRUE(f.agree());
}

TEST(Assessment, BlindDiffersWithOneSidedOutliers) {
  // Half the measurements: exponential outliers of scale 3 sigma, all late. They
  // pull the blind centroid late, and the blind window counts them as correct.
  const Fractions f = fractions_of(
      [](Rng& rng, double s) {
        return rng.uniform() < 0.5 ? s * rng.normal() : 3 * s * rng.exponential();
      },
      42);
  EXPECT_FALSE(f.agree());  // the negative twin of the Gaussian population
  EXPECT_GT(f.blind.value - f.truth.value, 5 * f.combined_stderr());
}

TEST(Assessment, BlindLocksOntoTheLargerModeOfABimodalPopulation) {
  // 40 % at the truth, 60 % on a ghost 20 sigma away: the blind method counts the ghost.
  const Fractions f = fractions_of(
      [](Rng& rng, double s) { return (rng.uniform() < 0.4 ? 0.0 : 20 * s) + s * rng.normal(); },
      43);
  EXPECT_TRUE(within_sigmas(f.truth.value, 0.4, f.truth.stderr));
  EXPECT_TRUE(within_sigmas(f.blind.value, 0.6, f.blind.stderr));
  EXPECT_FALSE(within_sigmas(f.blind.value, 0.4, f.blind.stderr));  // it does not find the truth
  EXPECT_FALSE(f.agree());
}

// The blind count keeps up to 8192 distances in memory and the rest in its
// scratch file: below, at and across that size, in one result() after
// another, it is the count over all of them (blind_correct_count).
TEST(Assessment, BlindCountIsTheSameFromMemoryAndFromItsScratchFile) {
  const AssessmentConfig c{0.01, 2.0};
  Rng rng(44);
  Assessor assessor(c);
  std::vector<double> all;
  for (const std::size_t n : {100, 8191, 8192, 8193, 20000}) {
    while (all.size() < n) {  // a Gaussian and a flat background, so that the count is not all
      all.push_back(rng.uniform() < 0.7 ? 2.0 + 0.01 * rng.normal() : 1.9 + 0.2 * rng.uniform());
      assessor.add(all.back());
    }
    const std::uint64_t count = assessor.result().correct_fraction_blind.count;
    EXPECT_EQ(count, blind_correct_count(all, c)) << n << " distances";
    EXPECT_GT(count, 0u);  // the comparison sees distances counted and not counted
    EXPECT_LT(count, n);
  }
}

TEST(Assessment, EdgeCasesGiveNoNaN) {
  const AssessmentConfig c{0.01, 1.0};
  const auto finite = [](const Assessment& a) {
    for (double x : {a.detected_fraction.value, a.detected_fraction.stderr, a.detected_fraction.low,
                     a.detected_fraction.high, a.mean_m.value, a.mean_m.stderr, a.precision_m.value,
                     a.precision_m.stderr, a.accuracy_m->value, a.accuracy_m->stderr,
                     a.correct_fraction_truth->value, a.correct_fraction_blind.value})
      EXPECT_TRUE(std::isfinite(x));
  };
  finite(assess({}, c));
  finite(assess({std::nullopt, std::nullopt}, c));
  const Assessment one = assess({1.001}, c);
  finite(one);
  EXPECT_DOUBLE_EQ(one.mean_m.value, 1.001);
  EXPECT_EQ(one.precision_m.value, 0.0);  // undefined for one measurement: 0 +- 0
  EXPECT_EQ(one.precision_m.stderr, 0.0);
  EXPECT_EQ(relative_stderr(one, "precision_m"), std::numeric_limits<double>::infinity());
  EXPECT_EQ(one.correct_fraction_blind.count, 1u);
  finite(assess({1.0, 1.0, 1.0}, c));  // zero spread
}

TEST(Assessment, RelativeStderrOfNamedFigures) {
  std::vector<std::optional<double>> d;
  Rng rng(5);
  for (int i = 0; i < 400; ++i) d.push_back(1.0 + 0.01 * rng.normal());
  const Assessment a = assess(d, AssessmentConfig{0.01, 1.0});
  EXPECT_DOUBLE_EQ(relative_stderr(a, "distance_m"), a.mean_m.stderr / a.mean_m.value);
  EXPECT_DOUBLE_EQ(relative_stderr(a, "precision_m"), a.precision_m.stderr / a.precision_m.value);
  // All detected: the binomial stderr is 0, the Wilson interval is not.
  EXPECT_EQ(a.detected_fraction.stderr, 0.0);
  EXPECT_GT(relative_stderr(a, "detected_fraction"), 0.0);
  EXPECT_LT(relative_stderr(a, "detected_fraction"), 0.01);
  for (const char* name : {"accuracy_m", "correct_fraction", "correct_fraction_blind"})
    EXPECT_TRUE(std::isfinite(relative_stderr(a, name))) << name;
  EXPECT_THROW(relative_stderr(a, "speed"), std::invalid_argument);
  EXPECT_THROW(relative_stderr(assess(d, AssessmentConfig{0.01, std::nullopt}), "accuracy_m"),
               std::invalid_argument);
  // One detection: a mean without a stderr is no converged mean.
  EXPECT_EQ(relative_stderr(assess({1.0, std::nullopt}, AssessmentConfig{0.01, 1.0}), "distance_m"),
            std::numeric_limits<double>::infinity());
}

TEST(Assessment, WilsonIntervalAtTheEnds) {
  const Fraction none = make_fraction(0, 10, "m"), all = make_fraction(10, 10, "m"),
                 empty = make_fraction(0, 0, "m");
  EXPECT_EQ(none.low, 0.0);
  EXPECT_NEAR(none.high, 1.0 / 11.0, 1e-12);  // z = 1: z^2 / (M + z^2)
  EXPECT_NEAR(all.low, 10.0 / 11.0, 1e-12);
  EXPECT_NEAR(all.high, 1.0, 1e-12);
  EXPECT_EQ(empty.low, 0.0);
  EXPECT_EQ(empty.high, 1.0);
  EXPECT_THROW(assess({1.0}, AssessmentConfig{0.0, std::nullopt}), std::invalid_argument);
}

// The table of figures: one row per name, each pointing at its own member,
// the truth figures absent without a truth.
TEST(Assessment, FigureTableNamesEachFigureOnce) {
  const Assessment a = assess({1.0, 1.01, std::nullopt}, AssessmentConfig{0.01, 1.0});
  const Assessment blind = assess({1.0, 1.01}, AssessmentConfig{0.01, std::nullopt});
  const std::vector<std::pair<const char*, const Figure*>> want = {
      {"distance_m", &a.mean_m},
      {"precision_m", &a.precision_m},
      {"accuracy_m", &*a.accuracy_m},
      {"correct_fraction", &*a.correct_fraction_truth},
      {"correct_fraction_blind", &a.correct_fraction_blind},
      {"detected_fraction", &a.detected_fraction}};
  ASSERT_EQ(figures().size(), want.size());
  for (std::size_t i = 0; i < want.size(); ++i) {
    const FigureInfo& f = figures()[i];
    SCOPED_TRACE(want[i].first);
    EXPECT_EQ(f.name, want[i].first);
    EXPECT_EQ(&figure_info(want[i].first), &f);
    EXPECT_EQ(f.of(a), want[i].second);
    EXPECT_EQ(f.fraction != nullptr,
              std::string_view(f.name).find("fraction") != std::string_view::npos);
    EXPECT_EQ(f.needs_truth, f.of(blind) == nullptr);
  }
  try {
    figure_info("precision");
    FAIL() << "no error for an unknown figure";
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(
        e.what(),
        "unknown figure 'precision' (distance_m, precision_m, accuracy_m, correct_fraction, "
        "correct_fraction_blind, detected_fraction)");
  }
}

std::string why(const Figure& f) { return f.undefined ? f.undefined->reason : ""; }

// What the data cannot give is marked where it is computed, with the reason
// the report prints (docs/outputs.md, "Figures and fractions").
TEST(Assessment, UndefinedFiguresSayWhy) {
  const AssessmentConfig c{0.01, 1.0};
  const Assessment none = assess({std::nullopt, std::nullopt}, c);
  for (const Figure* f : {&none.mean_m, &*none.accuracy_m}) {
    EXPECT_FALSE(f->has_value());
    EXPECT_EQ(why(*f), "no detected measurement");
  }
  EXPECT_FALSE(none.precision_m.has_value());
  EXPECT_EQ(why(none.precision_m), "needs at least 2 detected measurements");
  EXPECT_FALSE(none.blind_window.centroid_m);

  const Assessment one = assess({1.001}, c);
  EXPECT_TRUE(one.mean_m.has_value());
  EXPECT_FALSE(one.mean_m.has_stderr());
  EXPECT_EQ(why(one.mean_m), "needs at least 2 measurements");
  EXPECT_FALSE(one.precision_m.has_value());
  EXPECT_EQ(why(one.precision_m), "needs at least 2 measurements");
  EXPECT_EQ(why(one.correct_fraction_blind), "needs at least 2 measurements");

  const Assessment two = assess({1.0, std::nullopt}, c);
  EXPECT_TRUE(two.mean_m.has_value());
  EXPECT_EQ(why(two.mean_m), "needs at least 2 detected measurements");

  const Assessment many = assess({1.0, 1.01, 0.99}, c);
  for (const FigureInfo& f : figures())
    EXPECT_EQ(f.of(many)->undefined.has_value(), f.fraction != nullptr)
        << f.name;  // fractions of 1
  EXPECT_EQ(why(many.detected_fraction),
            "the binomial stderr is 0 at a fraction of 0 or 1; see interval_68");
  EXPECT_FALSE(assess({1.0, 1.01, std::nullopt}, c).detected_fraction.undefined);

  EXPECT_EQ(why(make_fraction(0, 0, "shots")), "no shots");
  EXPECT_FALSE(make_fraction(0, 0, "shots").has_value());
  EXPECT_EQ(why(make_fraction(1, 1, "shots")), "needs at least 2 shots");
  EXPECT_TRUE(make_fraction(1, 1, "shots").has_value());

  EXPECT_EQ(why(rate_over_shots(5.0, 1.0, 1)), "needs at least 2 shots");
  EXPECT_EQ(why(rate_over_shots(0.0, 0.0, 7)), "nothing counted in 7 shots");
  EXPECT_FALSE(rate_over_shots(0.0, 0.0, 7).has_stderr());
  EXPECT_TRUE(rate_over_shots(0.0, 0.0, 7).has_value());
  EXPECT_FALSE(rate_over_shots(5.0, 1.0, 2).undefined);
}

// The window the blind fraction counted in: the centroid over +- 2N bins of the
// highest bin, +- N w around it, and exactly the distances inside it counted.
TEST(Assessment, BlindWindowIsWhereTheBlindCountCounted) {
  const AssessmentConfig c{0.01, std::nullopt};  // w = 5 mm, N = 6
  // Bins [1.000, 1.005): 3 at 1.002; [1.005, 1.010): 1 at 1.007; an outlier far away.
  const std::vector<std::optional<double>> d = {1.002, 1.002, 1.002, 1.007, 1.031, 1.032, 5.0};
  const Assessment a = assess(d, c);
  const BlindWindow& w = a.blind_window;
  EXPECT_DOUBLE_EQ(w.bin_width_m, 0.005);
  EXPECT_DOUBLE_EQ(w.half_width_m, 0.03);
  ASSERT_TRUE(w.centroid_m);
  // Bins 200 (3), 201 (1), 206 (2) are within +- 12 of bin 200; 1000 is not.
  EXPECT_NEAR(*w.centroid_m, (3 * 1.0025 + 1 * 1.0075 + 2 * 1.0325) / 6, 1e-12);
  std::uint64_t inside = 0;
  for (const auto& x : d) inside += std::fabs(*x - *w.centroid_m) <= w.half_width_m;
  EXPECT_EQ(a.correct_fraction_blind.count, inside);
  EXPECT_EQ(inside, 6u);  // 1.032 is 0.019 past the centroid, inside; 5.0 is not
  // An explicit bin width changes w and N together.
  const Assessment wide = assess(d, AssessmentConfig{0.01, std::nullopt, 0.004});
  EXPECT_DOUBLE_EQ(wide.blind_window.bin_width_m, 0.004);
  EXPECT_DOUBLE_EQ(wide.blind_window.half_width_m, 8 * 0.004);
}

}  // namespace

// TDC kernel (pure C++, no SystemC): code-edge tables, quantisation, the code
// distribution under uniform illumination with even/odd and per-code DNL, and
// the Gaussian jitter with its under- and overflows. Fixed seeds; statistical
// tolerances are 3 standard errors unless said otherwise.
#include <gtest/gtest.h>

#include <boost/math/distributions/chi_squared.hpp>
#include <boost/math/distributions/normal.hpp>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <stdexcept>
#include <vector>

#include "moments.hpp"
#include "physics/random.hpp"
#include "pixel/photon_source.hpp"
#include "pixel/tdc.hpp"
#include "pixel/tdc_arbiter.hpp"

namespace {

using dtof::pixel::edges_from_dnl;
using dtof::pixel::edges_from_even_odd;
using dtof::pixel::edges_from_inl;
using dtof::pixel::kNever;
using dtof::pixel::Quantization;
using dtof::pixel::TdcConfig;
using dtof::pixel::TdcKernel;
using dtof::pixel::TdcMode;
using dtof::pixel::TdcSample;
using dtof::rng::Rng;
using dtof::rng::StreamKey;

using Kind = TdcSample::Kind;

void expect_table(const std::vector<double>& e, std::int64_t codes) {
  ASSERT_EQ(static_cast<std::int64_t>(e.size()), codes + 1);
  EXPECT_EQ(e.front(), 0.0);
  EXPECT_EQ(e.back(), static_cast<double>(codes));
  for (std::size_t i = 1; i < e.size(); ++i) EXPECT_GT(e[i], e[i - 1]) << "edge " << i;
}

// A fixed, irregular DNL pattern within +-0.4 LSB, with a nonzero mean.
std::vector<double> dnl_pattern(int codes) {
  std::vector<double> d;
  for (int k = 0; k < codes; ++k)
    d.push_back(0.4 * std::sin(2.3 * k + 0.7) * std::cos(0.37 * k * k));
  return d;
}

// --------------------------------------------------------------- tables -----

TEST(Tdc, EdgesFromEvenOdd) {
  for (double d : {0.1, -0.05, 0.0}) {
    const std::int64_t codes = 256;
    const auto e = edges_from_even_odd(codes, d);
    expect_table(e, codes);
    for (std::int64_t k = 0; k < codes; ++k) {
      const double width = e[static_cast<std::size_t>(k) + 1] - e[static_cast<std::size_t>(k)];
      EXPECT_NEAR(width, k % 2 ? 1 - d : 1 + d, 1e-12) << "code " << k;
    }
  }
}

TEST(Tdc, EdgesFromDnlRenormalisesTheMean) {
  const auto d = dnl_pattern(64);
  double mean = 0;
  for (double x : d) mean += x / 64;
  ASSERT_GT(std::fabs(mean), 1e-3);  // the pattern has a nonzero mean
  const auto e = edges_from_dnl(d);
  expect_table(e, 64);
  // Widths are proportional to 1 + dnl and sum to the range.
  const double scale = 1.0 / (1.0 + mean);
  double total = 0;
  for (std::size_t k = 0; k < d.size(); ++k) {
    const double width = e[k + 1] - e[k];
    EXPECT_NEAR(width, (1 + d[k]) * scale, 1e-12) << "code " << k;
    total += width;
  }
  EXPECT_NEAR(total, 64.0, 1e-12);
  // A zero-mean table is kept as is.
  const std::vector<double> z{0.2, -0.2, 0.1, -0.1};
  const auto ez = edges_from_dnl(z);
  expect_table(ez, 4);
  EXPECT_NEAR(ez[1], 1.2, 1e-15);
  EXPECT_NEAR(ez[2], 2.0, 1e-15);
  EXPECT_NEAR(ez[3], 3.1, 1e-15);
}

TEST(Tdc, EdgesFromInl) {
  std::vector<double> inl(16);
  for (std::size_t k = 1; k < inl.size(); ++k)
    inl[k] = 0.3 * std::sin(0.9 * static_cast<double>(k));
  const auto e = edges_from_inl(inl);
  expect_table(e, 16);
  for (std::size_t k = 0; k < inl.size(); ++k) EXPECT_EQ(e[k], static_cast<double>(k) + inl[k]);
}

TEST(Tdc, ConstructorValidatesTheTable) {
  TdcConfig c;
  c.bits = 4;
  c.edges_lsb = edges_from_even_odd(16, 0.1);
  EXPECT_NO_THROW(TdcKernel{c});
  c.edges_lsb.pop_back();
  EXPECT_THROW(TdcKernel{c}, std::invalid_argument);
  c.edges_lsb = edges_from_even_odd(16, 0.1);
  std::swap(c.edges_lsb[3], c.edges_lsb[4]);
  EXPECT_THROW(TdcKernel{c}, std::invalid_argument);
}

// ------------------------------------------------------------- quantise -----

TEST(Tdc, QuantiseIdeal) {
  TdcConfig c;
  c.bits = 8;
  const TdcKernel k(c);
  EXPECT_EQ(k.quantise(0.0), 0);
  EXPECT_EQ(k.quantise(0.999), 0);
  EXPECT_EQ(k.quantise(1.0), 1);
  EXPECT_EQ(k.quantise(17.5), 17);
  EXPECT_EQ(k.quantise(255.999), 255);
  EXPECT_EQ(k.quantise(-1e-9), -1);
  EXPECT_EQ(k.quantise(-5.0), -1);
  EXPECT_EQ(k.quantise(256.0), 256);
  EXPECT_EQ(k.quantise(1e9), 256);
}

// An offset (an array pixel's skew) delays every measured time by itself:
// the code of t with offset o is the code of t + o; 0 changes nothing.
TEST(Tdc, OffsetDelaysTheMeasuredTime) {
  TdcConfig c;
  c.jitter_sigma_s = 100e-12;
  const TdcKernel plain(c);
  c.offset_s = 1e-9;  // 4 LSB
  const TdcKernel skewed(c);
  c.offset_s = -20e-9;
  const TdcKernel early(c);
  for (std::uint64_t shot = 0; shot < 50; ++shot) {
    const StreamKey key{7, 0, 0, shot, dtof::rng::Purpose::tdc_jitter};
    const double t = 10e-9 + 1e-10 * static_cast<double>(shot);
    const TdcSample a = plain.convert(t, key), b = skewed.convert(t, key);
    EXPECT_DOUBLE_EQ(b.measured_s, a.measured_s + 1e-9);
    EXPECT_EQ(b.trigger_s, a.trigger_s);  // the trigger itself is where it was
    EXPECT_EQ(b.code, plain.quantise((a.measured_s + 1e-9) / c.lsb_s));
    EXPECT_NE(b.code, a.code);
    EXPECT_EQ(early.convert(t, key).kind, Kind::underflow);  // before the start
  }
  c.offset_s = std::nan("");
  EXPECT_THROW(TdcKernel{c}, std::invalid_argument);
}

TEST(Tdc, QuantiseTableOfIdealEdgesIsTheFloor) {
  TdcConfig ideal;
  ideal.bits = 6;
  TdcConfig table = ideal;
  table.edges_lsb = edges_from_even_odd(64, 0.0);
  const TdcKernel a(ideal), b(table);
  Rng rng(0x7DC0);
  for (int i = 0; i < 100000; ++i) {
    const double t = -10 + 84 * rng.uniform();
    ASSERT_EQ(a.quantise(t), b.quantise(t)) << t;
  }
  for (double t : {-1e-12, 0.0, 1.0, 63.0, 63.999, 64.0, 65.0})
    EXPECT_EQ(a.quantise(t), b.quantise(t)) << t;
  EXPECT_EQ(b.quantise(64.0), 64);
  EXPECT_EQ(b.quantise(-1e-12), -1);
}

TEST(Tdc, QuantiseWithEdges) {
  TdcConfig c;
  c.bits = 2;
  c.edges_lsb = {0.0, 1.2, 1.9, 3.1, 4.0};
  const TdcKernel k(c);
  EXPECT_EQ(k.quantise(-0.1), -1);
  EXPECT_EQ(k.quantise(0.0), 0);
  EXPECT_EQ(k.quantise(1.19), 0);
  EXPECT_EQ(k.quantise(1.2), 1);  // code k covers [edge_k, edge_k+1)
  EXPECT_EQ(k.quantise(1.95), 2);
  EXPECT_EQ(k.quantise(3.1), 3);
  EXPECT_EQ(k.quantise(3.99), 3);
  EXPECT_EQ(k.quantise(4.0), 4);
  EXPECT_EQ(k.quantise(100.0), 4);
}

// Rounding (the seed's quantisation): code k covers [k - 1/2, k + 1/2) LSB, or
// its edges less half an LSB; floor gives the same times other codes.
TEST(Tdc, QuantiseByRounding) {
  TdcConfig c;
  c.bits = 2;
  c.quantization = Quantization::round;
  const TdcKernel ideal(c);
  EXPECT_EQ(ideal.quantise(-0.51), -1);
  EXPECT_EQ(ideal.quantise(-0.5), 0);
  EXPECT_EQ(ideal.quantise(0.49), 0);
  EXPECT_EQ(ideal.quantise(0.5), 1);
  EXPECT_EQ(ideal.quantise(3.49), 3);
  EXPECT_EQ(ideal.quantise(3.5), 4);  // overflow from half an LSB before the range's end
  c.edges_lsb = {0.0, 1.2, 1.9, 3.1, 4.0};
  const TdcKernel edges(c);
  EXPECT_EQ(edges.quantise(-0.51), -1);
  EXPECT_EQ(edges.quantise(0.69), 0);
  EXPECT_EQ(edges.quantise(0.7), 1);
  EXPECT_EQ(edges.quantise(1.4), 2);
  EXPECT_EQ(edges.quantise(3.49), 3);
  EXPECT_EQ(edges.quantise(3.5), 4);
  c.quantization = Quantization::floor;  // the twin: floor puts 0.7 and 3.5 elsewhere
  EXPECT_EQ(TdcKernel(c).quantise(0.7), 0);
  EXPECT_EQ(TdcKernel(c).quantise(3.5), 3);
}

// ------------------------------------------------- uniform illumination -----

// Codes of n stop times uniform on [0, range); no jitter; one stream key per sample.
std::vector<std::uint64_t> uniform_histogram(const TdcKernel& k, int n, std::uint64_t seed) {
  const auto& c = k.config();
  std::vector<std::uint64_t> h(static_cast<std::size_t>(c.codes()), 0);
  Rng rng(dtof::rng::hash_words({0x0D1F, seed}));
  for (int i = 0; i < n; ++i) {
    const double t = c.range_s() * (1.0 - rng.uniform());  // [0, range)
    StreamKey key{seed, 0, 0, static_cast<std::uint64_t>(i)};
    const TdcSample s = k.convert(t, key);
    EXPECT_EQ(s.kind, Kind::code);
    if (s.kind != Kind::code) continue;
    ++h[static_cast<std::size_t>(s.code)];
  }
  return h;
}

// The even/odd count ratio of a TDC whose table has even codes wider by
// kernel_d, against the ratio for d.
::testing::AssertionResult even_odd_ratio_fits(double kernel_d, double d) {
  TdcConfig c;
  c.bits = 8;
  c.edges_lsb = edges_from_even_odd(c.codes(), kernel_d);
  const TdcKernel k(c);
  const int n = 1000000;
  const auto h = uniform_histogram(k, n, d > 0 ? 1 : 2);
  double even = 0, odd = 0;
  for (std::size_t i = 0; i < h.size(); ++i) (i % 2 ? odd : even) += static_cast<double>(h[i]);
  EXPECT_EQ(even + odd, n);
  // even ~ Binomial(n, p), p = (1 + d) / 2, odd = n - even; R = even / odd = f(p_hat),
  // f(p) = p / (1 - p), f'(p) = 1 / (1 - p)^2: se(R) = sqrt(p (1 - p) / n) / (1 - p)^2.
  const double p = (1 + d) / 2;
  const double expected = (1 + d) / (1 - d);
  const double se = std::sqrt(p * (1 - p) / n) / ((1 - p) * (1 - p));
  const double ratio = even / odd;
  std::printf("dnl_even %+.2f (kernel %+.2f): even/odd %.5f, theory %.5f, se %.5f (%+.2f se)\n", d,
              kernel_d, ratio, expected, se, (ratio - expected) / se);
  return within_sigmas(ratio, expected, se) << " for dnl_even " << d;
}

TEST(Tdc, EvenOddDnlRatioUnderUniformIllumination) {
  for (double d : {0.1, -0.05}) EXPECT_TRUE(even_odd_ratio_fits(d, d));
}

// The negative twin: an ideal TDC fails the same check.
TEST(Tdc, EvenOddDnlRatioDetectsAMissingDnl) {
  for (double d : {0.1, -0.05}) EXPECT_FALSE(even_odd_ratio_fits(0.0, d));
}

struct CodeWidthCheck {
  ::testing::AssertionResult every_code, chi_square;
};

// Code counts under uniform illumination of a TDC with the table `kernel_edges`,
// against the code widths of `edges`: each code within 4 sigma, not 3, as 64
// codes are tested at once (Bonferroni-style: the chance that any of 64 exceeds
// 4 sigma is about 64 * 6.3e-5 = 0.4 %), and the chi-square.
CodeWidthCheck code_widths_fit(const std::vector<double>& kernel_edges,
                               const std::vector<double>& edges) {
  TdcConfig c;
  c.bits = 6;
  c.edges_lsb = kernel_edges;
  const TdcKernel k(c);
  const int n = 64 * 20000;
  const auto h = uniform_histogram(k, n, 3);
  double chi2 = 0, worst = 0;
  int worst_code = -1;
  for (std::size_t i = 0; i < h.size(); ++i) {
    const double p = (edges[i + 1] - edges[i]) / 64.0;
    const double mean = n * p, sd = std::sqrt(n * p * (1 - p));
    const double z = (static_cast<double>(h[i]) - mean) / sd;
    chi2 += (static_cast<double>(h[i]) - mean) * (static_cast<double>(h[i]) - mean) / mean;
    if (std::fabs(z) > std::fabs(worst)) worst = z, worst_code = static_cast<int>(i);
  }
  const boost::math::chi_squared dist(63);  // 64 bins, total fixed
  const double pvalue = boost::math::cdf(boost::math::complement(dist, chi2));
  std::printf("per-code DNL: chi2 %.2f / 63 dof, p = %.4f; worst code %d at %+.2f sigma\n", chi2,
              pvalue, worst_code, worst);
  return {(std::fabs(worst) < 4.0 ? ::testing::AssertionSuccess() : ::testing::AssertionFailure())
              << "worst code " << worst_code << " at " << worst << " sigma",
          (pvalue > 1e-3 ? ::testing::AssertionSuccess() : ::testing::AssertionFailure())
              << "chi2 " << chi2 << " / 63 dof, p = " << pvalue};
}

TEST(Tdc, PerCodeDnlTableReproducesCodeWidths) {
  const auto table = edges_from_dnl(dnl_pattern(64));
  const CodeWidthCheck r = code_widths_fit(table, table);
  EXPECT_TRUE(r.every_code);
  EXPECT_TRUE(r.chi_square);
}

// The negative twin: a TDC with another DNL table (the pattern of half the
// amplitude) fails the same checks.
TEST(Tdc, PerCodeDnlCheckDetectsAWrongTable) {
  std::vector<double> half = dnl_pattern(64);
  for (double& x : half) x /= 2;
  const CodeWidthCheck r = code_widths_fit(edges_from_dnl(half), edges_from_dnl(dnl_pattern(64)));
  EXPECT_FALSE(r.every_code);
  EXPECT_FALSE(r.chi_square);
}

// ---------------------------------------------------------------- jitter -----

TEST(Tdc, NoStopAndNoJitter) {
  TdcConfig c;
  const TdcKernel k(c);
  const StreamKey key{1, 2, 3, 4};
  const TdcSample none = k.convert(kNever, key);
  EXPECT_EQ(none.kind, Kind::no_stop);
  EXPECT_EQ(none.code, -1);
  const TdcSample s = k.convert(1000e-12, key);  // 4 LSB of 250 ps
  EXPECT_EQ(s.kind, Kind::code);
  EXPECT_EQ(s.code, 4);
  EXPECT_EQ(s.trigger_s, 1000e-12);
  EXPECT_EQ(s.measured_s, 1000e-12);
  EXPECT_EQ(k.convert(c.range_s(), key).kind, Kind::overflow);
  EXPECT_EQ(k.convert(c.range_s(), key).code, -1);
  EXPECT_EQ(k.convert(-1e-15, key).kind, Kind::underflow);
  EXPECT_EQ(k.convert(0.0, key).code, 0);
}

struct JitterCheck {
  ::testing::AssertionResult mean, sd;
};

// Measured minus true stop times of a TDC with jitter kernel_sigma_s whose
// stops are `delay_s` late, against a zero mean and a spread of sigma_s.
JitterCheck jitter_fits(double kernel_sigma_s, double delay_s, double sigma_s) {
  TdcConfig c;
  c.jitter_sigma_s = kernel_sigma_s;
  const TdcKernel k(c);
  const double stop = c.range_s() / 2;
  const int n = 200000;
  double sum = 0, sum2 = 0;
  for (int i = 0; i < n; ++i) {
    const StreamKey key{11, 0, 0, static_cast<std::uint64_t>(i)};
    const TdcSample s = k.convert(stop + delay_s, key);
    EXPECT_EQ(s.kind, Kind::code);
    EXPECT_EQ(s.trigger_s, stop + delay_s);
    EXPECT_EQ(s.code, k.quantise(s.measured_s / c.lsb_s));
    const double x = s.measured_s - stop;
    sum += x;
    sum2 += x * x;
  }
  const double mean = sum / n;
  const double sd = std::sqrt((sum2 - n * mean * mean) / (n - 1));
  // se of the mean sigma / sqrt(n); of the sample sd of a normal, sigma / sqrt(2 (n - 1)).
  const double se_mean = sigma_s / std::sqrt(n), se_sd = sigma_s / std::sqrt(2.0 * (n - 1));
  std::printf("jitter: mean %+.4f ps +- %.4f ps, sd %.4f ps +- %.4f ps (sigma %.1f ps)\n",
              mean * 1e12, se_mean * 1e12, sd * 1e12, se_sd * 1e12, sigma_s * 1e12);
  return {within_sigmas(mean, 0.0, se_mean) << " (mean)", within_sigmas(sd, sigma_s, se_sd)
                                                              << " (sd)"};
}

TEST(Tdc, JitterIsGaussianWithSigma) {
  const JitterCheck r = jitter_fits(100e-12, 0.0, 100e-12);
  EXPECT_TRUE(r.mean);
  EXPECT_TRUE(r.sd);
  // The same key gives the same draw; another shot another.
  TdcConfig c;
  c.jitter_sigma_s = 100e-12;
  const TdcKernel k(c);
  const double stop = c.range_s() / 2;
  const StreamKey key{11, 0, 0, 5};
  EXPECT_EQ(k.convert(stop, key).measured_s, k.convert(stop, key).measured_s);
  EXPECT_NE(k.convert(stop, key).measured_s, k.convert(stop, StreamKey{11, 0, 0, 6}).measured_s);
}

// The negative twins: 5 % more jitter fails the spread, stops 2 ps (9 se) late
// fail the mean.
TEST(Tdc, JitterCheckDetectsAWrongSigmaOrADelay) {
  EXPECT_FALSE(jitter_fits(105e-12, 0.0, 100e-12).sd);
  EXPECT_FALSE(jitter_fits(100e-12, 2e-12, 100e-12).mean);
}

// Stops one sigma_s inside either end of the range of a TDC with jitter
// kernel_sigma_s: under- and overflows appear with probability Phi(-1) each,
// within 3 binomial standard errors. The results: underflows, overflows.
std::vector<::testing::AssertionResult> range_tails_fit(double kernel_sigma_s, double sigma_s) {
  TdcConfig c;
  c.jitter_sigma_s = kernel_sigma_s;
  const TdcKernel k(c);
  const int n = 100000;
  const double p = boost::math::cdf(boost::math::normal(), -1.0);
  const double se = std::sqrt(n * p * (1 - p));
  std::vector<::testing::AssertionResult> tails;
  for (bool low : {true, false}) {
    const double stop = low ? sigma_s : c.range_s() - sigma_s;
    int under = 0, over = 0, codes = 0;
    for (int i = 0; i < n; ++i) {
      const StreamKey key{12, 0, 0, static_cast<std::uint64_t>(i)};
      const TdcSample s = k.convert(stop, key);
      switch (s.kind) {
        case Kind::underflow:
          ++under;
          EXPECT_LT(s.measured_s, 0.0);
          EXPECT_EQ(s.code, -1);
          break;
        case Kind::overflow:
          ++over;
          EXPECT_GE(s.measured_s, c.range_s());
          EXPECT_EQ(s.code, -1);
          break;
        case Kind::code:
          ++codes;
          EXPECT_GE(s.code, 0);
          EXPECT_LT(s.code, c.codes());
          break;
        case Kind::no_stop: ADD_FAILURE() << "no_stop with a finite stop";
      }
    }
    const int tail = low ? under : over;
    std::printf("%s: %d of %d (expected %.1f +- %.1f)\n", low ? "underflow" : "overflow", tail, n,
                n * p, se);
    EXPECT_EQ(low ? over : under, 0);  // 2.5e3 sigma away from the other end
    EXPECT_EQ(under + over + codes, n);
    tails.push_back(within_sigmas(tail, n * p, se) << (low ? " underflows" : " overflows"));
  }
  return tails;
}

TEST(Tdc, JitterUnderflowAndOverflow) {
  for (const auto& tail : range_tails_fit(100e-12, 100e-12)) EXPECT_TRUE(tail);
}

// The negative twin: 10 % more jitter fails the same check at both ends.
TEST(Tdc, JitterTailsDetectAWrongSigma) {
  for (const auto& tail : range_tails_fit(110e-12, 100e-12)) EXPECT_FALSE(tail);
}

// A first-event TDC: the first trigger offered after start() stops it, every
// one is counted, and start() opens the next shot afresh.
TEST(Tdc, FirstOfferedTriggerStopsEveryOneCounts) {
  TdcKernel k(TdcConfig{});
  k.start();
  EXPECT_EQ(k.stop_s(), kNever);
  EXPECT_EQ(k.offered(), 0u);
  EXPECT_TRUE(k.offer(3e-9));
  EXPECT_FALSE(k.offer(4e-9));
  EXPECT_FALSE(k.offer(1e-9));  // a coincidence may stamp an earlier edge: still not the stop
  EXPECT_EQ(k.stop_s(), 3e-9);
  EXPECT_EQ(k.offered(), 3u);
  k.start();
  EXPECT_EQ(k.stop_s(), kNever);
  EXPECT_EQ(k.offered(), 0u);
  EXPECT_TRUE(k.offer(5e-9));
  EXPECT_EQ(k.stop_s(), 5e-9);
}

// A multi-event TDC stops on every trigger of the shot, up to max_events, but
// not on those within its dead time after a stop (nor on an earlier stamp).
TEST(Tdc, MultiEventStopsOnEachTriggerOutsideItsDeadTime) {
  TdcConfig c;
  c.mode = TdcMode::multi;
  c.max_events = 3;
  c.dead_time_s = 2e-9;
  TdcKernel k(c);
  k.start();
  EXPECT_TRUE(k.offer(1e-9));
  EXPECT_FALSE(k.offer(2.9e-9));  // converting
  EXPECT_TRUE(k.offer(3.1e-9));   // the dead time is over
  EXPECT_FALSE(k.offer(2e-9));    // an earlier stamp
  EXPECT_TRUE(k.offer(6e-9));
  EXPECT_FALSE(k.offer(9e-9));  // max_events reached
  EXPECT_EQ(k.stops(), (std::vector<double>{1e-9, 3.1e-9, 6e-9}));
  EXPECT_EQ(k.stop_s(), 6e-9);
  EXPECT_EQ(k.offered(), 6u);
  k.start();
  EXPECT_TRUE(k.stops().empty());
  EXPECT_EQ(k.stop_s(), kNever);
}

// Last-hit: each trigger restarts the conversion, the last one (outside the
// dead time) is the shot's only stop.
TEST(Tdc, LastHitKeepsTheLastTrigger) {
  TdcConfig c;
  c.mode = TdcMode::last;
  c.dead_time_s = 1e-9;
  TdcKernel k(c);
  k.start();
  EXPECT_TRUE(k.offer(1e-9));
  EXPECT_TRUE(k.offer(4e-9));
  EXPECT_FALSE(k.offer(4.5e-9));
  EXPECT_EQ(k.stops(), std::vector<double>{4e-9});
  EXPECT_EQ(k.offered(), 3u);
}

// The gate [start, stop): triggers stamped outside it are counted, never stop.
TEST(Tdc, GateIgnoresTriggersOutsideIt) {
  for (TdcMode mode : {TdcMode::first, TdcMode::multi, TdcMode::last}) {
    TdcConfig c;
    c.mode = mode;
    c.max_events = mode == TdcMode::multi ? 10 : 1;
    c.gate_start_s = 2e-9;
    c.gate_stop_s = 5e-9;
    TdcKernel k(c);
    k.start();
    EXPECT_FALSE(k.offer(1e-9));
    EXPECT_TRUE(k.offer(2e-9));
    EXPECT_EQ(k.offer(4e-9), mode != TdcMode::first);
    EXPECT_FALSE(k.offer(5e-9));
    EXPECT_EQ(k.offered(), 4u);
    EXPECT_EQ(k.stop_s(), mode == TdcMode::first ? 2e-9 : 4e-9);
  }
}

TEST(Tdc, ConstructorValidatesTheModeKeys) {
  TdcConfig c;
  c.max_events = 2;  // first-event: one stop
  EXPECT_THROW(TdcKernel{c}, std::invalid_argument);
  c.mode = TdcMode::multi;
  EXPECT_NO_THROW(TdcKernel{c});
  c.max_events = 0;
  EXPECT_THROW(TdcKernel{c}, std::invalid_argument);
  c = TdcConfig{};
  c.dead_time_s = -1e-9;
  EXPECT_THROW(TdcKernel{c}, std::invalid_argument);
  c = TdcConfig{};
  c.gate_start_s = 3e-9;
  c.gate_stop_s = 3e-9;
  EXPECT_THROW(TdcKernel{c}, std::invalid_argument);
}

// Each stop of a shot has its own jitter draw; stop 0 has the first-event TDC's.
TEST(Tdc, EachStopOfAShotHasItsOwnJitter) {
  TdcConfig c;
  c.jitter_sigma_s = 100e-12;
  c.mode = TdcMode::multi;
  c.max_events = 4;
  const TdcKernel k(c);
  StreamKey key{7, 0, 0, 11};
  const double t = 10e-9;
  EXPECT_EQ(k.convert(t, key, 0).measured_s, k.convert(t, key).measured_s);
  EXPECT_NE(k.convert(t, key, 1).measured_s, k.convert(t, key, 0).measured_s);
  EXPECT_NE(k.convert(t, key, 2).measured_s, k.convert(t, key, 1).measured_s);
}

}  // namespace

// The shared TDC's arbitration (tdc_arbiter.hpp): the earliest trigger by the
// time it is recognised wins whatever the order the pixels are offered in
// (the shot level offers pixel by pixel, the pin level in time order), the
// lower address on a tie; the winner's stamp (a coincidence's first edge)
// stops the TDC; start() forgets the shot.
TEST(TdcArbiter, FirstComeFirstServedInAnyOfferOrder) {
  dtof::pixel::TdcArbiter a(3);
  EXPECT_EQ(a.winner(), -1);
  EXPECT_EQ(a.stop_s(), kNever);
  a.offer(2, 5e-9, 4e-9);
  a.offer(1, 7e-9, 1e-9);  // stamps earlier, recognised later: loses
  a.offer(2, 6e-9, 6e-9);
  a.offer(0, 5e-9, 4.5e-9);  // the same instant as pixel 2: the lower address
  EXPECT_EQ(a.winner(), 0);
  EXPECT_EQ(a.stop_s(), 4.5e-9);
  EXPECT_EQ(a.offered(0), 1u);
  EXPECT_EQ(a.offered(1), 1u);
  EXPECT_EQ(a.offered(2), 2u);
  a.start();
  EXPECT_EQ(a.winner(), -1);
  EXPECT_EQ(a.offered(2), 0u);
  a.offer(1, 3e-9, 3e-9);
  EXPECT_EQ(a.winner(), 1);
  EXPECT_EQ(a.stop_s(), 3e-9);
  EXPECT_THROW(dtof::pixel::TdcArbiter(0), std::invalid_argument);
}

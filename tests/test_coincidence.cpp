// Coincidence kernel (pure C++, no SystemC): exact rolling-window behaviour,
// an independent brute-force reference, and the analytic trigger count for
// Poisson edges. Fixed seeds; statistical tolerances are 3 standard errors of
// the sample mean.
#include <gtest/gtest.h>

#include "moments.hpp"

#include <algorithm>
#include <boost/math/special_functions/gamma.hpp>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <stdexcept>
#include <utility>
#include <vector>

#include "physics/random.hpp"
#include "pixel/coincidence.hpp"
#include "pixel/or_tree.hpp"
#include "pixel/timegrid.hpp"

namespace {

using dtof::pixel::CoincidenceConfig;
using dtof::pixel::CoincidenceKernel;
using dtof::pixel::Timestamp;
using dtof::rng::Rng;

constexpr double ns = 1e-9;

CoincidenceKernel make(int photons, double window, Timestamp ts = Timestamp::first) {
  CoincidenceConfig c;
  c.photons = photons;
  c.window_s = window;
  c.timestamp = ts;
  return CoincidenceKernel(c);
}

// ------------------------------------------------------------ exact -----

TEST(Coincidence, PairFiresWithinTheWindowNotBeyond) {
  {
    auto k = make(2, 1 * ns);
    double stamp = -1;
    EXPECT_FALSE(k.push(0.0, &stamp));
    EXPECT_TRUE(k.push(0.9 * ns, &stamp));
    EXPECT_EQ(stamp, 0.0);
    EXPECT_EQ(k.triggers(), 1u);
  }
  {  // exactly the window apart: fires (the window is closed at its far end)
    auto k = make(2, 1 * ns);
    double stamp = -1;
    EXPECT_FALSE(k.push(0.0, &stamp));
    EXPECT_TRUE(k.push(1 * ns, &stamp));
    EXPECT_EQ(stamp, 0.0);
  }
  {  // 1 fs beyond the window: does not fire
    auto k = make(2, 1 * ns);
    double stamp = -1;
    EXPECT_FALSE(k.push(0.0, &stamp));
    EXPECT_FALSE(k.push(1 * ns + 1e-15, &stamp));
    EXPECT_EQ(stamp, -1);  // untouched when it does not fire
    EXPECT_EQ(k.triggers(), 0u);
  }
  {  // the first edge of the window never fires alone
    auto k = make(2, 1 * ns);
    double stamp;
    EXPECT_FALSE(k.push(5 * ns, &stamp));
    EXPECT_FALSE(k.push(7 * ns, &stamp));
    EXPECT_TRUE(k.push(7.5 * ns, &stamp));
    EXPECT_EQ(stamp, 7 * ns);
  }
}

TEST(Coincidence, TimestampFirstOrLast) {
  for (Timestamp ts : {Timestamp::first, Timestamp::last}) {
    auto k = make(3, 1 * ns, ts);
    double stamp = -1;
    EXPECT_FALSE(k.push(1.0 * ns, &stamp));
    EXPECT_FALSE(k.push(1.3 * ns, &stamp));
    EXPECT_TRUE(k.push(1.8 * ns, &stamp));
    EXPECT_EQ(stamp, ts == Timestamp::first ? 1.0 * ns : 1.8 * ns);
  }
}

TEST(Coincidence, RollingWindowFiresOnEveryCompletingEdge) {
  for (int n : {2, 3, 4}) {
    auto first = make(n, 1 * ns, Timestamp::first), last = make(n, 1 * ns, Timestamp::last);
    std::vector<double> sf, sl;
    // N + 1 edges 0.1 ns apart: the N-th and the (N+1)-th complete N in 1 ns.
    for (int i = 0; i <= n; ++i) {
      const double t = 0.1 * ns * i;
      double a, b;
      const bool fa = first.push(t, &a), fb = last.push(t, &b);
      EXPECT_EQ(fa, i >= n - 1) << "N " << n << " edge " << i;
      EXPECT_EQ(fa, fb);
      if (fa) sf.push_back(a), sl.push_back(b);
    }
    EXPECT_EQ(first.triggers(), 2u) << "N " << n;
    ASSERT_EQ(sf.size(), 2u);
    EXPECT_EQ(sf[0], 0.0);
    EXPECT_EQ(sf[1], 0.1 * ns * 1);
    EXPECT_EQ(sl[0], 0.1 * ns * (n - 1));
    EXPECT_EQ(sl[1], 0.1 * ns * n);
  }
}

// The rolling count is for waveforms: without it the same edges fire the same
// triggers with the same stamps, and the count stays 0 (with it, it does not).
TEST(Coincidence, WithoutTheRollingCountTheTriggersAreTheSame) {
  Rng rng(41);
  auto counted = make(3, 2 * ns), uncounted = make(3, 2 * ns);
  uncounted.keep_count(false);
  int max_count = 0, fired = 0;
  double t = 0;
  for (int i = 0; i < 2000; ++i) {
    t = dtof::pixel::on_grid(t + rng.exponential() * ns);
    double a = -1, b = -1;
    const bool fa = counted.push(t, &a), fb = uncounted.push(t, &b);
    ASSERT_EQ(fa, fb) << "edge " << i;
    ASSERT_EQ(a, b) << "edge " << i;
    fired += fa;
    max_count = std::max(max_count, counted.count());
    EXPECT_EQ(uncounted.count(), 0);
    EXPECT_EQ(uncounted.next_leave(), std::numeric_limits<double>::infinity());
  }
  EXPECT_EQ(counted.triggers(), uncounted.triggers());
  EXPECT_GT(fired, 100);
  EXPECT_GE(max_count, 3);
}

TEST(Coincidence, ResetEmptiesTheWindow) {
  auto k = make(2, 1 * ns);
  double stamp;
  k.push(0.0, &stamp);
  EXPECT_TRUE(k.push(0.5 * ns, &stamp));
  EXPECT_EQ(k.triggers(), 1u);
  k.reset();
  EXPECT_EQ(k.triggers(), 0u);
  EXPECT_EQ(k.count(), 0);
  // A new window: 0.6 ns is close to 0.5 ns of the old one but must not fire.
  EXPECT_FALSE(k.push(0.6 * ns, &stamp));
  EXPECT_EQ(k.count(), 1);
  EXPECT_TRUE(k.push(0.7 * ns, &stamp));
  EXPECT_EQ(stamp, 0.6 * ns);
}

TEST(Coincidence, CountsTheEdgesInTheWindow) {
  auto k = make(3, 1 * ns);
  double stamp;
  EXPECT_EQ(k.count(), 0);
  k.push(0.0, &stamp);
  EXPECT_EQ(k.count(), 1);
  k.push(0.5 * ns, &stamp);
  EXPECT_EQ(k.count(), 2);
  k.push(2.0 * ns, &stamp);  // 0 and 0.5 ns are more than 1 ns earlier
  EXPECT_EQ(k.count(), 1);
  k.push(2.5 * ns, &stamp);
  EXPECT_EQ(k.count(), 2);
  EXPECT_TRUE(k.push(2.6 * ns, &stamp));
  EXPECT_EQ(k.count(), 3);
  k.push(2.7 * ns, &stamp);  // every edge in the window counts, not only the last N
  EXPECT_EQ(k.count(), 4);
}

TEST(Coincidence, CountDecaysAsEdgesLeaveTheWindow) {
  auto k = make(2, 1 * ns);
  double stamp;
  std::vector<std::pair<double, int>> changes;
  k.push(1 * ns, &stamp);
  EXPECT_TRUE(k.push(1.5 * ns, &stamp));
  EXPECT_DOUBLE_EQ(k.next_leave(), 2 * ns + 1e-15);  // inclusive: 1 ns later it still counts
  k.advance(2 * ns, changes);
  EXPECT_TRUE(changes.empty());
  EXPECT_EQ(k.count(), 2);
  k.advance(10 * ns, changes);
  ASSERT_EQ(changes.size(), 2u);
  EXPECT_DOUBLE_EQ(changes[0].first, 2 * ns + 1e-15);
  EXPECT_EQ(changes[0].second, 1);
  EXPECT_DOUBLE_EQ(changes[1].first, 2.5 * ns + 1e-15);
  EXPECT_EQ(changes[1].second, 0);
  EXPECT_EQ(k.count(), 0);
  EXPECT_EQ(k.next_leave(), std::numeric_limits<double>::infinity());
  // A push drops what has left by then too.
  k.push(11 * ns, &stamp);
  k.push(12.5 * ns, &stamp);
  EXPECT_EQ(k.count(), 1);
}

TEST(Coincidence, RejectsBadConfig) {
  EXPECT_THROW(make(1, 1 * ns), std::invalid_argument);
  EXPECT_THROW(make(2, -1 * ns), std::invalid_argument);
  EXPECT_NO_THROW(make(2, 0));
}

// ---------------------------------------------------- random, analytic -----

// Poisson edges of rate lambda in [0, W), sorted.
std::vector<double> poisson_edges(Rng& rng, double lambda, double window) {
  std::vector<double> t;
  for (double x = rng.exponential() / lambda; x < window; x += rng.exponential() / lambda)
    t.push_back(x);
  return t;
}

// Independent reference: an edge fires iff at least N - 1 earlier edges of the
// window lie no more than T before it (plain double loop, no rolling buffer).
std::vector<bool> brute_force_fires(const std::vector<double>& t, int n, double window) {
  std::vector<bool> fires(t.size(), false);
  for (std::size_t i = 0; i < t.size(); ++i) {
    int earlier = 0;
    for (std::size_t j = 0; j < i; ++j)
      if (t[i] - t[j] <= window) ++earlier;
    fires[i] = earlier >= n - 1;
  }
  return fires;
}

// P(Poisson(mu) >= k).
double poisson_at_least(double mu, int k) {
  if (k <= 0) return 1.0;
  if (mu <= 0) return 0.0;
  return boost::math::gamma_p(static_cast<double>(k), mu);
}

// E[triggers per window] = int_0^W lambda P(Poisson(lambda min(t, T)) >= N - 1) dt,
// the part on [0, T] by composite Simpson, the rest in closed form.
double expected_triggers(double lambda, double T, double W, int n) {
  const int m = 4000;  // even
  const double h = T / m;
  double s = 0;
  for (int i = 0; i <= m; ++i) {
    const double w = (i == 0 || i == m) ? 1 : (i % 2 ? 4 : 2);
    s += w * poisson_at_least(lambda * i * h, n - 1);
  }
  return lambda * (s * h / 3 + (W - T) * poisson_at_least(lambda * T, n - 1));
}

double expected_triggers_pair(double lambda, double T, double W) {
  const double p = 1 - std::exp(-lambda * T);
  return lambda * (T - p / lambda + (W - T) * p);
}

// Runs `windows` windows through a kernel of window T, checks it against the
// brute-force reference edge by edge if asked, and returns the moments of the
// triggers per window.
Moments run_windows(int n, double lambda, double T, double W, int windows, std::uint64_t seed,
                    bool reference) {
  auto k = make(n, T);
  Rng rng(dtof::rng::hash_words({0xC01C, seed, static_cast<std::uint64_t>(n)}));
  Moments m;
  for (int w = 0; w < windows; ++w) {
    const auto t = poisson_edges(rng, lambda, W);
    k.reset();
    std::vector<bool> fired(t.size());
    for (std::size_t i = 0; i < t.size(); ++i) {
      double stamp;
      fired[i] = k.push(t[i], &stamp);
    }
    if (reference) {
      const auto ref = brute_force_fires(t, n, T);
      std::uint64_t ref_count = 0;
      for (bool f : ref) ref_count += f;
      EXPECT_EQ(k.triggers(), ref_count) << "N " << n << " window " << w;
      EXPECT_EQ(fired, ref) << "N " << n << " window " << w;
      if (k.triggers() != ref_count || fired != ref) return m;
    }
    m.add(static_cast<double>(k.triggers()));
  }
  return m;
}

constexpr double kT = 1 * ns, kW = 20 * ns;

// The mean triggers per window (of Poisson edges at lambda*T = x) against
// `expected`, the theory: within 3 standard errors of the sample mean.
::testing::AssertionResult triggers_fit(const Moments& m, double expected, int n, double x) {
  std::printf("N %d lambda*T %5.2f: triggers/window %.6f +- %.6f, theory %.6f (%+.2f se)\n", n, x,
              m.mean(), m.se(), expected, (m.mean() - expected) / m.se());
  return within_sigmas(m.mean(), expected, m.se()) << " for N " << n << " lambda*T " << x;
}

Moments pair_windows(double x, double kernel_T) {
  return run_windows(2, x / kT, kernel_T, kW, 100000, static_cast<std::uint64_t>(x * 1000), false);
}

Moments brute_force_checked_windows(int n, double x, double kernel_T) {
  const Moments m = run_windows(n, x / kT, kernel_T, kW, 40000,
                                1000 + static_cast<std::uint64_t>(x * 1000), true);
  EXPECT_EQ(m.n, 40000) << "N " << n << " lambda*T " << x;
  return m;
}

TEST(Coincidence, PoissonPairTriggersMatchClosedForm) {
  for (double x : {0.01, 0.1, 1.0, 5.0})
    EXPECT_TRUE(triggers_fit(pair_windows(x, kT), expected_triggers_pair(x / kT, kT, kW), 2, x));
}

// The integral that is the reference for N >= 3, at N = 2 where the closed form
// confirms it: the kernel matches it too.
TEST(Coincidence, PoissonPairTriggersMatchTheNumericIntegral) {
  for (double x : {0.01, 0.1, 1.0, 5.0})
    EXPECT_TRUE(triggers_fit(pair_windows(x, kT), expected_triggers(x / kT, kT, kW, 2), 2, x));
}

TEST(Coincidence, ThreeAndFourAgainstBruteForceAndIntegral) {
  for (int n : {3, 4})
    for (double x : {0.1, 1.0, 5.0})
      EXPECT_TRUE(triggers_fit(brute_force_checked_windows(n, x, kT),
                               expected_triggers(x / kT, kT, kW, n), n, x));
}

// The negative twin: a kernel whose window is 10 % too long fails the same
// checks against the theory for T, at every N (where triggers are frequent
// enough to resolve 10 %: not N >= 3 at lambda T = 0.1).
TEST(Coincidence, PoissonTriggersDetectAWrongWindow) {
  const double wrong_T = 1.1 * kT;
  for (double x : {0.1, 1.0}) {
    EXPECT_FALSE(
        triggers_fit(pair_windows(x, wrong_T), expected_triggers_pair(x / kT, kT, kW), 2, x));
    EXPECT_FALSE(
        triggers_fit(pair_windows(x, wrong_T), expected_triggers(x / kT, kT, kW, 2), 2, x));
  }
  for (int n : {3, 4})
    for (double x : {1.0, 5.0})
      EXPECT_FALSE(triggers_fit(brute_force_checked_windows(n, x, wrong_T),
                                expected_triggers(x / kT, kT, kW, n), n, x));
}

}  // namespace

// can_fire + OrTreeKernel::min_rise_spacing_s against the kernels themselves:
// inputs placed to give OR-tree rises as close as the tree allows, fed to the
// coincidence; it fires exactly when the derived condition says it can.
namespace {

// Rising edges of the OR-tree's output for inputs at the minimal rise spacing:
// one pulse of max(pulse_width, min_pulse), the next pulse min_gap after it
// ends. When the width alone is too short to pass, a second input stretches the
// pulse (the case needs min_pulse - width < width + min_gap, so that it merges);
// 1 fs more (`slack`) keeps the double sums of grid times on the passing side.
constexpr double fs = 1e-15;
double slack(const dtof::pixel::OrTreeConfig& c) {
  return c.pulse_width_s < c.min_pulse_s ? 2 * fs : 0;
}

std::vector<double> tightest_rises(const dtof::pixel::OrTreeConfig& c, int pulses) {
  dtof::pixel::OrTreeKernel k(c);
  const double step = k.min_rise_spacing_s() + slack(c);
  std::vector<dtof::pixel::Edge> out;
  for (int i = 0; i < pulses; ++i) {
    const double start = dtof::pixel::on_grid(10 * ns + i * step);
    k.push(start, out);
    if (c.pulse_width_s < c.min_pulse_s)
      k.push(dtof::pixel::on_grid(start + c.min_pulse_s - c.pulse_width_s + fs), out);
  }
  k.flush(out);
  std::vector<double> rises;
  for (const auto& e : out)
    if (e.rising) rises.push_back(e.t);
  return rises;
}

bool fires(const std::vector<double>& rises, int photons, double window) {
  CoincidenceKernel k = make(photons, window);
  double stamp = 0;
  bool any = false;
  for (double t : rises) any |= k.push(t, &stamp);
  return any;
}

}  // namespace

TEST(CoincidenceCanFire, BoundaryMatchesTheKernels) {
  struct Case {
    double width, min_pulse, min_gap;
  };
  for (const Case c :
       {Case{1 * ns, 0.2 * ns, 0.2 * ns}, Case{0.2 * ns, 0.3 * ns, 0.05 * ns}, Case{1e-12, 0, 0}}) {
    dtof::pixel::OrTreeConfig tree;
    tree.pulse_width_s = c.width;
    tree.min_pulse_s = c.min_pulse;
    tree.min_gap_s = c.min_gap;
    const double spacing = dtof::pixel::OrTreeKernel(tree).min_rise_spacing_s();
    EXPECT_NEAR(spacing, std::max(c.width, c.min_pulse) + c.min_gap, 1e-18);
    for (int n : {2, 3, 5}) {
      SCOPED_TRACE(::testing::Message() << "width " << c.width << " N " << n);
      const std::vector<double> rises = tightest_rises(tree, n);
      ASSERT_EQ(rises.size(), static_cast<std::size_t>(n)) << "each pulse must pass the tree";
      for (std::size_t i = 1; i < rises.size(); ++i)
        EXPECT_NEAR(rises[i] - rises[i - 1], spacing + slack(tree), 0.5 * fs);
      // The boundary, with 1 fs (the time grid) on either side (plus the slack).
      const double span = (n - 1) * spacing;
      CoincidenceConfig at{n, span + (n - 1) * slack(tree) + 0.5 * fs, Timestamp::first},
          below{n, span - fs, Timestamp::first};
      EXPECT_TRUE(dtof::pixel::can_fire(at, spacing));
      EXPECT_TRUE(fires(rises, n, at.window_s));
      EXPECT_FALSE(dtof::pixel::can_fire(below, spacing));
      EXPECT_FALSE(fires(rises, n, below.window_s));
      // Two inputs any closer never give two rises (they merge, or the short
      // pulses are suppressed): the rises only get further apart.
      dtof::pixel::OrTreeKernel k(tree);
      std::vector<dtof::pixel::Edge> out;
      k.push(10 * ns, out);
      k.push(dtof::pixel::on_grid(10 * ns + std::max(c.width, c.min_pulse) + c.min_gap - fs), out);
      k.flush(out);
      int rises_close = 0;
      for (const auto& e : out) rises_close += e.rising;
      EXPECT_LE(rises_close, 1);
    }
  }
}

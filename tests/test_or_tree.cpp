// OR-tree kernel (pure C++, no SystemC): exact timing of merge, gap and
// suppression decisions, the equivalence of streaming (pin-level) and batch
// (shot-level) use, and the analytic count of output pulses for Poisson input.
// Fixed seeds; statistical tolerances are 3 standard errors of the sample mean.
#include <gtest/gtest.h>

#include "moments.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <stdexcept>
#include <vector>

#include "physics/random.hpp"
#include "pixel/or_tree.hpp"
#include "pixel/photon_source.hpp"
#include "pixel/timegrid.hpp"

namespace {

using dtof::pixel::Edge;
using dtof::pixel::grid_ceil;
using dtof::pixel::kGridS;
using dtof::pixel::kNever;
using dtof::pixel::on_grid;
using dtof::pixel::OrTreeConfig;
using dtof::pixel::OrTreeCounts;
using dtof::pixel::OrTreeKernel;
using dtof::pixel::round_half_away;
using dtof::rng::Rng;

constexpr double ns = 1e-9;

OrTreeConfig config(double pulse_width, double min_pulse, double min_gap) {
  OrTreeConfig c;
  c.pulse_width_s = pulse_width;
  c.min_pulse_s = min_pulse;
  c.min_gap_s = min_gap;
  return c;
}

// Pushes every start (sorted, on the grid), then flushes: the shot-level use.
std::vector<Edge> run_batch(OrTreeKernel& k, const std::vector<double>& starts) {
  std::vector<Edge> out;
  k.reset();
  for (double s : starts) k.push(s, out);
  k.flush(out);
  return out;
}

void expect_counts_balance(const OrTreeCounts& c) {
  EXPECT_EQ(c.inputs, c.pulses + c.merged + c.suppressed)
      << "pulses " << c.pulses << " merged " << c.merged << " suppressed " << c.suppressed;
}

bool on_the_grid(double t) { return on_grid(t) == t; }

// ------------------------------------------------------- exact timing -----

TEST(OrTree, OverlappingPulsesMergeIntoOne) {
  // pulse 1 ns, min_pulse 0.2 ns, min_gap 0.3 ns: latency 0.5 ns.
  OrTreeKernel k(config(1 * ns, 0.2 * ns, 0.3 * ns));
  const auto out = run_batch(k, {on_grid(1 * ns), on_grid(1.5 * ns)});
  ASSERT_EQ(out.size(), 2u);
  EXPECT_TRUE(out[0].rising);
  EXPECT_EQ(out[0].t, on_grid(1.5 * ns));  // 1 ns + latency
  EXPECT_FALSE(out[1].rising);
  EXPECT_EQ(out[1].t, on_grid(3.0 * ns));  // end of the second pulse (2.5 ns) + latency
  const auto& c = k.counts();
  EXPECT_EQ(c.inputs, 2u);
  EXPECT_EQ(c.pulses, 1u);
  EXPECT_EQ(c.merged, 1u);
  EXPECT_EQ(c.suppressed, 0u);
  expect_counts_balance(c);
}

TEST(OrTree, GapShorterThanMinGapMerges) {
  OrTreeKernel k(config(1 * ns, 0.2 * ns, 0.3 * ns));
  // First pulse [1, 2) ns, second starts 0.2 ns after it ends (< min_gap 0.3 ns).
  const auto out = run_batch(k, {on_grid(1 * ns), on_grid(2.2 * ns)});
  ASSERT_EQ(out.size(), 2u);
  EXPECT_EQ(out[0].t, on_grid(1.5 * ns));
  EXPECT_TRUE(out[0].rising);
  EXPECT_EQ(out[1].t, on_grid(3.7 * ns));  // merged pulse [1, 3.2) ns + 0.5 ns
  EXPECT_FALSE(out[1].rising);
  EXPECT_EQ(k.counts().pulses, 1u);
  EXPECT_EQ(k.counts().merged, 1u);
  expect_counts_balance(k.counts());
}

TEST(OrTree, GapLongerThanMinGapPasses) {
  OrTreeKernel k(config(1 * ns, 0.2 * ns, 0.3 * ns));
  const auto out = run_batch(k, {on_grid(1 * ns), on_grid(2.4 * ns)});  // gap 0.4 ns
  ASSERT_EQ(out.size(), 4u);
  EXPECT_EQ(out[0].t, on_grid(1.5 * ns));
  EXPECT_EQ(out[1].t, on_grid(2.5 * ns));
  EXPECT_EQ(out[2].t, on_grid(2.9 * ns));
  EXPECT_EQ(out[3].t, on_grid(3.9 * ns));
  for (int i = 0; i < 4; ++i) EXPECT_EQ(out[static_cast<std::size_t>(i)].rising, i % 2 == 0);
  EXPECT_EQ(k.counts().pulses, 2u);
  EXPECT_EQ(k.counts().merged, 0u);
  expect_counts_balance(k.counts());
}

TEST(OrTree, IsolatedShortPulseIsSuppressed) {
  // pulse_width 0.1 ns < min_pulse 0.2 ns.
  OrTreeKernel k(config(0.1 * ns, 0.2 * ns, 0.3 * ns));
  const auto out = run_batch(k, {on_grid(1 * ns)});
  EXPECT_TRUE(out.empty());
  EXPECT_EQ(k.counts().inputs, 1u);
  EXPECT_EQ(k.counts().pulses, 0u);
  EXPECT_EQ(k.counts().suppressed, 1u);
  EXPECT_EQ(k.counts().merged, 0u);
  expect_counts_balance(k.counts());
}

TEST(OrTree, ShortPulsesMergedAcrossAShortGapPass) {
  // Two 0.1 ns pulses 0.05 ns apart (gap < min_gap) make [1, 1.25) ns >= min_pulse.
  OrTreeKernel k(config(0.1 * ns, 0.2 * ns, 0.3 * ns));
  const auto out = run_batch(k, {on_grid(1 * ns), on_grid(1.15 * ns)});
  ASSERT_EQ(out.size(), 2u);
  EXPECT_EQ(out[0].t, on_grid(1.5 * ns));
  EXPECT_EQ(out[1].t, on_grid(1.75 * ns));
  EXPECT_EQ(k.counts().pulses, 1u);
  EXPECT_EQ(k.counts().merged, 1u);
  EXPECT_EQ(k.counts().suppressed, 0u);
}

TEST(OrTree, OutputLagsByLatencyAndKeepsTheWidth) {
  const double min_pulse = 0.2 * ns, min_gap = 0.3 * ns;
  OrTreeKernel k(config(1 * ns, min_pulse, min_gap));
  EXPECT_DOUBLE_EQ(k.config().latency_s(), min_pulse + min_gap);
  const double s = on_grid(7.123456 * ns);
  const auto out = run_batch(k, {s});
  ASSERT_EQ(out.size(), 2u);
  EXPECT_EQ(out[0].t, on_grid(s + 0.5 * ns));
  EXPECT_EQ(out[1].t, on_grid(s + 1.5 * ns));
  EXPECT_NEAR(out[1].t - out[0].t, 1 * ns, kGridS);
}

TEST(OrTree, SkewPerInput) {
  OrTreeConfig c = config(1 * ns, 0, 0);
  c.skew_s = {0, 2e-12, 5e-12};
  OrTreeKernel k(c);
  EXPECT_EQ(k.config().skew(0), 0.0);
  // The kernel resolves its configuration to the 1 fs grid.
  EXPECT_EQ(k.config().skew(1), on_grid(2e-12));
  EXPECT_EQ(k.config().skew(2), on_grid(5e-12));
  EXPECT_EQ(k.config().skew(3), 0.0);  // missing inputs have none
  EXPECT_EQ(k.config().skew(100), 0.0);
  c.skew_s = {0, -1e-12};
  EXPECT_THROW(OrTreeKernel{c}, std::invalid_argument);
  EXPECT_THROW(OrTreeKernel(config(0, 0, 0)), std::invalid_argument);
  EXPECT_THROW(OrTreeKernel(config(1 * ns, -1, 0)), std::invalid_argument);
  EXPECT_THROW(OrTreeKernel(config(1 * ns, 0, -1)), std::invalid_argument);
}

TEST(OrTree, ArrivalAddsTheInputsSkewOnTheGrid) {
  OrTreeConfig c = config(1 * ns, 0, 0);
  c.skew_s = {0, 2.0000004e-12};
  const OrTreeKernel k(c);
  const double t = on_grid(7.123456 * ns);
  EXPECT_EQ(k.arrival(0, t), t);
  EXPECT_EQ(k.arrival(1, t), on_grid(t + 2e-12));  // the skew itself is on the grid
  EXPECT_GT(k.arrival(1, t), t);
  EXPECT_EQ(k.arrival(7, t), t);  // missing inputs have no skew
}

TEST(OrTree, DeadlineAndAdvance) {
  OrTreeKernel k(config(1 * ns, 0.2 * ns, 0.3 * ns));
  std::vector<Edge> out;
  EXPECT_EQ(k.deadline(), kNever);
  const double s = on_grid(1 * ns);
  k.push(s, out);
  ASSERT_EQ(out.size(), 1u);  // the rise is certain at once (pulse >= min_pulse)
  EXPECT_DOUBLE_EQ(k.deadline(), s + 1.3 * ns);
  k.advance(s + 1.2 * ns, out);  // before the deadline: nothing
  EXPECT_EQ(out.size(), 1u);
  k.advance(k.deadline(), out);  // at the deadline: closed
  ASSERT_EQ(out.size(), 2u);
  EXPECT_FALSE(out[1].rising);
  EXPECT_EQ(k.deadline(), kNever);
  EXPECT_EQ(k.counts().pulses, 1u);
}

// -------------------------------------------- random sequences, helpers -----

struct RandomCase {
  OrTreeConfig cfg;
  std::vector<double> starts;  // skewed, on the grid, sorted
  double window;
};

// Mixed configurations, including pulses shorter than min_pulse (suppression),
// skews and bursts that make long merged pulses.
RandomCase random_case(std::uint64_t trial) {
  Rng rng(dtof::rng::hash_words({0x0A7EE, trial}));
  RandomCase rc;
  rc.cfg.pulse_width_s = on_grid((0.05 + 2.0 * rng.uniform()) * ns);
  const int kind = static_cast<int>(trial % 4);
  rc.cfg.min_pulse_s = kind == 0 ? 0.0 : on_grid(2.0 * rng.uniform() * ns);
  rc.cfg.min_gap_s = kind == 1 ? 0.0 : on_grid(1.0 * rng.uniform() * ns);
  const int inputs = 1 + static_cast<int>(rng.next() % 8);
  for (int i = 0; i < inputs; ++i)
    rc.cfg.skew_s.push_back(trial % 3 ? on_grid(0.2 * ns * rng.uniform()) : 0.0);
  rc.window = 100 * ns;
  const double rate = (0.01 + 3.0 * rng.uniform()) / rc.cfg.pulse_width_s / inputs;
  for (int i = 0; i < inputs; ++i)
    for (double t = rng.exponential() / rate; t < rc.window; t += rng.exponential() / rate)
      rc.starts.push_back(on_grid(on_grid(t) + rc.cfg.skew(i)));
  std::sort(rc.starts.begin(), rc.starts.end());
  return rc;
}

// The product's grid_ceil (where the pin-level wrapper wakes up for a
// deadline) against its definition: a grid instant, at or after t, and the grid
// instant before it is before t. On, just off (1 ulp) and between grid instants.
TEST(OrTree, GridCeilIsTheFirstGridInstantAtOrAfter) {
  for (std::int64_t i = 1; i < 100000000; i += 7919) {
    const double g = on_grid(static_cast<double>(i) * kGridS);
    ASSERT_EQ(grid_ceil(g), g) << i;
    for (double t : {std::nextafter(g, 0.0), std::nextafter(g, 1.0), g + 0.3 * kGridS,
                     g + 0.5 * kGridS, g + 0.7 * kGridS}) {
      const double c = grid_ceil(t);
      const double k = std::round(c / kGridS);
      ASSERT_EQ(c, k * kGridS) << "not a grid instant: i " << i << " t " << t;
      ASSERT_GE(c, t) << i;
      ASSERT_LT((k - 1) * kGridS, t) << i;
    }
  }
}

// Streaming use: before each input, wake at every deadline that falls before
// it; then, at the end of the window, wake at the deadlines before the window
// end and flush. `wake` maps a deadline to the wake-up time. Records for each
// call the earliest emitted edge minus the call's time (causality margin).
template <class Wake>
std::vector<Edge> run_streaming(OrTreeKernel& k, const std::vector<double>& starts, double window,
                                Wake wake, double* worst_margin) {
  std::vector<Edge> out, step;
  k.reset();
  auto note = [&](double now) {
    for (const Edge& e : step) *worst_margin = std::min(*worst_margin, e.t - now);
    out.insert(out.end(), step.begin(), step.end());
    step.clear();
  };
  for (double s : starts) {
    while (k.deadline() != kNever && wake(k.deadline()) < s) {
      const double now = wake(k.deadline());
      k.advance(now, step);
      note(now);
    }
    k.push(s, step);
    note(s);
  }
  while (k.deadline() != kNever && wake(k.deadline()) < window) {
    const double now = wake(k.deadline());
    k.advance(now, step);
    note(now);
  }
  k.flush(step);
  out.insert(out.end(), step.begin(), step.end());
  return out;
}

bool same_edges(const std::vector<Edge>& a, const std::vector<Edge>& b) {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i)
    if (a[i].t != b[i].t || a[i].rising != b[i].rising) return false;
  return true;
}

// --------------------------------------------------------- random tests -----

TEST(OrTree, RandomSequencesWellFormed) {
  for (std::uint64_t trial = 0; trial < 2000; ++trial) {
    const RandomCase rc = random_case(trial);
    OrTreeKernel k(rc.cfg);
    const auto out = run_batch(k, rc.starts);
    const auto& c = k.counts();
    ASSERT_EQ(c.inputs, rc.starts.size());
    ASSERT_EQ(c.inputs, c.pulses + c.merged + c.suppressed) << "trial " << trial;
    ASSERT_EQ(out.size(), 2 * c.pulses) << "trial " << trial;
    for (std::size_t i = 0; i < out.size(); ++i) {
      ASSERT_TRUE(on_the_grid(out[i].t)) << "trial " << trial << " edge " << i << " t " << out[i].t;
      ASSERT_EQ(out[i].rising, i % 2 == 0) << "trial " << trial;
      if (i % 2 == 1) {  // every output pulse passes: at least min_pulse wide
        ASSERT_GE(out[i].t - out[i - 1].t, rc.cfg.min_pulse_s - kGridS) << "trial " << trial;
      }
      if (i % 2 == 0 && i > 0) {  // every output gap passes: at least min_gap
        ASSERT_GE(out[i].t - out[i - 1].t, rc.cfg.min_gap_s - kGridS) << "trial " << trial;
      }
      if (i > 0) {
        ASSERT_GE(out[i].t, out[i - 1].t);
      }
    }
    if (!rc.starts.empty() && !out.empty()) {  // nothing comes out before the latency
      ASSERT_GE(out.front().t, rc.starts.front() + rc.cfg.latency_s() - kGridS);
    }
  }
}

TEST(OrTree, StreamingEqualsBatch) {
  std::uint64_t suppressed = 0, merged = 0, pulses = 0;
  double worst_exact = kNever, worst_grid = kNever;
  for (std::uint64_t trial = 0; trial < 2000; ++trial) {
    const RandomCase rc = random_case(trial);
    OrTreeKernel batch(rc.cfg), exact(rc.cfg), grid(rc.cfg);
    const auto ref = run_batch(batch, rc.starts);
    // Wake at the deadline itself, and at the grid instant a SystemC wrapper gets.
    const auto a = run_streaming(
        exact, rc.starts, rc.window, [](double d) { return d; }, &worst_exact);
    const auto b = run_streaming(grid, rc.starts, rc.window, grid_ceil, &worst_grid);
    for (const OrTreeKernel* k : {&exact, &grid}) {
      ASSERT_EQ(k->counts().inputs, batch.counts().inputs) << "trial " << trial;
      ASSERT_EQ(k->counts().pulses, batch.counts().pulses) << "trial " << trial;
      ASSERT_EQ(k->counts().merged, batch.counts().merged) << "trial " << trial;
      ASSERT_EQ(k->counts().suppressed, batch.counts().suppressed) << "trial " << trial;
    }
    ASSERT_TRUE(same_edges(ref, a)) << "trial " << trial;
    ASSERT_TRUE(same_edges(ref, b)) << "trial " << trial;
    suppressed += batch.counts().suppressed;
    merged += batch.counts().merged;
    pulses += batch.counts().pulses;
  }
  // The random cases exercise every decision.
  EXPECT_GT(suppressed, 0u);
  EXPECT_GT(merged, 0u);
  EXPECT_GT(pulses, 0u);
  std::printf(
      "streaming: worst (edge time - call time) %.3g fs (exact wake), %.3g fs (grid wake)\n",
      worst_exact / kGridS, worst_grid / kGridS);
}

// Edges emitted by a streaming call are never in the past of that call, when
// the call is made at the first grid instant at or after the deadline (as a
// SystemC wrapper must make it). A negative margin would make the pin-level
// wrapper schedule an edge before sc_time_stamp().
TEST(OrTree, StreamingEdgesAreNotInThePast) {
  int past = 0, past_zero_min_pulse = 0, trials_zero_min_pulse = 0;
  double worst = kNever;
  for (std::uint64_t trial = 0; trial < 2000; ++trial) {
    const RandomCase rc = random_case(trial);
    OrTreeKernel k(rc.cfg);
    double w = kNever;
    run_streaming(k, rc.starts, rc.window, grid_ceil, &w);
    const bool zero = rc.cfg.min_pulse_s == 0;
    trials_zero_min_pulse += zero;
    if (w < 0) {
      if (past == 0)
        std::printf(
            "first trial with a past edge: %llu (pulse %.6g s, min_pulse %.6g s, min_gap %.6g s), "
            "by %.3g fs\n",
            static_cast<unsigned long long>(trial), rc.cfg.pulse_width_s, rc.cfg.min_pulse_s,
            rc.cfg.min_gap_s, -w / kGridS);
      ++past;
      past_zero_min_pulse += zero;
    }
    worst = std::min(worst, w);
  }
  EXPECT_EQ(past, 0) << "trials with an edge emitted before the wake-up: " << past << " of 2000 ("
                     << past_zero_min_pulse << " of the " << trials_zero_min_pulse
                     << " with min_pulse = 0); worst by " << -worst / kGridS << " fs";
}

// Deterministic instance of the above: min_pulse = min_gap = 0 (the default),
// a pulse whose end s + pulse_width is not on the grid and rounds down. The
// kernel can only close the pulse once now >= end (deadline()), the first grid
// instant at or after it is on_grid(end) + 1 fs, yet the falling edge it then
// emits is on_grid(end): 1 fs in the past of the call that emits it.
TEST(OrTree, FallingEdgeIsNotBeforeTheDeadlineWakeUp) {
  OrTreeKernel k(config(on_grid(1.234e-9), 0, 0));
  int found = 0;
  for (std::int64_t i = 1; i < 100000 && found < 1; ++i) {
    const double s = on_grid(static_cast<double>(i) * 7919 * kGridS);
    if (!(on_grid(s + k.config().pulse_width_s) < s + k.config().pulse_width_s)) continue;
    ++found;
    std::vector<Edge> out;
    k.reset();
    k.push(s, out);
    const double wake = grid_ceil(k.deadline());
    out.clear();
    k.advance(wake, out);
    ASSERT_EQ(out.size(), 1u);
    EXPECT_GE(out[0].t, wake) << "s = " << s << ": falling edge at " << out[0].t
                              << ", emitted at the wake-up " << wake << " ("
                              << (out[0].t - wake) / kGridS << " fs)";
  }
  ASSERT_EQ(found, 1);
}

// ------------------------------------------------------ analytic: Poisson ---

// Poisson arrivals of rate lambda in [0, W), kernel reset per window; nothing
// is suppressed (min_pulse <= pulse_width). An arrival x starts a new pulse iff
// no other arrival lies in [x - m(x), x), m(x) = min(x, d), d = pulse_width +
// min_gap: E[P] = int lambda e^{-lambda m(x)} dx = (1 - q) + lambda (W - d) q,
// q = e^{-lambda d}. The standard errors come from the theoretical variances
// (Mecke's formula; valid for W >= 2 d), not from the sample: at
// lambda*pw = 10 a window almost never holds a second pulse, so the sample
// spread is zero there. With N the arrivals of the window:
//   E[P (P - 1)] = 2 lambda^2 q int_0^{W-d} e^{-lambda m(x)} (W - d - x) dx
//   Cov(N, P)    = E[P] - lambda^2 int_0^W m(x) e^{-lambda m(x)} dx
//   Var(lost)    = Var(N - P) = lambda W + Var(P) - 2 Cov(N, P).
struct PoissonTheory {
  double pulses, lost, var_pulses, var_lost;
};

PoissonTheory poisson_theory(double lambda, double d, double W) {
  const double q = std::exp(-lambda * d), L = W - d;
  const double x_exp =
      (1 - q * (1 + lambda * d)) / (lambda * lambda);  // int_0^d x e^{-lambda x} dx
  PoissonTheory t;
  t.pulses = (1 - q) + lambda * L * q;
  t.lost = lambda * W - t.pulses;
  const double pairs =
      2 * lambda * lambda * q * (L * (1 - q) / lambda - x_exp + q * (W - 2 * d) * (W - 2 * d) / 2);
  t.var_pulses = pairs + t.pulses - t.pulses * t.pulses;
  const double cov = t.pulses - lambda * lambda * (x_exp + L * d * q);
  t.var_lost = lambda * W + t.var_pulses - 2 * cov;
  return t;
}

struct PoissonCheck {
  ::testing::AssertionResult pulses, lost;
};

// Pulses and lost counts per window of a kernel with min_gap = kernel_gap_over_pw
// pulse widths, against the theory for gap_over_pw: within 3 standard errors of
// the sample mean (20 such checks in this file) when the two agree.
PoissonCheck poisson_counts_fit(double lambda_pw, double gap_over_pw, double kernel_gap_over_pw) {
  const double pw = 1 * ns, window = 20 * ns;
  const double min_gap = on_grid(gap_over_pw * pw), d = pw + min_gap;
  const double lambda = lambda_pw / pw;
  const int windows = 20000;
  EXPECT_GE(window, 2 * d);
  OrTreeKernel k(config(pw, 0.5 * pw, on_grid(kernel_gap_over_pw * pw)));
  Rng rng(dtof::rng::hash_words({0x5EED, static_cast<std::uint64_t>(lambda_pw * 1000),
                                 static_cast<std::uint64_t>(gap_over_pw * 1000)}));
  Moments pulses, lost;
  double sum_inputs = 0, sum_pulses = 0;
  std::vector<double> starts;
  std::vector<Edge> out;
  for (int w = 0; w < windows; ++w) {
    starts.clear();
    for (double t = rng.exponential() / lambda; t < window; t += rng.exponential() / lambda) {
      const double s = on_grid(t);
      if (s < window) starts.push_back(s);
    }
    // Exponential gaps are sorted already; on_grid is monotone.
    out.clear();
    k.reset();
    for (double s : starts) k.push(s, out);
    k.flush(out);
    const auto& c = k.counts();
    if (c.suppressed != 0 || c.inputs != starts.size()) {  // preconditions of the theory
      ADD_FAILURE() << "window " << w << ": " << c.suppressed << " suppressed, " << c.inputs
                    << " inputs of " << starts.size();
      break;
    }
    pulses.add(static_cast<double>(c.pulses));
    lost.add(static_cast<double>(c.merged + c.suppressed));
    sum_inputs += static_cast<double>(c.inputs);
    sum_pulses += static_cast<double>(c.pulses);
  }
  const PoissonTheory th = poisson_theory(lambda, d, window);
  const double se_pulses = std::sqrt(th.var_pulses / windows),
               se_lost = std::sqrt(th.var_lost / windows);
  std::printf(
      "lambda*pw %5.2f min_gap/pw %.1f (kernel %.1f): pulses/window %.5f +- %.5f (sample se %.5f; "
      "theory %.5f), "
      "lost %.5f +- %.5f (sample se %.5f; theory %.5f), lost fraction %.5f (theory %.5f)\n",
      lambda_pw, gap_over_pw, kernel_gap_over_pw, pulses.mean(), se_pulses, pulses.se(), th.pulses,
      lost.mean(), se_lost, lost.se(), th.lost, 1 - sum_pulses / sum_inputs,
      1 - th.pulses / (lambda * window));
  return {within_sigmas(pulses.mean(), th.pulses, se_pulses)
              << " pulses at lambda*pw " << lambda_pw,
          within_sigmas(lost.mean(), th.lost, se_lost) << " lost at lambda*pw " << lambda_pw};
}

void expect_poisson_counts(double lambda_pw, double gap_over_pw) {
  const PoissonCheck r = poisson_counts_fit(lambda_pw, gap_over_pw, gap_over_pw);
  EXPECT_TRUE(r.pulses);
  EXPECT_TRUE(r.lost);
}

TEST(OrTree, PoissonPulsesAndLostCountsNoGap) {
  for (double x : {0.01, 0.1, 1.0, 3.0, 10.0}) expect_poisson_counts(x, 0.0);
}

TEST(OrTree, PoissonPulsesAndLostCountsHalfWidthGap) {
  for (double x : {0.01, 0.1, 1.0, 3.0, 10.0}) expect_poisson_counts(x, 0.5);
}

// The negative twin: a tree without the minimum gap fails the same check against
// the theory with a half-width gap, both for the pulses and the lost counts.
// Not at lambda*pw 10: one pulse in nearly every window either way, and the
// lost counts' spread (~14 per window) hides the 0.008 pulses of difference.
TEST(OrTree, PoissonCountsDetectAWrongMinimumGap) {
  for (double x : {0.1, 1.0, 3.0}) {
    const PoissonCheck r = poisson_counts_fit(x, 0.5, 0.0);
    EXPECT_FALSE(r.pulses);
    EXPECT_FALSE(r.lost);
  }
}

}  // namespace

// on_grid's fast path (a multiplication) must give the very double of the
// division it replaces, also at and next to the ties (k + 0.5) fs, where the
// two may round differently and the division decides.
TEST(TimeGrid, OnGridEqualsTheDivisionAtAndNearTies) {
  auto reference = [](double t) {
    return std::isfinite(t) ? round_half_away(t / kGridS) * kGridS : t;
  };
  auto bits = [](double d) {
    std::uint64_t u;
    std::memcpy(&u, &d, sizeof u);
    return u;
  };
  auto same = [&](double a, double b) { return bits(a) == bits(b); };  // -0.0 too
  Rng rng(11);
  int checked = 0;
  for (int i = 0; i < 200000; ++i) {
    const double t = std::pow(10.0, -20.0 + 23.0 * rng.uniform());  // 1e-20 .. 1e3 s
    const double k = std::floor(t / kGridS);
    for (double x : {t, (k + 0.5) * kGridS, k * kGridS}) {
      for (double y : {x, std::nextafter(x, 0.0), std::nextafter(x, 1.0)}) {
        ASSERT_TRUE(same(on_grid(y), reference(y))) << y;
        ASSERT_TRUE(same(on_grid(-y), reference(-y))) << -y;
        checked += 2;
      }
    }
  }
  for (double x : {0.0, -0.0, 0.5e-15, 1.5e-15, 2.5e-15, 1e300, -1e300, 5e-324, kNever})
    EXPECT_TRUE(same(on_grid(x), reference(x))) << x;
  EXPECT_EQ(checked, 200000 * 18);
}

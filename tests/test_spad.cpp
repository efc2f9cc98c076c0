// SPAD kernel: exact dead-time behaviour and the stationary state at the window
// start, against the analytic forward-recurrence distribution.
#include <gtest/gtest.h>

#include <algorithm>
#include <boost/math/distributions/chi_squared.hpp>
#include <cmath>
#include <utility>
#include <vector>

#include "pixel/spad.hpp"
#include "pixel/timegrid.hpp"

namespace {

using dtof::pixel::FirstDetectionDistribution;
using dtof::pixel::PhotonSourceConfig;
using dtof::pixel::PhotonStream;
using dtof::pixel::Quenching;
using dtof::pixel::SpadConfig;
using dtof::pixel::SpadKernel;
using dtof::pixel::StartState;

const dtof::phys::Envelope kNoEcho{dtof::phys::EnvelopeParams{}};

// The grid's rounding and step down are std::round and std::nextafter, to the
// bit (sign of zero included), on halves, near-halves, huge and tiny values.
TEST(TimeGrid, FastRoundingAndStepDownAreTheLibraryOnes) {
  std::vector<double> xs{0.0,
                         -0.0,
                         0.5,
                         -0.5,
                         1.5,
                         2.5,
                         -2.5,
                         0x1p52,
                         -0x1p52 - 1,
                         0x1p53 + 2,
                         1e300,
                         -1e-300,
                         5e-324,
                         std::nextafter(0.5, 0.0),
                         4503599627370495.5};
  dtof::rng::Rng rng(9);
  for (int i = 0; i < 10000; ++i)
    xs.push_back((rng.uniform() - 0.5) * std::ldexp(1.0, static_cast<int>(rng.next() % 120) - 40));
  for (double x : xs) {
    const double a = dtof::pixel::round_half_away(x), b = std::round(x);
    EXPECT_TRUE(a == b && std::signbit(a) == std::signbit(b)) << x;
    if (x > 0) {
      EXPECT_EQ(dtof::pixel::below(x), std::nextafter(x, -1.0)) << x;
    }
  }
}

TEST(Spad, ActiveIgnoresEventsWhileDead) {
  SpadKernel spad(SpadConfig{10e-9, Quenching::active, 0, 0});
  spad.start_window({});
  EXPECT_TRUE(spad.push(1e-9));
  EXPECT_FALSE(spad.push(5e-9));  // dead until 11 ns; does not extend
  EXPECT_TRUE(spad.push(11.5e-9));
}

TEST(Spad, PassiveEventsWhileDeadExtendTheDeadTime) {
  SpadKernel spad(SpadConfig{10e-9, Quenching::passive, 0, 0});
  spad.start_window({});
  EXPECT_TRUE(spad.push(1e-9));
  EXPECT_FALSE(spad.push(5e-9));     // now dead until 15 ns
  EXPECT_FALSE(spad.push(11.5e-9));  // would have fired with active quenching
  EXPECT_TRUE(spad.push(22e-9));
}

// The output line (PinSpad and the drawn waveforms): high from a detection to
// the recharge each step reports; an event that changes nothing reports none.
TEST(Spad, StepGivesTheRechargeOfTheOutputLine) {
  using dtof::pixel::kNever;
  SpadKernel active(SpadConfig{10e-9, Quenching::active, 0, 0});
  active.start_window({});
  auto s = active.step(1e-9);
  EXPECT_TRUE(s.fired);
  EXPECT_EQ(s.recharge, 1e-9 + 10e-9);
  s = active.step(5e-9);  // dead: nothing changes
  EXPECT_FALSE(s.fired);
  EXPECT_EQ(s.recharge, kNever);
  SpadKernel passive(SpadConfig{10e-9, Quenching::passive, 0, 0});
  passive.start_window({});
  EXPECT_TRUE(passive.step(1e-9).fired);
  s = passive.step(5e-9);  // dead, but the recharge moves
  EXPECT_FALSE(s.fired);
  EXPECT_EQ(s.recharge, 5e-9 + 10e-9);
  SpadKernel no_dead_time(SpadConfig{0, Quenching::passive, 0, 0});
  no_dead_time.start_window({});
  s = no_dead_time.step(3e-9);  // falls at once
  EXPECT_TRUE(s.fired);
  EXPECT_EQ(s.recharge, 3e-9);
}

// The dead stretches of a window tile the line's high time once each: a
// detection's, an extension's (passive: from the old recharge), and the state
// at the window start.
TEST(Spad, DeadStretchesCoverTheDeadTimeOnce) {
  using Stretches = std::vector<std::pair<double, double>>;
  const double tau = 10e-9;
  const std::vector<double> events{1e-9, 5e-9, 12e-9, 30e-9};
  const auto stretches = [&](Quenching q, double* first) {
    SpadKernel spad(SpadConfig{tau, q, 0, 0});
    spad.start_window({});
    Stretches out;
    *first = dtof::pixel::for_each_dead_time(spad, events, 1.0,
                                             [&](double a, double b) { out.emplace_back(a, b); });
    return out;
  };
  double first = 0;
  EXPECT_EQ(stretches(Quenching::active, &first),
            (Stretches{{1e-9, 1e-9 + tau}, {12e-9, 12e-9 + tau}, {30e-9, 30e-9 + tau}}));
  EXPECT_EQ(first, 1e-9);
  EXPECT_EQ(stretches(Quenching::passive, &first), (Stretches{{1e-9, 1e-9 + tau},
                                                              {1e-9 + tau, 5e-9 + tau},
                                                              {5e-9 + tau, 12e-9 + tau},
                                                              {30e-9, 30e-9 + tau}}));
  // Dead at the window start (the stationary state of a busy SPAD): from 0.
  SpadKernel busy(SpadConfig{tau, Quenching::active, 0, 1e12});
  busy.start_window({});
  ASSERT_GT(busy.dead_until(), 0);
  Stretches out;
  first = dtof::pixel::for_each_dead_time(busy, std::vector<double>{}, 1.0,
                                          [&](double a, double b) { out.emplace_back(a, b); });
  EXPECT_EQ(out, (Stretches{{0.0, busy.dead_until()}}));
  EXPECT_EQ(first, dtof::pixel::kNever);
}

TEST(Spad, ShotLevelEqualsPushingEveryEvent) {
  for (Quenching q : {Quenching::active, Quenching::passive}) {
    const double tau = 15e-9, rate = 2e8, window = 200e-9;
    PhotonSourceConfig src;
    src.background_rate_hz = rate;
    for (std::uint64_t shot = 0; shot < 200; ++shot) {
      dtof::rng::StreamKey key{7, 0, 0, shot};
      PhotonStream photons(kNoEcho, src);
      photons.reset(key);
      SpadKernel a(SpadConfig{tau, q, 1e7, rate + 1e7}), b(a.config());
      a.start_window(key);
      b.start_window(key);
      std::vector<double> shot_level, pin_level;
      a.run_window(photons, window, shot_level);
      // Pin level: every photon and dark count in time order.
      std::vector<double> events = photons.all_before(window);
      for (double t = b.next_dark_after(0, window); t != dtof::pixel::kNever;
           t = b.next_dark_after(t, window))
        events.push_back(t);
      std::sort(events.begin(), events.end());
      for (double t : events)
        if (b.push(t)) pin_level.push_back(t);
      ASSERT_EQ(shot_level, pin_level) << "shot " << shot;
    }
  }
}

// next_dark_after keeps its last answer for later queries before it: asked
// forwards, backwards and with another limit, it answers as a kernel asked
// only that once.
TEST(Spad, DarkCountsDoNotDependOnTheQueriesBefore) {
  const SpadConfig c{15e-9, Quenching::active, 3e7, 3e7};
  const dtof::rng::StreamKey key{3, 0, 2, 11};
  SpadKernel asked(c);
  asked.start_window(key);
  auto once = [&](double t, double limit) {
    SpadKernel k(c);
    k.start_window(key);
    return k.next_dark_after(t, limit);
  };
  dtof::rng::Rng rng(5);
  int finite = 0;
  for (int i = 0; i < 400; ++i) {
    const double t = i % 7 == 0 ? 0 : dtof::pixel::on_grid(rng.uniform() * 200e-9);
    const double limit = i % 5 == 0 ? 120e-9 : 200e-9;
    const double a = asked.next_dark_after(t, limit);
    ASSERT_EQ(a, once(t, limit)) << "query " << i;
    finite += a != dtof::pixel::kNever;
    const double b =
        asked.next_dark_after(a == dtof::pixel::kNever ? t : dtof::pixel::below(a), limit);
    ASSERT_EQ(b, a) << "query " << i;  // just before the answer: the answer
  }
  EXPECT_GT(finite, 100);
}

// A window run in slices (the shot level's bounded memory) gives exactly the
// detections and the work of one run, at any slice count and for both
// quenchings, with dead time 0 and at a rate of many photons per 1 fs step.
TEST(Spad, SlicedWindowEqualsOneRun) {
  struct Case {
    Quenching q;
    double tau, rate;
  };
  for (const Case c : {Case{Quenching::active, 15e-9, 2e8}, Case{Quenching::passive, 15e-9, 2e8},
                       Case{Quenching::active, 0.0, 2e8}, Case{Quenching::active, 15e-9, 1e18}}) {
    const double window = 200e-9;
    PhotonSourceConfig src;
    src.background_rate_hz = c.rate;
    std::size_t detections = 0;
    for (std::uint64_t shot = 0; shot < 50; ++shot) {
      dtof::rng::StreamKey key{9, 0, 0, shot};
      PhotonStream one(kNoEcho, src), sliced(kNoEcho, src);
      one.reset(key);
      sliced.reset(key);
      SpadKernel a(SpadConfig{c.tau, c.q, 1e7, c.rate + 1e7}), b(a.config());
      a.start_window(key);
      b.start_window(key);
      std::vector<double> whole, parts;
      a.run_window(one, window, whole);
      const int slices = 1 + static_cast<int>(shot % 37);
      for (int j = 1; j <= slices; ++j)
        b.run_until(sliced, j == slices ? window : dtof::pixel::on_grid(window * j / slices),
                    window, parts);
      ASSERT_EQ(whole, parts) << "shot " << shot << ", " << slices << " slices";
      ASSERT_EQ(a.events_examined(), b.events_examined());
      detections += whole.size();
    }
    EXPECT_GT(detections, 50u) << "the case must detect something";
  }
}

// Chi-square of the first detection after the window start against the
// forward-recurrence distribution; bins of equal expected probability. The
// SPAD under test starts its windows in `start`; only `stationary` is right.
::testing::AssertionResult forward_recurrence_fits(Quenching q, double lambda_tau,
                                                   StartState start = StartState::stationary) {
  const double tau = 15e-9, lambda = lambda_tau / tau;
  // An overflow bin beyond the window. A paralysed SPAD rarely fires: its window
  // is longer so the flat part and the delay-equation tail both get counts.
  const bool paralysed = q == Quenching::passive && lambda_tau > 3;
  const double window = tau + 5.0 / lambda + (paralysed ? 40 * tau : 0.0);
  const FirstDetectionDistribution dist(q, lambda, tau, window);
  const int bins = 40;
  std::vector<double> edges{0.0};
  // Equal-probability edges by bisection on the CDF, restricted to the window.
  const double p_in = dist.cdf(window);
  for (int i = 1; i < bins; ++i) {
    const double target = p_in * i / bins;
    double lo = 0, hi = window;
    for (int it = 0; it < 200; ++it)
      ((dist.cdf(0.5 * (lo + hi)) < target) ? lo : hi) = 0.5 * (lo + hi);
    edges.push_back(0.5 * (lo + hi));
  }
  edges.push_back(window);
  const int n = 100000;
  std::vector<double> observed(bins + 1, 0.0);
  PhotonSourceConfig src;
  src.background_rate_hz = lambda;
  PhotonStream photons(kNoEcho, src);
  SpadKernel spad(SpadConfig{tau, q, 0, lambda, start});
  std::vector<double> det;
  for (int shot = 0; shot < n; ++shot) {
    dtof::rng::StreamKey key{20201205, 0, 0, static_cast<std::uint64_t>(shot)};
    photons.reset(key);
    spad.start_window(key);
    det.clear();
    spad.run_window(photons, window, det);
    if (det.empty()) {
      observed[bins] += 1;
    } else {
      const auto it = std::upper_bound(edges.begin(), edges.end(), det.front());
      observed[static_cast<std::size_t>(it - edges.begin() - 1)] += 1;
    }
  }
  double chi2 = 0;
  for (int i = 0; i <= bins; ++i) {
    const double expected = n * (i < bins ? dist.probability(edges[i], edges[i + 1]) : 1.0 - p_in);
    EXPECT_GT(expected, 5.0);  // a precondition of the chi-square, not the verdict
    chi2 += (observed[i] - expected) * (observed[i] - expected) / expected;
  }
  const double p_value =
      boost::math::cdf(boost::math::complement(boost::math::chi_squared(bins), chi2));
  return (p_value > 1e-3 ? ::testing::AssertionSuccess() : ::testing::AssertionFailure())
         << "chi2 " << chi2 << " for " << bins << " dof, p = " << p_value;
}

TEST(Spad, ForwardRecurrenceActive) {
  for (double x : {0.1, 1.0, 10.0}) EXPECT_TRUE(forward_recurrence_fits(Quenching::active, x)) << x;
}

TEST(Spad, ForwardRecurrencePassive) {
  for (double x : {0.1, 1.0, 10.0})
    EXPECT_TRUE(forward_recurrence_fits(Quenching::passive, x)) << x;
}

// The negative twin: a SPAD recharged at every window start (a gated SPAD, the
// wrong start state for a free-running one) fails the same check. Not at
// lambda tau = 0.1: there the SPAD is dead at a random instant in 9 % of the
// windows only, below what 1e5 windows resolve (measured p = 0.01).
TEST(Spad, ForwardRecurrenceDetectsAWrongStartState) {
  for (Quenching q : {Quenching::active, Quenching::passive})
    for (double x : {1.0, 10.0})
      EXPECT_FALSE(forward_recurrence_fits(q, x, StartState::synchronous))
          << (q == Quenching::active ? "active " : "passive ") << x;
}

}  // namespace

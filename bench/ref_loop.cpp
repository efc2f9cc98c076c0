// Reference (a): a bare single-threaded C++ loop with the shot-level semantics of
// dtofsim for the Fig. 15 pixel (stimuli/tontini2020_fig15.toml). Used only to
// compare speed against; no dtofsim code, no SystemC.
//
//   ref_loop SHOTS BACKGROUND_HZ SEED [SIGNAL_PER_PULSE TOF_S] > histogram.csv
//
// BACKGROUND_HZ: avalanche-capable background per pixel (background.rate);
// SIGNAL_PER_PULSE, TOF_S: signal_detections_per_pulse and tof_s of
// `dtofsim budget --json` (defaults: the Fig. 15 scene). Writes "code,count" to
// stdout and "detected_fraction ..." to stderr.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <random>

#include "ref_common.hpp"

int main(int argc, char** argv) {
  using namespace ref;
  if (argc < 4) {
    std::fprintf(stderr, "usage: %s SHOTS BACKGROUND_HZ SEED [SIGNAL_PER_PULSE TOF_S]\n", argv[0]);
    return 2;
  }
  const long long shots = std::atoll(argv[1]);
  const double background_hz = std::atof(argv[2]);
  const std::uint64_t seed = std::strtoull(argv[3], nullptr, 10);
  const double signal = argc > 4 ? std::atof(argv[4]) : kSignalPerPulse;
  const double tof = argc > 5 ? std::atof(argv[5]) : kTofS;

  const double lambda = background_hz / kSpads + kDcrHz;  // per SPAD, outside the echo
  const double n_echo = signal / kSpads;                  // echo detections per SPAD per pulse
  const double p_dead = lambda * kDeadS / (1 + lambda * kDeadS);
  Xoshiro rng(seed);
  std::poisson_distribution<int> echo_count(n_echo);
  std::normal_distribution<double> laser(tof, kLaserSigmaS), jitter(0.0, kJitterSigmaS);
  const double inf = std::numeric_limits<double>::infinity();

  long long histogram[kCodes] = {}, stopped = 0, detections = 0, triggers = 0;
  double echo[64], det[kSpads * 64];
  for (long long shot = 0; shot < shots; ++shot) {
    int nd = 0;
    for (int s = 0; s < kSpads; ++s) {
      // Echo photons of this SPAD, sorted (a handful).
      int ne = 0;
      for (int k = echo_count(rng); k > 0 && ne < 64; --k) {
        const double t = laser(rng);
        if (t > 0 && t < kWindowS) echo[ne++] = t;
      }
      std::sort(echo, echo + ne);
      // Stationary start state, then detections: background and dark counts are
      // Poisson, so the first one after a recharge is the recharge plus Exp(lambda).
      double dead = rng.uniform() <= p_dead ? kDeadS * (1 - rng.uniform()) : 0;
      int e = 0;
      for (;;) {
        const double bg = lambda > 0 ? dead + rng.exponential() / lambda : inf;
        while (e < ne && echo[e] < dead) ++e;
        const double t = std::min(bg, e < ne ? echo[e] : inf);
        if (!(t < kWindowS)) break;
        det[nd++] = t;
        dead = t + kDeadS;
      }
    }
    detections += nd;
    std::sort(det, det + nd);
    // OR-tree (1 ns pulses, merged unless min_gap apart; rises pass min_pulse at
    // once since pulse >= min_pulse), coincidence N = 2 on its rising edges, TDC
    // stopped by the first trigger (time stamp: the first edge of the pair).
    double end = -inf, prev_rise = -inf, stop = inf;
    for (int i = 0; i < nd; ++i) {
      const double s = det[i];
      if (s < end + kMinGapS) {
        end = std::max(end, s + kPulseS);
        continue;
      }
      end = s + kPulseS;
      const double rise = s + kLatencyS;
      if (rise - prev_rise <= kCoincWindowS) {
        ++triggers;
        if (stop == inf) stop = prev_rise;
      }
      prev_rise = rise;
    }
    if (stop == inf) continue;
    ++stopped;
    const int code = tdc_code((stop + jitter(rng)) / kLsbS);
    if (code >= 0 && code < kCodes) ++histogram[code];
  }
  report(shots, stopped, detections, triggers, histogram);
  return 0;
}

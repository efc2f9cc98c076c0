// The SPADs of a scene's pixel alone (`dtofsim spads`, docs/validation.md items
// 4 and 5): how much of the time they are active against time in the
// observation window, and when each first detects, for the scene's
// pixel.start_state, beside the reference of a SPAD that runs freely from
// shot to shot. The same kernels and streams as `run`: shot k's SPAD j sees
// the photons and dark counts it sees in a run, through the pin level's
// event-by-event path (SpadKernel::step).
#pragma once

#include <cstdint>
#include <vector>

#include "pixel_tb.hpp"
#include "scene/scene.hpp"

namespace dtof::tb {

struct SpadStudy {
  // Bin k is [k, k + 1) bin_s from the window start: the TDC's LSB, or the
  // window / 4096 for a TDC of more codes.
  double bin_s = 0;
  std::uint64_t windows = 0;  // SPAD windows: shots x SPADs
  // Per bin: the mean fraction of the bin the SPADs are active (not dead).
  std::vector<Estimate> active;
  // Per bin: the fraction of SPAD windows whose first detection falls in it.
  std::vector<Estimate> first_detection;
  // The same for one SPAD that runs freely (no restart, no echo: background
  // and dark counts only), observed from each repetition period's start:
  // `reference_windows` of them, at most 1 s of simulated time and 1e8 events.
  std::vector<Estimate> free_running;
  std::uint64_t reference_windows = 0;
  // The exact stationary first-detection probability per bin (no echo): what
  // pixel.start_state = stationary draws from (FirstDetectionDistribution).
  // With afterpulsing or recharge there is no such law: it is that of the plain
  // dead time, and `analytic` is false (the free-running SPAD is the reference).
  std::vector<double> stationary;
  bool analytic = true;
  double outside_echo_rate_hz = 0;  // background + dark counts at one SPAD
  // 1 / (1 + rate tau) (active), exp(-rate tau) (passive), the exact law with
  // recharge (SpadKernel::stationary_dead_probability; afterpulsing aside).
  double steady_active = 0;
  // The active fraction over the last tenth of the window (at least one bin),
  // per SPAD window: where a synchronous start has settled.
  Estimate tail_active;
  std::size_t tail_bins = 0;
  // Kolmogorov distances (largest gap between the cumulative fractions over
  // the bins) to `stationary`: of first_detection and of free_running.
  double distance_to_stationary = 0, reference_distance_to_stationary = 0;
  // The first detection's mean time, given one in the window.
  Estimate mean_first_s, free_running_mean_first_s;
  double runtime_s = 0;
};

// `shots` shots of every SPAD of the scene's pixel (its acquisition.seed).
// Throws BadInput (naming --shots or the scene) if the photons and dark
// counts to simulate one by one exceed a bound: 1e7 in one SPAD window (they
// are held at once), 1e8 in all (some 10 s; the reference takes as many at most).
SpadStudy study_spads(const scene::Scene& scene, std::uint64_t shots);

}  // namespace dtof::tb

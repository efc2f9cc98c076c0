// The readout of one measurement, as the run calls it: histogram -> (pile-up
// correction) -> estimators -> distances.
#pragma once

#include <cstdint>
#include <optional>
#include <vector>

#include "readout/estimators.hpp"

namespace dtof::readout {

// One measurement as the histogrammer delivers it.
struct Measurement {
  std::vector<std::uint64_t> counts;  // first-event histogram, counts per TDC code
  double lsb_s = 0;
  std::uint64_t shots = 0;              // all laser shots, with or without a stop in range
  std::vector<double> times_s;          // measured time of each histogrammed shot; may be empty
  const TimeSums* time_sums = nullptr;  // if set, used instead of times_s (the run's bounded form)
};

struct ReadoutConfig {
  EstimatorConfig estimator;
  bool pileup_correction = false;  // Coates-correct the histogram before estimating
  double calibration_offset_m = 0;
};

// One distance per estimator of expand(e), in that order; nullopt where an
// estimator has no estimate. The histogram is converted (and corrected) once.
std::vector<std::optional<double>> distances_m(const Measurement& m, Estimator e,
                                               const ReadoutConfig& config);

// The Cramer-Rao bound of a run's precision, for its average measurement: the
// echo's counts and the flat background per bin estimated from the run's
// histogram as the centroid estimates them (window of +- window_sigmas echo
// sigmas around echo_time_s, background the mean outside it), in the model of
// tof_cramer_rao_s (pile-up, DNL and the OR-tree's losses ignored).
struct PrecisionBound {
  std::optional<double> precision_m;                 // nullopt: no echo above the background
  double signal_counts = 0, background_per_bin = 0;  // per measurement
};
PrecisionBound precision_bound(const std::vector<std::uint64_t>& total, std::uint64_t measurements,
                               double lsb_s, double echo_time_s, const EstimatorConfig& config);

}  // namespace dtof::readout

#include "readout/readout.hpp"

#include "readout/assessment.hpp"
#include "readout/pileup.hpp"

namespace dtof::readout {

std::vector<std::optional<double>> distances_m(const Measurement& m, Estimator e,
                                               const ReadoutConfig& config) {
  Histogram h = to_histogram(m.counts, m.lsb_s);
  if (config.pileup_correction) h = coates_correct(h, m.shots);
  TimeSums sums;
  if (!m.time_sums) {
    sums = TimeSums(m.counts.size(), m.lsb_s);
    for (double t : m.times_s) sums.add(t);
  }
  const TimeSums& times = m.time_sums ? *m.time_sums : sums;
  std::vector<std::optional<double>> out;
  for (Estimator one : expand(e)) {
    const auto tof = estimate_tof_summed_s(one, h, times, config.estimator);
    out.push_back(tof ? std::optional(distance_m(*tof, config.calibration_offset_m))
                      : std::nullopt);
  }
  return out;
}

}  // namespace dtof::readout

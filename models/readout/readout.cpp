#include "readout/readout.hpp"

#include "readout/assessment.hpp"
#include "readout/pileup.hpp"

namespace dtof::readout {

std::vector<std::optional<double>> distances_m(const Measurement& m, Estimator e, const ReadoutConfig& config) {
  Histogram h = to_histogram(m.counts, m.lsb_s);
  if (config.pileup_correction) h = coates_correct(h, m.shots);
  std::vector<std::optional<double>> out;
  for (Estimator one : expand(e)) {
    const auto tof = estimate_tof_s(one, h, m.times_s, config.estimator);
    out.push_back(tof ? std::optional(distance_m(*tof, config.calibration_offset_m)) : std::nullopt);
  }
  return out;
}

}  // namespace dtof::readout

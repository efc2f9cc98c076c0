#include "readout/readout.hpp"

#include <algorithm>
#include <cmath>

#include "physics/constants.hpp"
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

PrecisionBound precision_bound(const std::vector<std::uint64_t>& total, std::uint64_t measurements,
                               double lsb_s, double echo_time_s, const EstimatorConfig& config) {
  PrecisionBound b;
  if (measurements == 0 || total.empty() || !(lsb_s > 0)) return b;
  const auto bins = static_cast<std::int64_t>(total.size());
  const std::int64_t w = window_half_width_bins(config, lsb_s);
  const auto centre = static_cast<std::int64_t>(std::floor(echo_time_s / lsb_s));
  const std::int64_t first = std::max<std::int64_t>(0, centre - w);
  const std::int64_t last = std::min(bins - 1, centre + w);
  double all = 0, inside = 0;
  for (std::int64_t i = 0; i < bins; ++i) {
    const auto n = static_cast<double>(total[static_cast<std::size_t>(i)]);
    all += n;
    if (i >= first && i <= last) inside += n;
  }
  const std::int64_t in_bins = last >= first ? last - first + 1 : 0;
  const auto m = static_cast<double>(measurements);
  b.background_per_bin =
      bins > in_bins ? (all - inside) / static_cast<double>(bins - in_bins) / m : 0.0;
  b.signal_counts = (inside - b.background_per_bin * m * static_cast<double>(in_bins)) / m;
  EchoModel model;
  model.signal = b.signal_counts;
  model.background_per_bin = b.background_per_bin;
  model.tof_s = echo_time_s;
  model.bins = total.size();
  model.lsb_s = lsb_s;
  model.shape = config;
  if (const auto s = tof_cramer_rao_s(model)) b.precision_m = phys::kSpeedOfLight * *s / 2;
  return b;
}

}  // namespace dtof::readout

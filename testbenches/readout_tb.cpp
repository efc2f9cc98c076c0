#include "readout_tb.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "physics/constants.hpp"

namespace dtof::tb {

ReadoutRunner::ReadoutRunner(const scene::Scene& s, double laser_sigma_s, double jitter_sigma_s,
                             double lsb_s, double delay_s, ConvergenceTarget target,
                             const ReadoutFiles& files)
    : estimator_(readout::parse_estimator(s.readout.estimator)),
      estimators_(readout::expand(estimator_)), lsb_s_(lsb_s), delay_s_(delay_s),
      target_(std::move(target)), paths_(files) {
  readout::figure_info(target_.figure);  // validates the name
  config_.estimator.laser_sigma_s = laser_sigma_s;
  config_.estimator.jitter_sigma_s = jitter_sigma_s;
  config_.estimator.window_sigmas = s.readout.window_sigmas;
  config_.pileup_correction = s.readout.pileup_correction;
  // The echo's constant delay in the histogram (the OR-tree's decisions, half an LSB
  // when the TDC rounds) is known: calibrate it out.
  config_.calibration_offset_m = s.readout.calibration_offset_m + phys::kSpeedOfLight * delay_s / 2;
  readout::validate(config_.estimator);
  assessment_.required_precision_m = s.readout.required_precision_m;
  assessment_.truth_m = s.target.distance_m;
  assessment_.blind_bin_width_m = s.readout.blind_bin_width_m;
  readout::validate(assessment_);
  for (std::size_t e = 0; e < estimators_.size(); ++e) assessors_.emplace_back(assessment_);
  const auto open = [](std::ofstream& out, const std::string& path, const std::string& header) {
    if (path.empty()) return;
    out.open(path, std::ios::binary | std::ios::trunc);
    if (!out) throw std::runtime_error("cannot write " + path);
    out << header;
  };
  std::string header = "measurement,shots";
  for (auto e : estimators_) header += fmt::format(",{}_m", readout::estimator_name(e));
  open(measurements_, paths_.measurements_csv, header + "\n");
  if (target_.rel_error > 0)
    open(convergence_, paths_.convergence_csv, "shots,runtime_s,estimator,value,stderr\n");
}

void ReadoutRunner::add(const pixel::MeasurementDone& m, std::uint64_t shots_so_far,
                        double runtime_s) {
  readout::Measurement meas{*m.counts, lsb_s_, m.shots, {}, m.times};
  const auto d = readout::distances_m(meas, estimator_, config_);
  const std::uint64_t index = assessors_.front().measurements();
  if (measurements_.is_open()) {
    std::string row = fmt::format("{},{}", index, m.shots);
    for (const auto& x : d) row += x ? fmt::format(",{:.17g}", *x) : ",";
    measurements_ << row << '\n';
  }
  for (std::size_t e = 0; e < estimators_.size(); ++e) assessors_[e].add(d[e]);
  if (!(target_.rel_error > 0)) return;
  const std::uint64_t done = index + 1;
  // The blind fraction re-reads every distance (readout::Assessor): looked at
  // after each of the first 256 measurements, then each time they have grown
  // by 1/256, which keeps the whole run's checks at O(256 M).
  const bool blind = target_.figure == "correct_fraction_blind";
  if (blind) {
    if (done < next_blind_check_) return;
    next_blind_check_ = std::max(done + 1, done + done / 256);
  }
  bool all = done >= ConvergenceTarget::kMinMeasurements;
  for (std::size_t e = 0; e < estimators_.size(); ++e) {
    const readout::Assessment a = assessors_[e].result(blind);
    const double rel = readout::relative_stderr(a, target_.figure);  // throws without a truth
    const readout::Figure& f = *readout::figure_info(target_.figure).of(a);
    if (convergence_.is_open())
      convergence_ << fmt::format("{},{:.6g},{},{:.17g},{:.17g}\n", shots_so_far, runtime_s,
                                  readout::estimator_name(estimators_[e]), f.value, f.stderr);
    all = all && rel <= target_.rel_error;
  }
  converged_ = all;
}

bool ReadoutRunner::needs_times() const {
  return std::find(estimators_.begin(), estimators_.end(), readout::Estimator::mean_timestamp) !=
         estimators_.end();
}

std::vector<EstimatorResult> ReadoutRunner::results() const {
  std::vector<EstimatorResult> out;
  for (std::size_t e = 0; e < estimators_.size(); ++e)
    out.push_back({std::string(readout::estimator_name(estimators_[e])), assessors_[e].result()});
  return out;
}

void ReadoutRunner::close() {
  const auto finish = [](std::ofstream& out, const std::string& path) {
    if (!out.is_open()) return;
    out.close();
    if (!out) throw std::runtime_error("error writing " + path);
  };
  finish(measurements_, paths_.measurements_csv);
  finish(convergence_, paths_.convergence_csv);
}

}  // namespace dtof::tb

#include "report.hpp"

#include <fmt/format.h>
#include <sys/resource.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <stdexcept>

namespace dtof::tb {

namespace {

nlohmann::json estimate(const Estimate& e) { return {{"value", e.value}, {"stderr", e.stderr}}; }

std::string pm(const Estimate& e, const char* unit) {
  return fmt::format("{:.6g} +- {:.2g} {}", e.value, e.stderr, unit);
}

}  // namespace

// Peak resident memory of this process so far (Linux reports KiB).
double peak_rss_mb() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_maxrss) / 1024.0;
}

nlohmann::json fraction(const readout::Fraction& f) {
  return {{"value", f.value}, {"stderr", f.stderr}, {"interval_68", {f.low, f.high}},
          {"count", f.count}, {"of", f.total}};
}

nlohmann::json assessment_json(const readout::Assessment& a) {
  auto fig = [](const readout::Figure& f) -> nlohmann::json {
    return {{"value", f.value}, {"stderr", f.stderr}};
  };
  nlohmann::json j = {{"measurements", a.measurements},
                      {"detected_fraction", fraction(a.detected_fraction)},
                      {"distance_m", fig(a.mean_m)},
                      {"precision_m", fig(a.precision_m)},
                      {"correct_fraction_blind", fraction(a.correct_fraction_blind)}};
  if (a.accuracy_m) j["accuracy_m"] = fig(*a.accuracy_m);
  if (a.correct_fraction_truth) j["correct_fraction"] = fraction(*a.correct_fraction_truth);
  return j;
}

nlohmann::json budget_json(const phys::Budget& b) {
  return {{"photon_energy_j", b.photon_energy_j},
          {"tof_s", b.tof_s},
          {"f_number", b.f_number},
          {"signal_energy_per_pulse_j", b.signal_energy_per_pulse_j},
          {"signal_photons_per_pulse", b.signal_photons_per_pulse},
          {"signal_detections_per_pulse", b.signal_detections_per_pulse},
          {"background_power_w", b.background_power_w},
          {"background_photon_rate_hz", b.background_photon_rate_hz},
          {"background_detection_rate_hz", b.background_detection_rate_hz},
          {"dark_count_rate_hz", b.dark_count_rate_hz}};
}

nlohmann::json summary_json(const scene::Scene& s, const RunResult& r) {
  nlohmann::json j;
  j["dtofsim_version"] = DTOFSIM_VERSION;
  j["seed"] = s.acquisition.seed;
  j["shots"] = r.shots;
  j["complete"] = !r.interrupted;  // false: stopped by SIGINT; the completed measurements only
  j["shots_planned"] = r.shots_planned;
  j["events"] = r.events;
  j["runtime_s"] = r.runtime_s;
  j["peak_rss_mb"] = peak_rss_mb();
  j["observation_window_s"] = r.window_s;
  j["detected_fraction"] = estimate(r.detected_fraction);
  j["or_tree_latency_s"] = r.or_tree_latency_s;
  j["rates_hz"] = {{"photons", estimate(r.photon_rate_hz)},
                   {"spad_detections", estimate(r.spad_detection_rate_hz)},
                   {"or_tree_pulses", estimate(r.or_tree_pulse_rate_hz)},
                   {"or_tree_lost", estimate(r.or_tree_lost_rate_hz)},
                   {"triggers", estimate(r.trigger_rate_hz)}};
  j["counts"] = {{"spad_events_examined", r.spad_events_examined},
                 {"spad_detections", r.spad_detections},
                 {"or_tree_pulses", r.or_tree_pulses},
                 {"or_tree_merged", r.or_tree_merged},
                 {"or_tree_suppressed", r.or_tree_suppressed},
                 {"triggers", r.triggers},
                 {"tdc_codes", r.tdc_codes},
                 {"tdc_overflows", r.tdc_overflows},
                 {"tdc_underflows", r.tdc_underflows},
                 {"no_stop", r.no_stop}};
  j["measurements"] = r.measurements;
  nlohmann::json readout = nlohmann::json::object();
  for (const EstimatorResult& e : r.readout) readout[e.name] = assessment_json(e.assessment);
  j["readout"] = readout;
  j["budget"] = budget_json(r.budget);
  j["scene"] = s.resolved;
  return j;
}

std::string histogram_csv(const RunResult& r) {
  // Every code up to 2^16 codes; beyond, only the codes that were hit, so a
  // 24-bit TDC does not write 16 million rows of zeros.
  const bool dense = r.histogram.size() <= (std::size_t{1} << 16);
  std::string out = "code,count\n";
  for (std::size_t i = 0; i < r.histogram.size(); ++i)
    if (dense || r.histogram[i]) out += fmt::format("{},{}\n", i, r.histogram[i]);
  return out;
}

std::string budget_text(const phys::Budget& b) {
  return fmt::format(
      "photon energy            {:.6g} J\n"
      "time of flight           {:.6g} s\n"
      "signal photons / pulse   {:.6g}  (on the SPAD-active area)\n"
      "signal detections/pulse  {:.6g}  (times PDP)\n"
      "background photons       {:.6g} /s  (pixel)\n"
      "background detections    {:.6g} /s  (pixel, before dead time)\n"
      "dark counts              {:.6g} /s  (pixel)\n",
      b.photon_energy_j, b.tof_s, b.signal_photons_per_pulse, b.signal_detections_per_pulse,
      b.background_photon_rate_hz, b.background_detection_rate_hz, b.dark_count_rate_hz);
}

std::string readout_text(const RunResult& r) {
  std::string out = fmt::format("readout over {} measurements (distance, precision, accuracy, "
                                "correct fraction with truth / blind):\n", r.measurements);
  for (const EstimatorResult& e : r.readout) {
    const readout::Assessment& a = e.assessment;
    out += fmt::format("  {:<15} {:.5g} +- {:.2g} m, {:.3g} +- {:.2g} m, {:+.3g} +- {:.2g} m, "
                       "{:.3f} / {:.3f}\n",
                       e.name, a.mean_m.value, a.mean_m.stderr, a.precision_m.value,
                       a.precision_m.stderr, a.accuracy_m ? a.accuracy_m->value : 0.0,
                       a.accuracy_m ? a.accuracy_m->stderr : 0.0,
                       a.correct_fraction_truth ? a.correct_fraction_truth->value : 0.0,
                       a.correct_fraction_blind.value);
  }
  return out;
}

std::string summary_text(const scene::Scene& s, const RunResult& r) {
  const auto peak = std::max_element(r.histogram.begin(), r.histogram.end());
  return fmt::format(
      "scene            {}\n"
      "shots            {} ({} x {}), seed {}\n"
      "detected fraction {}\n"
      "photons          {}\n"
      "SPAD detections  {}\n"
      "OR-tree pulses   {}  ({} merged, {} suppressed in all)\n"
      "triggers         {}\n"
      "TDC              {} codes, {} overflows, {} underflows, {} without stop\n"
      "histogram peak   code {} ({} counts); time of flight {:.4g} ns = code {:.1f}\n"
      "run time         {:.3f} s for {} events\n"
      "{}",
      s.source, r.shots, s.acquisition.measurements, s.acquisition.shots, s.acquisition.seed,
      pm(r.detected_fraction, ""), pm(r.photon_rate_hz, "/s"), pm(r.spad_detection_rate_hz, "/s"),
      pm(r.or_tree_pulse_rate_hz, "/s"), r.or_tree_merged, r.or_tree_suppressed,
      pm(r.trigger_rate_hz, "/s"), r.tdc_codes, r.tdc_overflows, r.tdc_underflows, r.no_stop,
      peak - r.histogram.begin(), r.histogram.empty() ? 0 : *peak, r.budget.tof_s * 1e9,
      r.budget.tof_s / s.tdc.lsb_s, r.runtime_s, r.events, readout_text(r));
}

void write_file_atomic(const std::string& path, const std::string& content) {
  const std::string tmp = path + ".partial";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) throw std::runtime_error("cannot write " + tmp);
    out << content;
    out.flush();
    if (!out) throw std::runtime_error("error while writing " + tmp);
  }
  std::filesystem::rename(tmp, path);
}

}  // namespace dtof::tb

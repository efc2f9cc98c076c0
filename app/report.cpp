#include "report.hpp"

#include <fmt/format.h>
#include <sys/resource.h>

#include <algorithm>
#include <ctime>
#include <optional>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <stdexcept>

namespace dtof::tb {

namespace {

constexpr const char* kNeedsTwo = "needs at least 2 measurements";

// A figure as reported: a value or stderr the data cannot give is absent (null
// in summary.json, "n/a" in the terminal) and `reason` says why.
struct Shown {
  std::optional<double> value, stderr;
  std::string reason;
};

// A figure over the detected measurements: its value needs `need` of them (1
// for a mean, 2 for a spread), its stderr 2.
Shown over_detected(const readout::Figure& f, const readout::Assessment& a, std::uint64_t need) {
  const auto why = [&](std::uint64_t k) -> std::string {
    if (a.measurements < k) return kNeedsTwo;  // k = 2: there is always 1 measurement
    return k == 1 ? "no detected measurement" : "needs at least 2 detected measurements";
  };
  const std::uint64_t detected = a.detected_fraction.count;
  if (detected < need) return {std::nullopt, std::nullopt, why(need)};
  if (detected < 2) return {f.value, std::nullopt, why(2)};
  return {f.value, f.stderr, ""};
}

// The binomial stderr is 0 from a single trial and at a fraction of 0 or 1,
// which is no plausible error: then there is none, and interval_68 bounds it.
Shown of_fraction(const readout::Fraction& f, const char* trials) {
  if (f.total == 0) return {std::nullopt, std::nullopt, fmt::format("no {}", trials)};
  if (f.total < 2) return {f.value, std::nullopt, fmt::format("needs at least 2 {}", trials)};
  if (f.count == 0 || f.count == f.total)
    return {f.value, std::nullopt, "0 at a fraction of 0 or 1; see interval_68"};
  return {f.value, f.stderr, ""};
}

// A rate over shots: its stderr is the shot-to-shot spread, unknown from one
// shot or when nothing was counted (a rare event may still happen).
Shown of_rate(const Estimate& e, std::uint64_t shots) {
  if (shots < 2) return {e.value, std::nullopt, "needs at least 2 shots"};
  if (e.value == 0)
    return {e.value, std::nullopt, fmt::format("nothing counted in {} shots", shots)};
  return {e.value, e.stderr, ""};
}

nlohmann::json json_of(const Shown& f) {
  const auto number = [](const std::optional<double>& x) {
    return x ? nlohmann::json(*x) : nlohmann::json(nullptr);
  };
  nlohmann::json j = {{"value", number(f.value)}, {"stderr", number(f.stderr)}};
  if (!f.reason.empty()) j["reason"] = f.reason;
  return j;
}

// "1.9 +- 0.01 m", "1.9 m (stderr n/a: why)" or "n/a (why)"; `unit` starts with a space.
std::string text_of(const Shown& f, const char* unit, bool sign = false) {
  if (!f.value) return "n/a (" + f.reason + ")";
  const std::string v = sign ? fmt::format("{:+.4g}", *f.value) : fmt::format("{:.6g}", *f.value);
  if (!f.stderr) return v + unit + " (stderr n/a: " + f.reason + ")";
  return fmt::format("{} +- {:.2g}{}", v, *f.stderr, unit);
}

nlohmann::json fraction_json(const readout::Fraction& f, const char* trials) {
  nlohmann::json j = json_of(of_fraction(f, trials));
  j["interval_68"] = {f.low, f.high};
  j["count"] = f.count;
  j["of"] = f.total;
  return j;
}

std::string fraction_text(const readout::Fraction& f, const char* trials) {
  const Shown s = of_fraction(f, trials);
  const std::string v = s.stderr ? fmt::format("{:.4g} +- {:.2g}", *s.value, *s.stderr)
                                 : fmt::format("{:.4g}, 68 % interval [{:.4g}, {:.4g}]", f.value,
                                               f.low, f.high);
  return fmt::format("{} ({} of {} {})", v, f.count, f.total, trials);
}

const char* level_name(Level level) { return level == Level::pin ? "pin" : "shot"; }

nlohmann::json provenance_json(const scene::Scene& s, const RunResult& r, const Provenance& p) {
  nlohmann::json written = nlohmann::json::object();
  for (const auto& [key, w] : s.written) written[key] = {{"text", w.text}, {"from", w.origin}};
  return {{"dtofsim_version", DTOFSIM_VERSION},
          {"command_line", p.argv},
          {"scene_file", s.source},
          {"scene_sha256", s.sha256},
          {"sets", s.sets},
          {"level", level_name(r.level)},
          {"started_utc", p.started_utc},
          {"scene_as_written", written}};
}

}  // namespace

std::string utc_now_iso8601() {
  const std::time_t now = std::time(nullptr);
  std::tm utc{};
  gmtime_r(&now, &utc);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &utc);
  return buf;
}

// Peak resident memory of this process so far (Linux reports KiB).
double peak_rss_mb() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_maxrss) / 1024.0;
}

nlohmann::json assessment_json(const readout::Assessment& a) {
  nlohmann::json j = {{"measurements", a.measurements},
                      {"detected_fraction", fraction_json(a.detected_fraction, "measurements")},
                      {"distance_m", json_of(over_detected(a.mean_m, a, 1))},
                      {"precision_m", json_of(over_detected(a.precision_m, a, 2))},
                      {"correct_fraction_blind",
                       fraction_json(a.correct_fraction_blind, "measurements")}};
  if (a.accuracy_m) j["accuracy_m"] = json_of(over_detected(*a.accuracy_m, a, 1));
  if (a.correct_fraction_truth)
    j["correct_fraction"] = fraction_json(*a.correct_fraction_truth, "measurements");
  return j;
}

nlohmann::json budget_json(const phys::Budget& b) {
  nlohmann::json j = nlohmann::json::object();
  for (const auto& [name, x] : b.fields()) j[name] = x;
  return j;
}

nlohmann::json summary_json(const scene::Scene& s, const RunResult& r, const Provenance& p) {
  const auto rate = [&](const Estimate& e) { return json_of(of_rate(e, r.shots)); };
  nlohmann::json j;
  j["provenance"] = provenance_json(s, r, p);
  nlohmann::json warnings = nlohmann::json::array();
  for (const Warning& w : r.warnings.list())
    warnings.push_back({{"code", w.code}, {"message", w.message}});
  j["warnings"] = warnings;
  j["seed"] = s.acquisition.seed;
  j["shots"] = r.shots;
  j["complete"] = !r.interrupted;  // false: stopped by SIGINT; the completed measurements only
  j["shots_planned"] = r.shots_planned;
  if (r.convergence.rel_error > 0)  // --target-rel-error
    j["convergence"] = {{"target_rel_error", r.convergence.rel_error},
                        {"figure", r.convergence.figure}};
  j["events"] = r.events;
  j["runtime_s"] = r.runtime_s;
  j["peak_rss_mb"] = peak_rss_mb();
  j["observation_window_s"] = r.window_s;
  j["detected_fraction"] = fraction_json(r.detected_fraction, "shots");
  j["or_tree_latency_s"] = r.or_tree_latency_s;
  j["rates_hz"] = {{"photons", rate(r.photon_rate_hz)},
                   {"spad_detections", rate(r.spad_detection_rate_hz)},
                   {"or_tree_pulses", rate(r.or_tree_pulse_rate_hz)},
                   {"or_tree_lost", rate(r.or_tree_lost_rate_hz)},
                   {"triggers", rate(r.trigger_rate_hz)}};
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
  // Code k covers [edge_k, edge_k+1) LSB: k LSB when the TDC is linear.
  const auto edge_s = [&](std::size_t k) {
    return r.tdc_lsb_s * (r.tdc_edges_lsb.empty() ? static_cast<double>(k) : r.tdc_edges_lsb[k]);
  };
  std::string out = "code,count,lower_s,upper_s\n";
  for (std::size_t i = 0; i < r.histogram.size(); ++i)
    if (dense || r.histogram[i])
      out += fmt::format("{},{},{:.12g},{:.12g}\n", i, r.histogram[i], edge_s(i), edge_s(i + 1));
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
    out += fmt::format("  {:<15} {}, {}, {}, {} / {:.3f}\n", e.name,
                       text_of(over_detected(a.mean_m, a, 1), " m"),
                       text_of(over_detected(a.precision_m, a, 2), " m"),
                       a.accuracy_m ? text_of(over_detected(*a.accuracy_m, a, 1), " m", true)
                                    : "n/a",
                       a.correct_fraction_truth
                           ? fmt::format("{:.3f}", a.correct_fraction_truth->value)
                           : "n/a",
                       a.correct_fraction_blind.value);
  }
  return out;
}

std::string summary_text(const scene::Scene& s, const RunResult& r) {
  const auto peak = std::max_element(r.histogram.begin(), r.histogram.end());
  const auto rate = [&](const Estimate& e) { return text_of(of_rate(e, r.shots), " /s"); };
  return fmt::format(
      "scene            {}\n"
      "shots            {} ({} x {}), seed {}\n"
      "detected fraction {}\n"
      "photons          {}\n"
      "SPAD detections  {}\n"
      "OR-tree pulses   {}  ({} merged, {} suppressed in all)\n"
      "triggers         {}\n"
      "TDC              {} codes, {} overflows, {} underflows, {} without stop\n"
      "histogram peak   {}; time of flight {:.4g} ns = code {:.1f}\n"
      "run time         {:.3f} s for {} events\n"
      "{}",
      s.source, r.shots, s.acquisition.measurements, s.acquisition.shots, s.acquisition.seed,
      fraction_text(r.detected_fraction, "shots"), rate(r.photon_rate_hz),
      rate(r.spad_detection_rate_hz), rate(r.or_tree_pulse_rate_hz), r.or_tree_merged,
      r.or_tree_suppressed, rate(r.trigger_rate_hz), r.tdc_codes, r.tdc_overflows,
      r.tdc_underflows, r.no_stop,
      peak == r.histogram.end() || *peak == 0
          ? std::string("n/a (empty histogram)")
          : fmt::format("code {} ({} counts)", peak - r.histogram.begin(), *peak),
      r.budget.tof_s * 1e9, r.budget.tof_s / s.tdc.lsb_s, r.runtime_s, r.events, readout_text(r));
}

}  // namespace dtof::tb

// What a run writes: summary.json, histogram.csv and the human summary.
#pragma once

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "pixel_tb.hpp"

namespace dtof::tb {

// The echo's power on the SPAD-active area (seed Fig. 13, beside the
// background power): at the envelope's maximum, and over the repetition period.
struct SignalPower {
  double peak_w = 0, average_w = 0;
};
SignalPower signal_power(const scene::Scene& scene, const phys::Budget& budget);
nlohmann::json budget_json(const scene::Scene& scene, const phys::Budget& budget);
nlohmann::json assessment_json(const readout::Assessment& assessment);
// How the run was started, for summary.json's "provenance"; the scene and the
// run give the rest (version, scene file and hash, --set's, level).
struct Provenance {
  std::vector<std::string> argv;
  std::string started_utc;  // ISO 8601, e.g. "2025-01-31T12:00:00Z"
};
std::string utc_now_iso8601();
// summary.json's "provenance" (the run gives its level and batch).
nlohmann::json provenance_json(const scene::Scene& scene, const RunResult& result,
                               const Provenance& provenance);
double peak_rss_mb();  // of this process or its largest worker so far
// A duration for a progress line: "42s", "3m07s", "2h05m"; "?" if not finite.
std::string duration_text(double seconds);

nlohmann::json summary_json(const scene::Scene& scene, const RunResult& result,
                            const Provenance& provenance);
std::string histogram_csv(const RunResult& result);
std::string budget_text(const scene::Scene& scene, const phys::Budget& budget);
std::string summary_text(const scene::Scene& scene, const RunResult& result);

}  // namespace dtof::tb

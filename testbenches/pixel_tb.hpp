// One pixel, elaborated from a scene and run for acquisition.shots x
// acquisition.measurements laser shots at shot level.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "physics/budget.hpp"
#include "scene/scene.hpp"

namespace dtof::tb {

struct RunOptions {
  std::string vcd_path;  // empty: no tracing is elaborated
  std::uint64_t vcd_shots = 1;
};

struct Estimate {
  double value = 0, stderr = 0;  // Monte Carlo standard error of value
};

struct RunResult {
  phys::Budget budget;
  double window_s = 0;  // observation window = TDC range
  std::uint64_t shots = 0, events = 0;
  double runtime_s = 0;
  Estimate detected_fraction;  // shots with a TDC stop
  Estimate photon_rate_hz, spad_detection_rate_hz, trigger_rate_hz;  // pixel totals
  std::uint64_t tdc_codes = 0, tdc_overflows = 0, tdc_underflows = 0, no_stop = 0;
  std::vector<std::uint64_t> histogram;  // counts per TDC code, all measurements
};

RunResult run_pixel(const scene::Scene& scene, const RunOptions& options);

}  // namespace dtof::tb

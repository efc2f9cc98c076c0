#include "warnings.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cstdio>

#include "physics/units.hpp"

namespace dtof::tb {

namespace {

std::string seconds(double t) { return phys::format_quantity(t, phys::Dimension::time); }

// P(Z <= 3) of a standard normal: the envelope's "3 sigma" point whatever its shape.
constexpr double kThreeSigmaQuantile = 0.9986501019683699;

}  // namespace

void Warnings::add(const std::string& code, const std::string& message) {
  for (const Warning& w : list_)
    if (w.code == code && w.message == message) return;
  list_.push_back({code, message});
  if (print_) std::fprintf(stderr, "dtofsim: warning: %s\n", message.c_str());
}

double echo_end_s(const SetupFacts& f) {
  return f.tof_s + f.or_tree.latency_s() + f.envelope->quantile(kThreeSigmaQuantile);
}

void check_setup(const scene::Scene& s, const SetupFacts& f, Warnings& w) {
  if (const double end = echo_end_s(f); end > f.tdc_range_s)
    w.add("echo_beyond_tdc_range",
          fmt::format("the echo ends at {} (time of flight {} + OR-tree latency + the pulse to "
                      "its 3-sigma point), beyond the TDC range {} (tdc.lsb x 2^tdc.bits): the "
                      "TDC cannot see all of it",
                      seconds(end), seconds(f.tof_s), seconds(f.tdc_range_s)));
  if (const std::vector<double>& g = s.tdc.gate_s; !g.empty()) {
    const double start =
        f.tof_s + f.or_tree.latency_s() + f.envelope->quantile(1 - kThreeSigmaQuantile);
    if (start < g[0] || echo_end_s(f) > g[1])
      w.add("echo_outside_tdc_gate",
            fmt::format("the echo, {} to {} (time of flight + OR-tree latency + the pulse from "
                        "its -3 to its +3-sigma point), is not all within tdc.gate [{}, {}): the "
                        "TDC ignores the triggers outside it",
                        seconds(start), seconds(echo_end_s(f)), seconds(g[0]), seconds(g[1])));
  }
  if (f.coincidence.photons > 1) {
    const double spacing = pixel::OrTreeKernel(f.or_tree).min_rise_spacing_s();
    if (!pixel::can_fire(f.coincidence, spacing))
      w.add("coincidence_cannot_fire",
            fmt::format("the coincidence can never fire: {} OR-tree pulses are at least {} x {} "
                        "= {} apart from first to last (max(or_tree.pulse_width, "
                        "or_tree.min_pulse) + or_tree.min_gap each), longer than "
                        "coincidence.window = {}",
                        f.coincidence.photons, f.coincidence.photons - 1, seconds(spacing),
                        seconds((f.coincidence.photons - 1) * spacing),
                        seconds(f.coincidence.window_s)));
  }
  for (const std::string& section : s.defaulted_sections) {
    std::string defaults;
    for (const scene::KeyDescription& k : scene::describe_schema()) {
      const auto it = s.resolved.find(k.name);  // an array scene's keys are absent otherwise
      if (k.name.rfind(section + ".", 0) == 0 && it != s.resolved.end() && !it->second.empty())
        defaults += (defaults.empty() ? "" : ", ") + k.name + " = " +
                    (k.default_value == "(none)" ? it->second : k.default_value);
    }
    w.add("section_defaulted",
          fmt::format("{} has no [{}] section; using its defaults: {} (an empty [{}] accepts "
                      "them without this warning)",
                      s.source, section, defaults.empty() ? "none of its keys is set" : defaults,
                      section));
  }
}

void check_triggers(std::uint64_t shots, std::uint64_t triggers, Warnings& w) {
  if (shots > 0 && triggers == 0)
    w.add("no_triggers", fmt::format("no trigger in {} shots: the TDC never stopped, so no "
                                     "distance could be measured",
                                     shots));
}

}  // namespace dtof::tb

#include "spads.hpp"

#include <fmt/format.h>

#include <cmath>

namespace dtof::tb {

namespace {

double lower_s(const SpadStudy& r, std::size_t k) { return r.bin_s * static_cast<double>(k); }

// |a - b| in standard errors (0 when neither has a spread).
double z_of(const Estimate& a, const Estimate& b) {
  const double se = std::hypot(a.stderr, b.stderr);
  return se > 0 ? std::abs(a.value - b.value) / se : 0.0;
}

}  // namespace

std::string activity_csv(const SpadStudy& r) {
  std::string out = "lower_s,upper_s,active_fraction,stderr,steady_active_fraction\n";
  for (std::size_t k = 0; k < r.active.size(); ++k)
    out += fmt::format("{:.12g},{:.12g},{:.9g},{:.3g},{:.9g}\n", lower_s(r, k), lower_s(r, k + 1),
                       r.active[k].value, r.active[k].stderr, r.steady_active);
  return out;
}

std::string first_detection_csv(const SpadStudy& r) {
  std::string out =
      "lower_s,upper_s,fraction,stderr,free_running_fraction,free_running_stderr,"
      "stationary_fraction\n";
  for (std::size_t k = 0; k < r.first_detection.size(); ++k)
    out += fmt::format("{:.12g},{:.12g},{:.9g},{:.3g},{:.9g},{:.3g},{:.9g}\n", lower_s(r, k),
                       lower_s(r, k + 1), r.first_detection[k].value, r.first_detection[k].stderr,
                       r.free_running[k].value, r.free_running[k].stderr, r.stationary[k]);
  return out;
}

std::string spad_study_text(const SpadStudy& r, const std::string& start_state) {
  std::string out = fmt::format(
      "{} SPAD windows (shots x SPADs) from pixel.start_state = {}, in {:.3g} s\n"
      "rate outside the echo {:.4g} /s: steady active fraction {:.6g}\n"
      "active fraction over the last {} bins of the window: {:.6g} +- {:.2g} "
      "(z = {:.1f} against the steady state)\n",
      r.windows, start_state, r.runtime_s, r.outside_echo_rate_hz, r.steady_active, r.tail_bins,
      r.tail_active.value, r.tail_active.stderr, z_of(r.tail_active, {r.steady_active, 0}));
  // Kolmogorov-Smirnov: a sample of n from the distribution itself exceeds
  // 1.36 / sqrt(n) with probability 5 % (less on bins).
  const auto critical = [](std::uint64_t n) { return 1.36 / std::sqrt(static_cast<double>(n)); };
  out += fmt::format(
      "first detection, given one in the window: mean {:.6g} +- {:.2g} s; distance to the "
      "exact stationary distribution {:.3g} (5 % critical value {:.3g})\n",
      r.mean_first_s.value, r.mean_first_s.stderr, r.distance_to_stationary, critical(r.windows));
  if (!r.analytic)
    out +=
        "afterpulsing or recharge: the stationary columns (and, with afterpulsing, the steady "
        "active "
        "fraction) are the plain dead time's law (none is "
        "known with them); the free-running SPAD below is the reference\n";
  if (r.reference_windows == 0)
    return out + "free-running reference: none (the repetition period leaves no window in 1 s)\n";
  out += fmt::format(
      "free-running SPAD ({} windows): mean {:.6g} +- {:.2g} s, distance {:.3g} (critical "
      "{:.3g}); difference of the means {:+.4g} s (z = {:.1f})\n",
      r.reference_windows, r.free_running_mean_first_s.value, r.free_running_mean_first_s.stderr,
      r.reference_distance_to_stationary, critical(r.reference_windows),
      r.mean_first_s.value - r.free_running_mean_first_s.value,
      z_of(r.mean_first_s, r.free_running_mean_first_s));
  return out;
}

}  // namespace dtof::tb

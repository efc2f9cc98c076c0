#include "readout/assessment.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <stdexcept>
#include <string>

#include "physics/constants.hpp"

namespace dtof::readout {

namespace {

double bin_width_m(const AssessmentConfig& c) {
  return c.blind_bin_width_m > 0 ? c.blind_bin_width_m : 0.5 * c.required_precision_m;
}

// Sample mean and standard deviation, and the standard error of that standard
// deviation from the sample fourth moment (no normality assumed: outliers make
// the spread of the spread larger than sigma / sqrt(2 (M - 1))).
struct Spread {
  Figure mean, sd;
};

Spread spread_of(const std::vector<double>& x) {
  Spread s;
  const auto m = static_cast<double>(x.size());
  if (x.empty()) return s;
  double sum = 0;
  for (double v : x) sum += v;
  s.mean.value = sum / m;
  if (x.size() < 2) return s;
  double m2 = 0, m4 = 0;  // central moments, 1/M normalised
  for (double v : x) {
    const double d2 = (v - s.mean.value) * (v - s.mean.value);
    m2 += d2 / m;
    m4 += d2 * d2 / m;
  }
  const double var = m2 * m / (m - 1.0);  // unbiased s^2
  s.sd.value = std::sqrt(var);
  s.mean.stderr = std::sqrt(var / m);
  // Var(s^2) = mu4 / M - sigma^4 (M - 3) / (M (M - 1)); stderr(s) = stderr(s^2) / (2 s).
  const double var_of_var = std::max(0.0, m4 / m - var * var * (m - 3.0) / (m * (m - 1.0)));
  if (s.sd.value > 0) s.sd.stderr = std::sqrt(var_of_var) / (2.0 * s.sd.value);
  return s;
}

}  // namespace

double distance_m(double tof_s, double calibration_offset_m) {
  return 0.5 * phys::kSpeedOfLight * tof_s - calibration_offset_m;
}

Fraction make_fraction(std::uint64_t count, std::uint64_t total) {
  Fraction f{count, total, 0, 0, 0, 1};
  if (total == 0) return f;  // no information: the interval is [0, 1]
  const auto m = static_cast<double>(total);
  f.value = static_cast<double>(count) / m;
  f.stderr = std::sqrt(f.value * (1.0 - f.value) / m);
  // Wilson score interval, z = 1.
  const double centre = (f.value + 0.5 / m) / (1.0 + 1.0 / m);
  const double half = std::sqrt(f.value * (1.0 - f.value) / m + 0.25 / (m * m)) / (1.0 + 1.0 / m);
  f.low = std::max(0.0, centre - half);
  f.high = std::min(1.0, centre + half);
  return f;
}

void validate(const AssessmentConfig& c) {
  if (!(c.required_precision_m > 0)) throw std::invalid_argument("required_precision_m must be > 0");
  if (!(c.blind_bin_width_m >= 0)) throw std::invalid_argument("blind_bin_width_m must be >= 0");
  if (c.truth_m && !std::isfinite(*c.truth_m)) throw std::invalid_argument("truth_m must be finite");
}

std::uint64_t blind_correct_count(const std::vector<double>& d, const AssessmentConfig& config) {
  validate(config);
  if (d.empty()) return 0;
  const double w = bin_width_m(config);
  // N bins cover +- 3 required sigma (the 1e-9 keeps 3 sigma / (sigma / 2) at 6).
  const auto n = static_cast<std::int64_t>(std::ceil(3.0 * config.required_precision_m / w - 1e-9));
  // Histogram of the measurements, bins anchored at multiples of w so the result
  // does not depend on the data's order or extent; sparse, as outliers can be far.
  std::map<std::int64_t, std::uint64_t> bins;
  for (double x : d) ++bins[static_cast<std::int64_t>(std::floor(x / w))];
  const auto highest = std::max_element(bins.begin(), bins.end(), [](const auto& a, const auto& b) {
                         return a.second < b.second;  // first (lowest) bin on a tie
                       })->first;
  // Centroid over +- 2N bins around the highest bin (the seed relaxes sigma here).
  double count = 0, moment = 0;
  for (auto it = bins.lower_bound(highest - 2 * n); it != bins.end() && it->first <= highest + 2 * n; ++it) {
    count += static_cast<double>(it->second);
    moment += static_cast<double>(it->second) * (static_cast<double>(it->first) + 0.5) * w;
  }
  const double centroid = moment / count;  // count >= the highest bin's count > 0
  // The measurements within +- N bin widths of the centroid: with the default w
  // this is +- 3 sigma exactly, the ground-truth criterion with the truth replaced
  // by the centroid, and it does not depend on where the bin edges fall.
  const double half_width = static_cast<double>(n) * w;
  return static_cast<std::uint64_t>(
      std::count_if(d.begin(), d.end(), [&](double x) { return std::fabs(x - centroid) <= half_width; }));
}

Assessment assess(const std::vector<std::optional<double>>& distances_m, const AssessmentConfig& config) {
  validate(config);
  std::vector<double> detected;
  for (const auto& d : distances_m)
    if (d) detected.push_back(*d);
  Assessment a;
  a.measurements = distances_m.size();
  a.detected_fraction = make_fraction(detected.size(), a.measurements);
  const Spread s = spread_of(detected);
  a.mean_m = s.mean;
  a.precision_m = s.sd;
  if (config.truth_m) {
    // No detection, no accuracy: 0 +- 0 rather than minus the truth.
    a.accuracy_m = detected.empty() ? Figure{} : Figure{s.mean.value - *config.truth_m, s.mean.stderr};
    const double tolerance = 3.0 * config.required_precision_m;
    const auto correct = std::count_if(detected.begin(), detected.end(),
                                       [&](double x) { return std::fabs(x - *config.truth_m) <= tolerance; });
    a.correct_fraction_truth = make_fraction(static_cast<std::uint64_t>(correct), a.measurements);
  }
  a.correct_fraction_blind = make_fraction(blind_correct_count(detected, config), a.measurements);
  return a;
}

double relative_stderr(const Assessment& a, std::string_view figure) {
  const auto relative = [](double err, double value) {
    return value != 0 ? err / std::fabs(value) : std::numeric_limits<double>::infinity();
  };
  const auto of_figure = [&](const Figure& f) { return relative(f.stderr, f.value); };
  const auto of_fraction = [&](const Fraction& f) {
    return relative(std::max(f.high - f.value, f.value - f.low), f.value);
  };
  const auto need = [&](const auto& opt) -> const auto& {
    if (!opt) throw std::invalid_argument(std::string(figure) + " needs a ground truth");
    return *opt;
  };
  if (figure == "detected_fraction") return of_fraction(a.detected_fraction);
  if (figure == "mean_distance") return of_figure(a.mean_m);
  if (figure == "precision") return of_figure(a.precision_m);
  if (figure == "accuracy") return of_figure(need(a.accuracy_m));
  if (figure == "correct_fraction_truth") return of_fraction(need(a.correct_fraction_truth));
  if (figure == "correct_fraction_blind") return of_fraction(a.correct_fraction_blind);
  throw std::invalid_argument("unknown figure '" + std::string(figure) +
                              "' (detected_fraction, mean_distance, precision, accuracy, "
                              "correct_fraction_truth, correct_fraction_blind)");
}

}  // namespace dtof::readout

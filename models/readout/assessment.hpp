// Performance over M measurements: mean distance, precision, accuracy, detected
// and correct fractions (with ground truth, and blind as in the seed's Section
// 4.3), each with its Monte Carlo uncertainty. See docs/readout.md.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace dtof::readout {

// c t / 2 minus the calibration offset.
double distance_m(double tof_s, double calibration_offset_m);

// What the data cannot give, and why: the stderr alone, or the value too. The
// report writes it as null with the reason, never as a number.
struct Undefined {
  bool value = false;  // true: neither the value nor the stderr
  std::string reason;
};

// A reported figure. Where `undefined` says so, value and stderr are 0.
struct Figure {
  double value = 0, stderr = 0;
  std::optional<Undefined> undefined;
  bool has_value() const { return !undefined || !undefined->value; }
  bool has_stderr() const { return !undefined; }
};

// count / total with the binomial standard error and the Wilson score interval
// at z = 1 (68.3 %, comparable to +- stderr but never empty at 0 or 1).
// `trials` names what total counts ("measurements", "shots") in the reasons.
struct Fraction : Figure {
  std::uint64_t count = 0, total = 0;
  double low = 0, high = 0;
};
Fraction make_fraction(std::uint64_t count, std::uint64_t total, std::string_view trials);

// A rate per shot averaged over `shots` shots, its stderr from the shot-to-shot
// spread: unknown from one shot, or when nothing was counted.
Figure rate_over_shots(double value, double stderr, std::uint64_t shots);

struct AssessmentConfig {
  double required_precision_m = 0;  // sigma of the requirement; > 0
  std::optional<double> truth_m;    // ground truth, if known
  double blind_bin_width_m = 0;     // 0: required_precision_m / 2
};
void validate(const AssessmentConfig& config);  // throws std::invalid_argument

// The blind method's window (seed Section 4.3): the centroid +- half_width
// counts as correct; the centroid is unknown without a detected distance.
struct BlindWindow {
  std::optional<double> centroid_m;
  double half_width_m = 0, bin_width_m = 0;
};

struct Assessment {
  std::uint64_t measurements = 0;
  Fraction detected_fraction;  // measurements with an estimate
  // Over the detected measurements: the mean needs 1 (its stderr 2), the
  // precision 2; undefined (0 +- 0) with fewer.
  Figure mean_m, precision_m;
  std::optional<Figure> accuracy_m;                // mean - truth
  std::optional<Fraction> correct_fraction_truth;  // |d - truth| <= 3 required sigma, of all M
  Fraction correct_fraction_blind;                 // seed Section 4.3, of all M
  BlindWindow blind_window;                        // where correct_fraction_blind counted
};

// One row of the table of reported figures: the name summary.json writes it
// under (and --figure takes), whether it needs a ground truth, and where it
// is in an Assessment (nullptr without a ground truth). Exactly one of
// `figure`, `fraction` is set.
struct FigureInfo {
  std::string_view name;
  bool needs_truth = false;
  const Figure* (*figure)(const Assessment&) = nullptr;
  const Fraction* (*fraction)(const Assessment&) = nullptr;  // count and interval too
  const Figure* of(const Assessment& a) const { return fraction ? fraction(a) : figure(a); }
};
// Every figure of an Assessment, in the order reports list them.
const std::vector<FigureInfo>& figures();
// The row named `name`; throws std::invalid_argument naming the valid names.
const FigureInfo& figure_info(std::string_view name);

// The assessment of measurements given one at a time. Memory does not grow
// with them, except for the blind method's histogram (one entry per occupied
// bin of the blind bin width) and every detected distance (8 B each): the
// blind count needs all of them, read back in one pass per result(). The
// first 8192 stay in memory (an array's pixel opens no file), the rest go to
// a scratch file in $TMPDIR.
class Assessor {
 public:
  explicit Assessor(const AssessmentConfig& config);  // validates
  Assessor(Assessor&&) noexcept;
  Assessor& operator=(Assessor&&) noexcept;
  ~Assessor();
  void add(std::optional<double> distance_m);  // nullopt: no estimate
  // `with_blind` false: correct_fraction_blind is left out (no information,
  // [0, 1]), which costs O(1) instead of a pass over the distances.
  Assessment result(bool with_blind = true) const;
  std::uint64_t measurements() const { return measurements_; }

 private:
  struct Blind;
  AssessmentConfig config_;
  std::uint64_t measurements_ = 0, detected_ = 0, correct_truth_ = 0;
  double sum_ = 0, mean_ = 0, m2_ = 0, m3_ = 0, m4_ = 0;  // running central sums (Pebay)
  std::unique_ptr<Blind> blind_;
};

// distances_m: one entry per measurement, nullopt where the estimator gave none.
Assessment assess(const std::vector<std::optional<double>>& distances_m,
                  const AssessmentConfig& config);

// The blind correct count alone (seed Section 4.3, Fig. 9-10), over the detected distances.
std::uint64_t blind_correct_count(const std::vector<double>& distances_m,
                                  const AssessmentConfig& config);

// stderr / |value| of the figure named `figure` (figures()). Fractions use
// the wider side of the Wilson interval, so a fraction of 0 or 1 from few
// measurements is not reported as exact. +infinity when the value is 0 or the
// stderr undefined (nothing relative to measure: keep adding measurements).
// Throws std::invalid_argument for an unknown name or a truth figure without
// ground truth.
double relative_stderr(const Assessment& a, std::string_view figure);

}  // namespace dtof::readout

#include "readout/assessment.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <map>
#include <stdexcept>
#include <string>

#include <fmt/format.h>

#include "physics/constants.hpp"

namespace dtof::readout {

namespace {

double bin_width_m(const AssessmentConfig& c) {
  return c.blind_bin_width_m > 0 ? c.blind_bin_width_m : 0.5 * c.required_precision_m;
}

// The blind method's histogram (seed Section 4.3): bins of width w anchored at
// multiples of w, so the result does not depend on the data's order or extent;
// sparse, as outliers can be far. The highest bin is kept as counts grow.
class BlindBins {
 public:
  explicit BlindBins(const AssessmentConfig& c)
      : w_(bin_width_m(c)),
        // N bins cover +- 3 required sigma (the 1e-9 keeps 3 sigma / (sigma / 2) at 6).
        n_(static_cast<std::int64_t>(std::ceil(3.0 * c.required_precision_m / w_ - 1e-9))) {}
  void add(double x) {
    // Clamped: a distance beyond 2^62 bins is an outlier wherever it lands.
    const double b = std::clamp(std::floor(x / w_), -0x1p62, 0x1p62);
    const auto key = static_cast<std::int64_t>(b);
    const std::uint64_t c = ++bins_[key];
    if (c > highest_count_ || (c == highest_count_ && key < highest_))  // the lowest bin on a tie
      highest_ = key, highest_count_ = c;
  }
  bool empty() const { return bins_.empty(); }
  // The centroid over +- 2N bins around the highest bin (the seed relaxes sigma here).
  double centroid() const {
    double count = 0, moment = 0;
    for (auto it = bins_.lower_bound(highest_ - 2 * n_);
         it != bins_.end() && it->first <= highest_ + 2 * n_; ++it) {
      count += static_cast<double>(it->second);
      moment += static_cast<double>(it->second) * (static_cast<double>(it->first) + 0.5) * w_;
    }
    return moment / count;  // count >= the highest bin's count > 0
  }
  // The measurements within +- N bin widths of the centroid count as correct:
  // with the default w this is +- 3 sigma exactly, the ground-truth criterion
  // with the truth replaced by the centroid, and it does not depend on where
  // the bin edges fall.
  double half_width() const { return static_cast<double>(n_) * w_; }
  BlindWindow window() const {
    return {empty() ? std::nullopt : std::optional<double>(centroid()), half_width(), w_};
  }

 private:
  double w_;
  std::int64_t n_;
  std::map<std::int64_t, std::uint64_t> bins_;
  std::int64_t highest_ = 0;
  std::uint64_t highest_count_ = 0;
};

std::string errno_text() { return std::strerror(errno); }

// An unnamed scratch file in $TMPDIR (or /tmp): nothing is left behind, even
// when the process is killed.
int scratch_file() {
  const char* env = std::getenv("TMPDIR");
  const std::string dir = env && *env ? env : "/tmp";
  int fd = ::open(dir.c_str(), O_TMPFILE | O_RDWR | O_CLOEXEC, 0600);
  if (fd < 0) {  // a file system without O_TMPFILE: a named one, unlinked at once
    std::string name = dir + "/dtofsim-distances.XXXXXX";
    fd = ::mkstemp(name.data());
    if (fd >= 0) ::unlink(name.c_str());
  }
  if (fd < 0)
    throw std::runtime_error("cannot create a scratch file for the distances in " + dir + ": " +
                             errno_text());
  return fd;
}

}  // namespace

// Every detected distance, for the blind count's second pass: in memory up
// to kBuffer of them (an array's pixel, a short run: no file), the rest on disk.
struct Assessor::Blind {
  explicit Blind(const AssessmentConfig& c) : bins(c) {}
  ~Blind() {
    if (fd >= 0) ::close(fd);
  }
  void add(double x) {
    bins.add(x);
    buffer.push_back(x);
    if (buffer.size() == kBuffer) flush();
  }
  void flush() {
    if (fd < 0) fd = scratch_file();
    const auto* p = reinterpret_cast<const char*>(buffer.data());
    for (std::size_t left = buffer.size() * sizeof(double); left > 0;) {
      const ssize_t n = ::write(fd, p, left);
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0)
        throw std::runtime_error("cannot write the scratch file of the distances: " + errno_text());
      p += n;
      left -= static_cast<std::size_t>(n);
    }
    stored += buffer.size();
    buffer.clear();
  }
  std::uint64_t count_correct() const {
    if (bins.empty()) return 0;
    const double c = bins.centroid(), h = bins.half_width();
    const auto correct = [&](double x) { return std::fabs(x - c) <= h; };
    auto count = static_cast<std::uint64_t>(std::count_if(buffer.begin(), buffer.end(), correct));
    std::vector<double> chunk(stored > 0 ? kBuffer : 0);
    for (std::uint64_t done = 0; done < stored;) {
      const std::size_t want =
          static_cast<std::size_t>(std::min<std::uint64_t>(kBuffer, stored - done));
      const ssize_t n = ::pread(fd, chunk.data(), want * sizeof(double),
                                static_cast<off_t>(done * sizeof(double)));
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0 || n % sizeof(double) != 0)
        throw std::runtime_error("cannot read the scratch file of the distances: " + errno_text());
      const auto got = static_cast<std::size_t>(n) / sizeof(double);
      count +=
          static_cast<std::uint64_t>(std::count_if(chunk.begin(), chunk.begin() + got, correct));
      done += got;
    }
    return count;
  }
  static constexpr std::size_t kBuffer = 8192;
  BlindBins bins;
  int fd = -1;                 // opened at the first full buffer
  std::vector<double> buffer;  // the latest distances, not in the file
  std::uint64_t stored = 0;    // in the file
};

double distance_m(double tof_s, double calibration_offset_m) {
  return 0.5 * phys::kSpeedOfLight * tof_s - calibration_offset_m;
}

Fraction make_fraction(std::uint64_t count, std::uint64_t total, std::string_view trials) {
  Fraction f;
  f.count = count;
  f.total = total;
  f.high = 1;
  if (total == 0) {  // no information: the interval is [0, 1]
    f.undefined = Undefined{true, fmt::format("no {}", trials)};
    return f;
  }
  const auto m = static_cast<double>(total);
  f.value = static_cast<double>(count) / m;
  f.stderr = std::sqrt(f.value * (1.0 - f.value) / m);
  // Wilson score interval, z = 1.
  const double centre = (f.value + 0.5 / m) / (1.0 + 1.0 / m);
  const double half = std::sqrt(f.value * (1.0 - f.value) / m + 0.25 / (m * m)) / (1.0 + 1.0 / m);
  f.low = std::max(0.0, centre - half);
  f.high = std::min(1.0, centre + half);
  // The binomial stderr is 0 from a single trial and at a fraction of 0 or 1,
  // which is no plausible error: then there is none, and the interval bounds it.
  if (total < 2) f.undefined = Undefined{false, fmt::format("needs at least 2 {}", trials)};
  else if (count == 0 || count == total)
    f.undefined =
        Undefined{false, "the binomial stderr is 0 at a fraction of 0 or 1; see interval_68"};
  return f;
}

Figure rate_over_shots(double value, double stderr, std::uint64_t shots) {
  Figure f{value, stderr, std::nullopt};
  if (shots < 2) f.undefined = Undefined{false, "needs at least 2 shots"};
  else if (value == 0)  // a rare event may still happen
    f.undefined = Undefined{false, fmt::format("nothing counted in {} shots", shots)};
  return f;
}

void validate(const AssessmentConfig& c) {
  if (!(c.required_precision_m > 0))
    throw std::invalid_argument("required_precision_m must be > 0");
  if (!(c.blind_bin_width_m >= 0)) throw std::invalid_argument("blind_bin_width_m must be >= 0");
  if (c.truth_m && !std::isfinite(*c.truth_m))
    throw std::invalid_argument("truth_m must be finite");
}

std::uint64_t blind_correct_count(const std::vector<double>& d, const AssessmentConfig& config) {
  validate(config);
  BlindBins bins(config);
  for (double x : d) bins.add(x);
  if (bins.empty()) return 0;
  const double c = bins.centroid(), h = bins.half_width();
  return static_cast<std::uint64_t>(
      std::count_if(d.begin(), d.end(), [&](double x) { return std::fabs(x - c) <= h; }));
}

Assessor::Assessor(const AssessmentConfig& config) : config_(config) {
  validate(config_);
  blind_ = std::make_unique<Blind>(config_);
}
Assessor::Assessor(Assessor&&) noexcept = default;
Assessor& Assessor::operator=(Assessor&&) noexcept = default;
Assessor::~Assessor() = default;

void Assessor::add(std::optional<double> d) {
  ++measurements_;
  if (!d) return;
  const double x = *d;
  // Running central sums (Pebay 2008), stable where raw power sums cancel.
  const auto n1 = static_cast<double>(detected_++);
  const auto n = n1 + 1.0;
  const double delta = x - mean_, dn = delta / n, dn2 = dn * dn, term = delta * dn * n1;
  mean_ += dn;
  m4_ += term * dn2 * (n * n - 3.0 * n + 3.0) + 6.0 * dn2 * m2_ - 4.0 * dn * m3_;
  m3_ += term * dn * (n - 2.0) - 3.0 * dn * m2_;
  m2_ += term;
  sum_ += x;
  if (config_.truth_m && std::fabs(x - *config_.truth_m) <= 3.0 * config_.required_precision_m)
    ++correct_truth_;
  blind_->add(x);
}

namespace {

// Why a figure over the detected measurements is undefined when it needs
// `need` of them (1 for a mean, 2 for a spread); nullopt when it is defined.
std::optional<std::string> short_of(std::uint64_t need, std::uint64_t measurements,
                                    std::uint64_t detected) {
  if (detected >= need) return std::nullopt;
  if (measurements < 2 && need == 2) return "needs at least 2 measurements";
  if (measurements == 0) return "no measurement";
  return need == 1 ? "no detected measurement" : "needs at least 2 detected measurements";
}

// `f` over the detected measurements, its value needing `need` of them, its stderr 2.
Figure over_detected(Figure f, std::uint64_t need, std::uint64_t measurements,
                     std::uint64_t detected) {
  if (auto why = short_of(need, measurements, detected)) f = Figure{0, 0, Undefined{true, *why}};
  else if (auto why2 = short_of(2, measurements, detected))
    f = Figure{f.value, 0, Undefined{false, *why2}};
  return f;
}

}  // namespace

Assessment Assessor::result(bool with_blind) const {
  Assessment a;
  a.measurements = measurements_;
  a.detected_fraction = make_fraction(detected_, measurements_, "measurements");
  const auto m = static_cast<double>(detected_);
  // Over the detected: the mean, the standard deviation and the standard error
  // of that standard deviation from the sample fourth moment (no normality
  // assumed: outliers make the spread of the spread larger than sigma / sqrt(2 (M - 1))).
  if (detected_ > 0) a.mean_m.value = sum_ / m;
  if (detected_ > 1) {
    const double var = m2_ / (m - 1.0);  // unbiased s^2
    a.precision_m.value = std::sqrt(var);
    a.mean_m.stderr = std::sqrt(var / m);
    // Var(s^2) = mu4 / M - sigma^4 (M - 3) / (M (M - 1)); stderr(s) = stderr(s^2) / (2 s).
    const double var_of_var = std::max(0.0, m4_ / m / m - var * var * (m - 3.0) / (m * (m - 1.0)));
    if (a.precision_m.value > 0)
      a.precision_m.stderr = std::sqrt(var_of_var) / (2.0 * a.precision_m.value);
  }
  if (config_.truth_m) {
    // No detection, no accuracy: undefined (0 +- 0) rather than minus the truth.
    a.accuracy_m = over_detected({a.mean_m.value - *config_.truth_m, a.mean_m.stderr, {}}, 1,
                                 measurements_, detected_);
    a.correct_fraction_truth = make_fraction(correct_truth_, measurements_, "measurements");
  }
  a.mean_m = over_detected(a.mean_m, 1, measurements_, detected_);
  a.precision_m = over_detected(a.precision_m, 2, measurements_, detected_);
  if (with_blind) {
    a.correct_fraction_blind =
        make_fraction(blind_->count_correct(), measurements_, "measurements");
    a.blind_window = blind_->bins.window();
  } else {
    a.correct_fraction_blind = make_fraction(0, 0, "measurements");
    a.correct_fraction_blind.undefined->reason = "not assessed";
  }
  return a;
}

Assessment assess(const std::vector<std::optional<double>>& distances_m,
                  const AssessmentConfig& config) {
  Assessor a(config);
  for (const auto& d : distances_m) a.add(d);
  return a.result();
}

const std::vector<FigureInfo>& figures() {
  using A = const Assessment&;
  static const std::vector<FigureInfo> table = {
      {"distance_m", false, [](A a) { return &a.mean_m; }, nullptr},
      {"precision_m", false, [](A a) { return &a.precision_m; }, nullptr},
      {"accuracy_m", true, [](A a) { return a.accuracy_m ? &*a.accuracy_m : nullptr; }, nullptr},
      {"correct_fraction", true, nullptr,
       [](A a) { return a.correct_fraction_truth ? &*a.correct_fraction_truth : nullptr; }},
      {"correct_fraction_blind", false, nullptr, [](A a) { return &a.correct_fraction_blind; }},
      {"detected_fraction", false, nullptr, [](A a) { return &a.detected_fraction; }}};
  return table;
}

const FigureInfo& figure_info(std::string_view name) {
  std::string valid;
  for (const FigureInfo& f : figures()) {
    if (f.name == name) return f;
    valid += (valid.empty() ? "" : ", ") + std::string(f.name);
  }
  throw std::invalid_argument("unknown figure '" + std::string(name) + "' (" + valid + ")");
}

double relative_stderr(const Assessment& a, std::string_view name) {
  const FigureInfo& info = figure_info(name);
  const Figure* f = info.of(a);
  if (!f) throw std::invalid_argument(std::string(name) + " needs a ground truth");
  // A fraction's interval is its error even where the binomial stderr is undefined.
  const double err =
      info.fraction ? std::max(f->value - info.fraction(a)->low, info.fraction(a)->high - f->value)
      : f->has_stderr() ? f->stderr
                        : std::numeric_limits<double>::infinity();
  return f->value != 0 ? err / std::fabs(f->value) : std::numeric_limits<double>::infinity();
}

}  // namespace dtof::readout

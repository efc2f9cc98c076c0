#include "readout/estimators.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace dtof::readout {

namespace {

// Bins [first, last] of the window: the peak bin +- W, clipped to the histogram.
struct Window {
  std::size_t first = 0, last = 0;
  std::size_t bins() const { return last - first + 1; }
};

Window window_around(std::size_t peak, const Histogram& h, const EstimatorConfig& config) {
  const auto w = static_cast<std::size_t>(window_half_width_bins(config, h.lsb_s));
  return {peak > w ? peak - w : 0, std::min(peak + w, h.counts.size() - 1)};
}

void check_lsb(const Histogram& h) {
  if (!(h.lsb_s > 0)) throw std::invalid_argument("histogram lsb_s must be > 0");
}

// moment / signal (a centroid), or nullopt when no net signal is left.
std::optional<double> ratio_if_positive(double moment, double signal) {
  if (!(signal > 0)) return std::nullopt;
  return moment / signal;
}

}  // namespace

Histogram to_histogram(const std::vector<std::uint64_t>& counts, double lsb_s) {
  return {std::vector<double>(counts.begin(), counts.end()), lsb_s};
}

void validate(const EstimatorConfig& c) {
  if (!(c.laser_sigma_s >= 0)) throw std::invalid_argument("laser_sigma_s must be >= 0");
  if (!(c.jitter_sigma_s >= 0)) throw std::invalid_argument("jitter_sigma_s must be >= 0");
  if (!(c.window_sigmas > 0)) throw std::invalid_argument("window_sigmas must be > 0");
}

double echo_sigma_s(const EstimatorConfig& c, double lsb_s) {
  return std::sqrt(c.laser_sigma_s * c.laser_sigma_s + c.jitter_sigma_s * c.jitter_sigma_s +
                   lsb_s * lsb_s / 12.0);
}

std::int64_t window_half_width_bins(const EstimatorConfig& c, double lsb_s) {
  return static_cast<std::int64_t>(std::ceil(c.window_sigmas * echo_sigma_s(c, lsb_s) / lsb_s));
}

std::optional<std::size_t> peak_bin(const std::vector<double>& counts) {
  const auto it = std::max_element(counts.begin(), counts.end());
  if (it == counts.end() || !(*it > 0)) return std::nullopt;
  return static_cast<std::size_t>(it - counts.begin());
}

std::optional<double> estimate_peak(const Histogram& h) {
  check_lsb(h);
  const auto k = peak_bin(h.counts);
  if (!k) return std::nullopt;
  // Ties are common with integer counts; taking the first maximum would bias the
  // estimate early, so tied bins share the estimate: the mean of their centres.
  double sum = 0, tied = 0;
  for (std::size_t i = *k; i < h.counts.size(); ++i)
    if (h.counts[i] == h.counts[*k]) {
      sum += static_cast<double>(i) + 0.5;
      tied += 1;
    }
  return sum / tied * h.lsb_s;
}

std::optional<double> estimate_centroid(const Histogram& h, const EstimatorConfig& config) {
  check_lsb(h);
  validate(config);
  const auto k = peak_bin(h.counts);
  if (!k) return std::nullopt;
  const Window win = window_around(*k, h, config);
  // Background per bin: mean of the bins outside the window. Unlike the median it
  // is unbiased for Poisson counts of any level (the median of low counts is 0),
  // and it is independent of the counts it is subtracted from.
  double total = 0;
  for (double n : h.counts) total += n;
  double in_window = 0;
  for (std::size_t i = win.first; i <= win.last; ++i) in_window += h.counts[i];
  const std::size_t outside = h.counts.size() - win.bins();
  const double background = outside ? (total - in_window) / static_cast<double>(outside) : 0.0;
  double signal = 0, moment = 0;
  for (std::size_t i = win.first; i <= win.last; ++i) {
    const double net = h.counts[i] - background;
    signal += net;
    moment += net * (static_cast<double>(i) + 0.5);
  }
  const auto bins = ratio_if_positive(moment, signal);
  if (!bins) return std::nullopt;
  return *bins * h.lsb_s;
}

std::optional<double> estimate_matched_filter(const Histogram& h, const EstimatorConfig& config) {
  check_lsb(h);
  validate(config);
  if (!peak_bin(h.counts)) return std::nullopt;
  // Expected echo: a Gaussian of the echo sigma sampled at the bin centres, +- 4 sigma.
  const double sigma_bins = echo_sigma_s(config, h.lsb_s) / h.lsb_s;
  // No wider than the histogram itself, however large the jitter.
  const auto n = static_cast<std::int64_t>(h.counts.size());
  const auto half =
      std::min<std::int64_t>(n, static_cast<std::int64_t>(std::ceil(4.0 * sigma_bins)));
  std::vector<double> shape;
  for (std::int64_t j = -half; j <= half; ++j) {
    const double x = static_cast<double>(j) / sigma_bins;
    shape.push_back(std::exp(-0.5 * x * x));
  }
  // corr[k] = sum_j counts[k + j] shape[j], scattered from the non-empty bins
  // only: a wide TDC with few counts costs its counts, not its codes.
  std::vector<double> corr(h.counts.size(), 0.0);
  for (std::int64_t i = 0; i < n; ++i) {
    const double c = h.counts[static_cast<std::size_t>(i)];
    if (c == 0) continue;
    for (std::int64_t j = std::max(-half, i - n + 1); j <= std::min(half, i); ++j)
      corr[static_cast<std::size_t>(i - j)] += c * shape[static_cast<std::size_t>(j + half)];
  }
  const std::size_t k = *peak_bin(corr);
  // Vertex of the parabola through the maximum and its neighbours; none at the edges.
  double offset = 0;
  if (k > 0 && k + 1 < corr.size()) {
    const double left = corr[k - 1], mid = corr[k], right = corr[k + 1];
    const double curvature = left - 2.0 * mid + right;
    if (curvature < 0) offset = std::clamp(0.5 * (left - right) / curvature, -0.5, 0.5);
  }
  return (static_cast<double>(k) + 0.5 + offset) * h.lsb_s;
}

void TimeSums::add(double t) {
  if (!(t >= 0) || !(lsb_s_ > 0)) return;
  // The bin whose edges, computed as the estimator computes them, hold t.
  double k = std::floor(t / lsb_s_);
  if (k * lsb_s_ > t) k -= 1;
  else if ((k + 1) * lsb_s_ <= t) k += 1;
  if (!(k >= 0 && k < static_cast<double>(count.size()))) return;
  sum_[static_cast<std::size_t>(k)] +=
      static_cast<int128>(std::nearbyint(std::ldexp(t, kFractionBits)));
  ++count[static_cast<std::size_t>(k)];
}

void TimeSums::add(const TimeSums& other) {
  for (std::size_t i = 0; i < count.size(); ++i) {
    count[i] += other.count[i];
    sum_[i] += other.sum_[i];
  }
}

void TimeSums::clear() {
  std::fill(sum_.begin(), sum_.end(), 0);
  std::fill(count.begin(), count.end(), 0);
}

double TimeSums::sum_s(std::size_t bin) const {
  return std::ldexp(static_cast<double>(sum_[bin]), -kFractionBits);
}

std::optional<double> estimate_mean_timestamp(const std::vector<double>& times_s,
                                              const Histogram& h, const EstimatorConfig& config) {
  TimeSums sums(h.counts.size(), h.lsb_s);
  for (double t : times_s) sums.add(t);
  return estimate_mean_timestamp(sums, h, config);
}

std::optional<double> estimate_mean_timestamp(const TimeSums& times, const Histogram& h,
                                              const EstimatorConfig& config) {
  check_lsb(h);
  validate(config);
  if (times.count.size() != h.counts.size())
    throw std::invalid_argument("mean_timestamp: time sums and histogram differ in bins");
  const auto k = peak_bin(h.counts);
  if (!k) return std::nullopt;
  const Window win = window_around(*k, h, config);
  const double begin = static_cast<double>(win.first) * h.lsb_s;
  const double end = static_cast<double>(win.last + 1) * h.lsb_s;
  double in_range = 0, inside = 0, sum = 0;
  for (std::size_t i = 0; i < times.count.size(); ++i) {
    in_range += static_cast<double>(times.count[i]);
    if (i >= win.first && i <= win.last) {
      inside += static_cast<double>(times.count[i]);
      sum += times.sum_s(i);
    }
  }
  // As the centroid: a uniform background with the rate of the times outside the
  // window contributes (rate x window length) times centred on the window.
  const double outside_s = h.range_s() - (end - begin);
  const double background = outside_s > 0 ? (in_range - inside) / outside_s * (end - begin) : 0.0;
  return ratio_if_positive(sum - background * 0.5 * (begin + end), inside - background);
}

std::string_view estimator_name(Estimator e) {
  switch (e) {
    case Estimator::peak: return "peak";
    case Estimator::centroid: return "centroid";
    case Estimator::matched_filter: return "matched_filter";
    case Estimator::mean_timestamp: return "mean_timestamp";
    case Estimator::all: return "all";
  }
  return "?";
}

Estimator parse_estimator(std::string_view name) {
  for (Estimator e : {Estimator::peak, Estimator::centroid, Estimator::matched_filter,
                      Estimator::mean_timestamp, Estimator::all})
    if (name == estimator_name(e)) return e;
  throw std::invalid_argument("unknown estimator '" + std::string(name) +
                              "' (peak, centroid, matched_filter, mean_timestamp, all)");
}

std::vector<Estimator> expand(Estimator e) {
  if (e != Estimator::all) return {e};
  return {Estimator::peak, Estimator::centroid, Estimator::matched_filter,
          Estimator::mean_timestamp};
}

std::optional<double> estimate_tof_s(Estimator e, const Histogram& h,
                                     const std::vector<double>& times_s,
                                     const EstimatorConfig& config) {
  TimeSums sums(e == Estimator::mean_timestamp ? h.counts.size() : 0, h.lsb_s);
  for (double t : times_s) sums.add(t);
  return estimate_tof_summed_s(e, h, sums, config);
}

std::optional<double> estimate_tof_summed_s(Estimator e, const Histogram& h, const TimeSums& times,
                                            const EstimatorConfig& config) {
  switch (e) {
    case Estimator::peak: return estimate_peak(h);
    case Estimator::centroid: return estimate_centroid(h, config);
    case Estimator::matched_filter: return estimate_matched_filter(h, config);
    case Estimator::mean_timestamp: return estimate_mean_timestamp(times, h, config);
    case Estimator::all: break;
  }
  throw std::invalid_argument("estimate_tof_s: run each of expand(Estimator::all)");
}

}  // namespace dtof::readout

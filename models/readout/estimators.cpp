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

double echo_shape_sigma_bins(const EstimatorConfig& c, double lsb_s) {
  // A delta-like echo would make the likelihood flat inside its bin: floor it.
  return std::max(std::hypot(c.laser_sigma_s, c.jitter_sigma_s) / lsb_s, 0.05);
}

BinProbability binned_gaussian(double bin, double centre, double sigma) {
  constexpr double kInvSqrt2 = 0.70710678118654752440, kInvSqrt2Pi = 0.39894228040143267794;
  const double a = (bin - centre) / sigma, b = (bin + 1 - centre) / sigma;
  // Each tail from its own erfc, so a bin far out keeps its relative precision.
  double p;
  if (a >= 0) p = 0.5 * (std::erfc(a * kInvSqrt2) - std::erfc(b * kInvSqrt2));
  else if (b <= 0) p = 0.5 * (std::erfc(-b * kInvSqrt2) - std::erfc(-a * kInvSqrt2));
  else p = 1.0 - 0.5 * (std::erfc(-a * kInvSqrt2) + std::erfc(b * kInvSqrt2));
  const double dp = kInvSqrt2Pi * (std::exp(-0.5 * a * a) - std::exp(-0.5 * b * b)) / sigma;
  return {p, dp};
}

namespace {

// Bin of the maximum of the cross-correlation with the echo's shape (a
// Gaussian of the echo sigma, +- 4 sigma): where the echo is, robust to a
// lone high bin of background.
std::size_t correlation_peak_bin(const Histogram& h, const EstimatorConfig& config) {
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
  return *peak_bin(corr);
}

// Root of a continuous f on [lo, hi] with f(lo) > 0 > f(hi) (Brent's method:
// inverse quadratic interpolation and secant steps, bisection when they stall).
template <class F>
double brent_root(F f, double lo, double hi, double flo, double fhi, double tol) {
  double a = lo, b = hi, fa = flo, fb = fhi, c = a, fc = fa, d = b - a, e = d;
  for (int iter = 0; iter < 100; ++iter) {
    if ((fb > 0) == (fc > 0)) {
      c = a;
      fc = fa;
      d = e = b - a;
    }
    if (std::fabs(fc) < std::fabs(fb)) {
      a = b;
      b = c;
      c = a;
      fa = fb;
      fb = fc;
      fc = fa;
    }
    const double m = 0.5 * (c - b);
    if (std::fabs(m) <= tol || fb == 0) return b;
    if (std::fabs(e) >= tol && std::fabs(fa) > std::fabs(fb)) {
      double p, q;
      const double s = fb / fa;
      if (a == c) {
        p = 2 * m * s;
        q = 1 - s;
      } else {
        const double r = fb / fc, t = fa / fc;
        p = s * (2 * m * t * (t - r) - (b - a) * (r - 1));
        q = (t - 1) * (r - 1) * (s - 1);
      }
      if (p > 0) q = -q;
      else p = -p;
      if (2 * p < std::min(3 * m * q - std::fabs(tol * q), std::fabs(e * q))) {
        e = d;
        d = p / q;
      } else {
        d = e = m;
      }
    } else {
      d = e = m;
    }
    a = b;
    fa = fb;
    b += std::fabs(d) > tol ? d : (m > 0 ? tol : -tol);
    fb = f(b);
  }
  return b;
}

}  // namespace

std::optional<double> estimate_matched_filter(const Histogram& h, const EstimatorConfig& config) {
  check_lsb(h);
  validate(config);
  if (!peak_bin(h.counts)) return std::nullopt;
  const std::size_t k = correlation_peak_bin(h, config);
  const Window win = window_around(k, h, config);
  // Signal and flat background as the centroid estimates them; only their
  // ratio r = b / s enters the likelihood. No net signal: r large, and the
  // filter becomes the plain correlation with the echo's shape.
  double total = 0, in_window = 0;
  for (double n : h.counts) total += n;
  for (std::size_t i = win.first; i <= win.last; ++i) in_window += h.counts[i];
  const std::size_t outside = h.counts.size() - win.bins();
  const double background = outside ? (total - in_window) / static_cast<double>(outside) : 0.0;
  const double signal = in_window - background * static_cast<double>(win.bins());
  const double r = signal > 0 ? std::clamp(background / signal, 1e-12, 1e12) : 1e12;
  const double sigma = echo_shape_sigma_bins(config, h.lsb_s);
  // Score of the Poisson log-likelihood sum_i n_i log(p_i(tau) + r) over the
  // window: the weights log(1 + p_i / r) are the matched filter of photon
  // counts (the Gaussian-shaped one is optimal for additive noise only, and
  // spreads 24 % wider than this one without background). The expected-count
  // term is constant in tau (the echo's p_i sum to 1 on an unbounded axis), so
  // a window cut by the histogram's edge does not pull the estimate.
  const auto score = [&](double tau) {
    double u = 0;
    for (std::size_t i = win.first; i <= win.last; ++i) {
      if (h.counts[i] == 0) continue;
      const BinProbability q = binned_gaussian(static_cast<double>(i), tau, sigma);
      u += h.counts[i] * q.dp / (q.p + r);
    }
    return u;
  };
  // The correlation peak's bin holds the maximum to within a bin; search +- 1.5
  // bins around its centre, which a single-bin histogram hits first.
  const double mid = static_cast<double>(k) + 0.5, lo = mid - 1.5, hi = mid + 1.5;
  const double at_mid = score(mid);
  if (at_mid == 0) return mid * h.lsb_s;
  const double end = at_mid > 0 ? hi : lo, at_end = score(end);
  if ((at_end > 0) == (at_mid > 0)) return end * h.lsb_s;  // the maximum is beyond the search
  const double tau = at_mid > 0 ? brent_root(score, mid, end, at_mid, at_end, 1e-9)
                                : brent_root(score, end, mid, at_end, at_mid, 1e-9);
  return tau * h.lsb_s;
}

std::optional<double> tof_cramer_rao_s(const EchoModel& m) {
  if (!(m.signal > 0) || !(m.background_per_bin >= 0) || !(m.lsb_s > 0) || m.bins == 0)
    return std::nullopt;
  const double sigma = echo_shape_sigma_bins(m.shape, m.lsb_s), tau = m.tof_s / m.lsb_s;
  // Fisher information of Poisson counts of mean s p_i(tau) + b: sum (s dp_i)^2 / mean.
  double information = 0;
  for (std::size_t i = 0; i < m.bins; ++i) {
    const BinProbability q = binned_gaussian(static_cast<double>(i), tau, sigma);
    const double mean = m.signal * q.p + m.background_per_bin;
    if (mean > 0) information += m.signal * m.signal * q.dp * q.dp / mean;
  }
  if (!(information > 0)) return std::nullopt;
  return m.lsb_s / std::sqrt(information);
}

void TimeSums::add(double t) {
  t += shift_s_;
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

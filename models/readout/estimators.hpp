// Time-of-flight estimators on one measurement: a TDC histogram of many shots
// (code k covers [k lsb, (k+1) lsb)) and, optionally, the measured time of each
// histogrammed shot. Every estimator returns seconds, or nullopt when there is
// nothing to estimate from; never NaN. See docs/readout.md.
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string_view>
#include <vector>

namespace dtof::readout {

// Counts per TDC code as doubles, so a pile-up-corrected histogram fits too.
struct Histogram {
  std::vector<double> counts;
  double lsb_s = 0;
  double range_s() const { return lsb_s * static_cast<double>(counts.size()); }
};

Histogram to_histogram(const std::vector<std::uint64_t>& counts, double lsb_s);

struct EstimatorConfig {
  double laser_sigma_s = 0;   // rms width of the echo pulse
  double jitter_sigma_s = 0;  // rms timing jitter (TDC and set-up)
  double window_sigmas = 4;   // half-width of the centroid / timestamp window, in echo sigmas
};

// Throws std::invalid_argument naming the field.
void validate(const EstimatorConfig& config);

// Expected rms width of an echo in the histogram: laser, jitter and quantisation.
double echo_sigma_s(const EstimatorConfig& config, double lsb_s);
// W: the window is the peak bin +- W bins; W = ceil(window_sigmas * echo sigma / lsb).
std::int64_t window_half_width_bins(const EstimatorConfig& config, double lsb_s);

// Index of the highest bin (the first one on a tie), nullopt if no bin is > 0.
std::optional<std::size_t> peak_bin(const std::vector<double>& counts);

// Centre of the highest bin; the mean of their centres if several bins tie.
std::optional<double> estimate_peak(const Histogram& h);
// Background (mean of the bins outside the window) subtracted, centroid over the
// window around the peak bin.
std::optional<double> estimate_centroid(const Histogram& h, const EstimatorConfig& config);
// Poisson maximum likelihood of the echo's position: the histogram's counts in
// the window around the echo (the cross-correlation peak with a Gaussian of
// echo_sigma_s) fitted by a binned Gaussian of the laser and jitter on the flat
// background estimated as the centroid does. See docs/readout.md.
std::optional<double> estimate_matched_filter(const Histogram& h, const EstimatorConfig& config);

// The echo model of the matched filter and of the bound: a Gaussian of the
// laser and jitter (floored at 0.05 bin), sigma in bins; the binning is the quantisation.
double echo_shape_sigma_bins(const EstimatorConfig& config, double lsb_s);
// The probability p that an echo centred at `centre` falls in [bin, bin + 1)
// (all in bins), and dp / d centre.
struct BinProbability {
  double p, dp;
};
BinProbability binned_gaussian(double bin, double centre, double sigma);

// One measurement as the Cramer-Rao bound sees it: Poisson counts per bin of
// mean signal p_i(tof) + background_per_bin, the echo's shape from `shape`.
struct EchoModel {
  double signal = 0;              // echo counts in the histogram
  double background_per_bin = 0;  // flat
  double tof_s = 0;               // the echo's centre in histogram time
  std::size_t bins = 0;
  double lsb_s = 0;
  EstimatorConfig shape;
};
// The smallest standard deviation an unbiased estimator of tof_s can have on
// such a measurement (signal and background known), or nullopt without signal.
std::optional<double> tof_cramer_rao_s(const EchoModel& model);
// Mean of the measured times inside the window around the histogram's peak bin,
// with the background estimated from the times outside the window subtracted.
// times_s: the measured times of the histogrammed shots (times outside
// [0, h.range_s()) are ignored).
std::optional<double> estimate_mean_timestamp(const std::vector<double>& times_s,
                                              const Histogram& h, const EstimatorConfig& config);

// The measured times summed per nominal bin [k lsb, (k + 1) lsb): all that the
// mean-timestamp estimator needs, 24 bytes per bin whatever the shot count.
// The sums are fixed point (2^-80 s, below a double's round-off for any time
// above 4 ns) in 128 bits, so partial sums (the workers of `run -j`) merge
// exactly, in any grouping.
struct TimeSums {
  std::vector<std::uint64_t> count;
  // shift_s is added to every time first: it takes a TDC's times into the
  // histogram's frame (half an LSB when the TDC rounds).
  TimeSums(std::size_t bins = 0, double lsb_s = 0, double shift_s = 0)
      : count(bins, 0), sum_(bins, 0), lsb_s_(lsb_s), shift_s_(shift_s) {}
  void add(double t);  // times outside [0, bins x lsb) are ignored, as by the estimator
  void add(const TimeSums& other);  // the same bins
  void clear();
  double sum_s(std::size_t bin) const;

  __extension__ using int128 = __int128;
  static constexpr int kFractionBits = 80;

 private:
  std::vector<int128> sum_;
  double lsb_s_, shift_s_;
};
std::optional<double> estimate_mean_timestamp(const TimeSums& times, const Histogram& h,
                                              const EstimatorConfig& config);

enum class Estimator { peak, centroid, matched_filter, mean_timestamp, all };

std::string_view estimator_name(Estimator e);
// "peak", "centroid", "matched_filter", "mean_timestamp", "all"; throws
// std::invalid_argument listing the valid names.
Estimator parse_estimator(std::string_view name);
// The estimators `e` stands for: all four for Estimator::all, else {e}.
std::vector<Estimator> expand(Estimator e);

// One estimator (not `all`: throws std::invalid_argument) on one measurement.
std::optional<double> estimate_tof_s(Estimator e, const Histogram& h,
                                     const std::vector<double>& times_s,
                                     const EstimatorConfig& config);
// The same with the measured times summed per bin.
std::optional<double> estimate_tof_summed_s(Estimator e, const Histogram& h, const TimeSums& times,
                                            const EstimatorConfig& config);

}  // namespace dtof::readout

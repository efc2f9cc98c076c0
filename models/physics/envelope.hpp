// Normalised laser power envelope: a probability density over time relative to
// the envelope origin (the peak for the analytic shapes, t = 0 of a CSV file).
// Echo photons are sampled exactly through its inverse CDF.
#pragma once

#include <vector>

namespace dtof::phys {

enum class PulseShape { gaussian, rectangular, file };

// What the envelope is made from.
struct EnvelopeParams {
  PulseShape shape = PulseShape::gaussian;
  double fwhm_s = 250e-12;  // gaussian, rectangular
  // shape == file: time [s] relative to the envelope origin, power in arbitrary
  // units (normalised here).
  std::vector<double> file_time_s, file_power;
};

class Envelope {
 public:
  explicit Envelope(const EnvelopeParams& pulse);

  double cdf(double t) const;                // P(T <= t)
  double quantile(double p) const;           // inverse of cdf, p in (0, 1)
  double sigma_s() const { return sigma_; }  // standard deviation of the shape
  double peak_density() const;               // the density's maximum, 1/s (peak power / energy)

 private:
  PulseShape shape_;
  double width_ = 0;  // gaussian: sigma; rectangular: full width
  // File shape: piecewise-linear density on knots t_, cumulative area at knots.
  std::vector<double> t_, p_, cum_;
  double sigma_ = 0;
};

}  // namespace dtof::phys

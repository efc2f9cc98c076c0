#include "physics/envelope.hpp"

#include <algorithm>
#include <boost/math/special_functions/erf.hpp>
#include <cmath>
#include <stdexcept>

#include "physics/constants.hpp"

namespace dtof::phys {

Envelope::Envelope(const EnvelopeParams& pulse) : shape_(pulse.shape) {
  switch (shape_) {
    case PulseShape::gaussian:
      width_ = pulse.fwhm_s / kFwhmPerSigma;
      sigma_ = width_;
      break;
    case PulseShape::rectangular:
      width_ = pulse.fwhm_s;
      sigma_ = width_ / std::sqrt(12.0);
      break;
    case PulseShape::file: {
      t_ = pulse.file_time_s;
      p_ = pulse.file_power;
      if (t_.size() < 2 || t_.size() != p_.size())
        throw std::invalid_argument("envelope: need at least 2 (time, power) samples");
      cum_.assign(t_.size(), 0.0);
      // Moments in units u = (t - t_front) / span on [0, 1], so that no square
      // of a time overflows (an envelope may lie at 1e200 s).
      const double span = t_.back() - t_.front();
      double m1 = 0, m2 = 0;
      for (std::size_t i = 1; i < t_.size(); ++i) {
        const double h = t_[i] - t_[i - 1], a = p_[i - 1], b = p_[i];
        const double u0 = (t_[i - 1] - t_.front()) / span, u1 = (t_[i] - t_.front()) / span;
        cum_[i] = cum_[i - 1] + 0.5 * h * (a + b);
        // moments of the linear piece a + (b - a) s / h on [u0, u1], times span
        m1 += h * (a * (2 * u0 + u1) + b * (u0 + 2 * u1)) / 6.0;
        m2 += h *
              (a * (3 * u0 * u0 + 2 * u0 * u1 + u1 * u1) +
               b * (u0 * u0 + 2 * u0 * u1 + 3 * u1 * u1)) /
              12.0;
      }
      const double area = cum_.back();
      if (!(area > 0) || !std::isfinite(area) || !std::isfinite(span))
        throw std::invalid_argument("envelope: the area and span must be finite and > 0");
      for (double& c : cum_) c /= area;
      for (double& p : p_) p /= area;
      const double mean_u = m1 / area;
      sigma_ = span * std::sqrt(std::max(0.0, m2 / area - mean_u * mean_u));
      break;
    }
  }
}

double Envelope::cdf(double t) const {
  switch (shape_) {
    case PulseShape::gaussian: return 0.5 * std::erfc(-t / (width_ * std::sqrt(2.0)));
    case PulseShape::rectangular: return std::clamp(t / width_ + 0.5, 0.0, 1.0);
    case PulseShape::file: {
      if (t <= t_.front()) return 0.0;
      if (t >= t_.back()) return 1.0;
      const std::size_t i = std::upper_bound(t_.begin(), t_.end(), t) - t_.begin();
      const double s = t - t_[i - 1], h = t_[i] - t_[i - 1];
      const double a = p_[i - 1], slope = (p_[i] - a) / h;
      return std::min(1.0, cum_[i - 1] + s * (a + 0.5 * slope * s));
    }
  }
  return 0.0;
}

double Envelope::peak_density() const {
  switch (shape_) {
    case PulseShape::gaussian: return 1.0 / (width_ * std::sqrt(2.0 * kPi));
    case PulseShape::rectangular: return 1.0 / width_;
    case PulseShape::file: return *std::max_element(p_.begin(), p_.end());
  }
  return 0.0;
}

double Envelope::quantile(double p) const {
  switch (shape_) {
    case PulseShape::gaussian: return -width_ * std::sqrt(2.0) * boost::math::erfc_inv(2.0 * p);
    case PulseShape::rectangular: return (p - 0.5) * width_;
    case PulseShape::file: {
      // Find the piece, then solve a + slope s / 2 = (p - cum) / s for s exactly.
      std::size_t i = std::upper_bound(cum_.begin(), cum_.end(), p) - cum_.begin();
      i = std::clamp<std::size_t>(i, 1, t_.size() - 1);
      const double h = t_[i] - t_[i - 1], a = p_[i - 1], slope = (p_[i] - a) / h;
      const double r = p - cum_[i - 1];
      // slope/2 s^2 + a s - r = 0, in the form that has no cancellation.
      const double den = a + std::sqrt(std::max(0.0, a * a + 2.0 * slope * r));
      const double s = den > 0 ? 2.0 * r / den : 0.0;
      return t_[i - 1] + std::clamp(s, 0.0, h);
    }
  }
  return 0.0;
}

}  // namespace dtof::phys

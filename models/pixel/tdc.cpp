#include "pixel/tdc.hpp"

#include <cmath>
#include <stdexcept>

namespace dtof::pixel {

TdcKernel::TdcKernel(TdcConfig config) : cfg_(config) {
  if (!(cfg_.lsb_s > 0)) throw std::invalid_argument("tdc: lsb_s must be > 0");
  if (cfg_.bits < 1 || cfg_.bits > 24) throw std::invalid_argument("tdc: bits must be in 1..24");
  if (!(cfg_.jitter_sigma_s >= 0)) throw std::invalid_argument("tdc: jitter_sigma_s must be >= 0");
}

TdcSample TdcKernel::convert(double stop_s, const rng::StreamKey& shot_key) const {
  TdcSample s;
  if (!std::isfinite(stop_s)) return s;
  s.trigger_s = s.measured_s = stop_s;
  if (cfg_.jitter_sigma_s > 0) {
    rng::StreamKey k = shot_key;
    k.purpose = rng::Purpose::tdc_jitter;
    rng::Rng rng(k.hash());
    s.measured_s += cfg_.jitter_sigma_s * rng.normal();
  }
  const double code = std::floor(s.measured_s / cfg_.lsb_s);
  if (code < 0) {
    s.kind = TdcSample::Kind::underflow;
  } else if (code >= static_cast<double>(cfg_.codes())) {
    s.kind = TdcSample::Kind::overflow;
  } else {
    s.kind = TdcSample::Kind::code;
    s.code = static_cast<std::int64_t>(code);
  }
  return s;
}

}  // namespace dtof::pixel

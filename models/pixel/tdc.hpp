// TDC kernel: started by the laser fire, stopped by the first trigger; Gaussian
// jitter on the stop time, then quantisation to LSB codes over 2^bits codes.
#pragma once

#include <cstdint>

#include "physics/random.hpp"

namespace dtof::pixel {

struct TdcConfig {
  double lsb_s = 250e-12;
  int bits = 8;
  double jitter_sigma_s = 0;
  std::int64_t codes() const { return std::int64_t{1} << bits; }
  double range_s() const { return lsb_s * static_cast<double>(codes()); }
};

struct TdcSample {
  enum class Kind { no_stop, code, overflow, underflow };
  Kind kind = Kind::no_stop;
  std::int64_t code = -1;
  double trigger_s = 0;   // time of the stopping trigger
  double measured_s = 0;  // trigger time plus jitter, before quantisation
};

class TdcKernel {
 public:
  explicit TdcKernel(TdcConfig config);
  const TdcConfig& config() const { return cfg_; }
  // stop_s: time of the first trigger after the laser fire, or kNever.
  TdcSample convert(double stop_s, const rng::StreamKey& shot_key) const;

 private:
  TdcConfig cfg_;
};

}  // namespace dtof::pixel

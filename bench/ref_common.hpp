// What the bare references (ref_loop.cpp, ref_systemc.cpp) share: the Fig. 15
// pixel's numbers (stimuli/tontini2020_fig15.toml), a small RNG, the TDC's
// even/odd code edges and the output format. No dtofsim code.
#pragma once

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>

namespace ref {

constexpr int kSpads = 8;
constexpr double kDeadS = 15e-9;        // active quenching
constexpr double kDcrHz = 6.8e3;        // per SPAD
constexpr double kPulseS = 1e-9;        // OR-tree monostable pulse
constexpr double kMinPulseS = 200e-12;  // OR-tree bandwidth limits
constexpr double kMinGapS = 200e-12;
constexpr double kLatencyS = kMinPulseS + kMinGapS;
constexpr double kCoincWindowS = 2.3e-9;  // N = 2, time stamp of the first edge
constexpr double kLsbS = 250e-12;
constexpr int kCodes = 256;
constexpr double kWindowS = kLsbS * kCodes;
constexpr double kDnlEven = 0.1;  // even codes 1.1 LSB, odd 0.9
constexpr double kFwhmPerSigma = 2.3548200450309493;
constexpr double kJitterSigmaS = 1500e-12 / kFwhmPerSigma;
constexpr double kLaserSigmaS = 250e-12 / kFwhmPerSigma;
// `dtofsim budget stimuli/tontini2020_fig15.toml --json`
constexpr double kSignalPerPulse = 0.10378317228587017;
constexpr double kTofS = 1.2675435617529778e-08;

// xoshiro256** seeded by splitmix64; a UniformRandomBitGenerator for <random>.
class Xoshiro {
 public:
  using result_type = std::uint64_t;
  explicit Xoshiro(std::uint64_t seed) {
    for (auto& s : s_) {
      std::uint64_t z = (seed += 0x9E3779B97F4A7C15ULL);
      z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
      z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
      s = z ^ (z >> 31);
    }
  }
  static constexpr result_type min() { return 0; }
  static constexpr result_type max() { return ~result_type{0}; }
  result_type operator()() {
    const std::uint64_t r = rotl(s_[1] * 5, 7) * 9, t = s_[1] << 17;
    s_[2] ^= s_[0];
    s_[3] ^= s_[1];
    s_[1] ^= s_[2];
    s_[0] ^= s_[3];
    s_[2] ^= t;
    s_[3] = rotl(s_[3], 45);
    return r;
  }
  double uniform() { return (static_cast<double>((*this)() >> 11) + 1.0) * 0x1.0p-53; }  // (0, 1]
  double exponential() { return -std::log(uniform()); }

 private:
  static std::uint64_t rotl(std::uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }
  std::uint64_t s_[4];
};

// Code of a measured time in LSB: code k covers [k, k + 1) shifted by the
// even/odd DNL (odd codes start 0.1 LSB late); -1 below the range, kCodes beyond.
inline int tdc_code(double t_lsb) {
  if (t_lsb < 0) return -1;
  if (t_lsb >= kCodes) return kCodes;
  int k = static_cast<int>(std::floor(t_lsb));
  if (k % 2 == 1 && t_lsb - k < kDnlEven) --k;
  return k;
}

// Histogram as "code,count" on stdout; the fractions on stderr.
inline void report(long long shots, long long stopped, long long detections, long long triggers,
                   const long long* histogram) {
  std::printf("code,count\n");
  for (int k = 0; k < kCodes; ++k) std::printf("%d,%lld\n", k, histogram[k]);
  std::fprintf(stderr, "detected_fraction %.6f detections_per_shot %.4f triggers_per_shot %.5f\n",
               static_cast<double>(stopped) / shots, static_cast<double>(detections) / shots,
               static_cast<double>(triggers) / shots);
}

}  // namespace ref

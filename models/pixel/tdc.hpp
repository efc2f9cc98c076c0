// TDC kernel: started by the laser fire, stopped by the first trigger (a
// first-event TDC: every trigger of the shot is offered, the first stops); Gaussian
// jitter (and a fixed offset) on the stop time, then quantisation to 2^bits codes. Non-linearity is
// a table of code edges: code k covers [edge_k, edge_k+1) LSB, from an even/odd systematic, a
// per-code DNL table or a per-code INL table.
#pragma once

#include <cstdint>
#include <limits>
#include <vector>

#include "physics/random.hpp"

namespace dtof::pixel {

// How a measured time becomes a code: floor (code k from k LSB, dtofsim's
// default) or round (code k centred on k LSB, as the seed quantises).
enum class Quantization { floor, round };

struct TdcConfig {
  double lsb_s = 250e-12;
  int bits = 8;
  double jitter_sigma_s = 0;
  std::vector<double> edges_lsb;  // codes + 1 lower edges, ending at codes; empty: ideal
  Quantization quantization = Quantization::floor;
  // A fixed offset of every measured time (an array pixel's skew): the stop
  // is measured this much late; nothing downstream removes it.
  double offset_s = 0;
  // Where code k starts, in LSB: the edges (or k), half an LSB earlier when rounding.
  double code_offset_lsb() const { return quantization == Quantization::round ? -0.5 : 0.0; }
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

// Code edges for the three ways of giving the non-linearity (LSB units). The
// DNL table is renormalised so the codes still span the range exactly.
std::vector<double> edges_from_even_odd(std::int64_t codes, double dnl_even);
std::vector<double> edges_from_dnl(const std::vector<double>& dnl_lsb);
std::vector<double> edges_from_inl(const std::vector<double>& inl_lsb);

class TdcKernel {
 public:
  explicit TdcKernel(TdcConfig config);
  const TdcConfig& config() const { return cfg_; }
  // stop_s: time of the first trigger after the laser fire, or kNever.
  TdcSample convert(double stop_s, const rng::StreamKey& shot_key) const;

  // One shot: start() at the laser fire, then each trigger's time stamp in
  // time order. offer() is true for the one that stops the TDC.
  // (Inline: the shot level offers every OR-tree edge.)
  void start() {
    stop_s_ = std::numeric_limits<double>::infinity();
    offered_ = 0;
  }
  bool offer(double stamp) {
    if (offered_++ > 0) return false;
    stop_s_ = stamp;
    return true;
  }
  double stop_s() const { return stop_s_; }           // the stopping trigger's stamp, or kNever
  std::uint64_t offered() const { return offered_; }  // triggers offered this shot
  // Code of a measured time in LSB units, or -1 below the range / codes() beyond it
  // (rounding: code k covers [edge_k - 1/2, edge_k+1 - 1/2)).
  std::int64_t quantise(double t_lsb) const;

 private:
  TdcConfig cfg_;
  double stop_s_ = std::numeric_limits<double>::infinity();
  std::uint64_t offered_ = 0;
};

}  // namespace dtof::pixel

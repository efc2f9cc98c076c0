// TDC kernel: started by the laser fire, stopped by a trigger; Gaussian jitter (and a
// fixed offset) on the stop time, then quantisation to 2^bits codes. Every trigger of
// the shot is offered; which ones stop it is the mode: the first (first-event TDC,
// the default), each of up to max_events (multi-event TDC, direct histogramming), or
// the last (last-hit: each trigger restarts the conversion). Triggers stamped outside
// the gate are ignored, and so are those within the dead time after a stop (the TDC
// converting). Non-linearity is a table of code edges: code k covers [edge_k, edge_k+1)
// LSB, from an even/odd systematic, a per-code DNL table or a per-code INL table.
#pragma once

#include <cstdint>
#include <limits>
#include <vector>

#include "physics/random.hpp"

namespace dtof::pixel {

// How a measured time becomes a code: floor (code k from k LSB, dtofsim's
// default) or round (code k centred on k LSB, as the seed quantises).
enum class Quantization { floor, round };

enum class TdcMode { first, multi, last };

struct TdcConfig {
  double lsb_s = 250e-12;
  int bits = 8;
  double jitter_sigma_s = 0;
  std::vector<double> edges_lsb;  // codes + 1 lower edges, ending at codes; empty: ideal
  Quantization quantization = Quantization::floor;
  // A fixed offset of every measured time (an array pixel's skew): the stop
  // is measured this much late; nothing downstream removes it.
  double offset_s = 0;
  TdcMode mode = TdcMode::first;
  std::uint64_t max_events = 1;  // stops per shot at most (multi)
  double dead_time_s = 0;        // after a stop, triggers stamped this soon are ignored
  // Triggers stamped in [gate_start_s, gate_stop_s) after the laser fire are seen.
  double gate_start_s = 0, gate_stop_s = std::numeric_limits<double>::infinity();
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
  // stop_s: time of a stopping trigger after the laser fire, or kNever; event:
  // which stop of the shot it is (its own jitter draw; 0 for first and last).
  TdcSample convert(double stop_s, const rng::StreamKey& shot_key, std::uint64_t event = 0) const;

  // One shot: start() at the laser fire, then each trigger's time stamp in
  // time order. offer() is true for each one that stops the TDC (last: each
  // restart). (Inline: the shot level offers every OR-tree edge.)
  void start() {
    stops_.clear();
    offered_ = 0;
  }
  bool offer(double stamp) {
    ++offered_;
    if (cfg_.mode == TdcMode::first && !stops_.empty()) return false;  // the default: fast
    if (stamp < cfg_.gate_start_s || stamp >= cfg_.gate_stop_s) return false;
    if (!stops_.empty() && stamp < stops_.back() + cfg_.dead_time_s) return false;
    if (cfg_.mode == TdcMode::last) stops_.clear();
    if (stops_.size() >= cfg_.max_events) return false;
    stops_.push_back(stamp);
    return true;
  }
  // The latest stop's stamp, or kNever.
  double stop_s() const {
    return stops_.empty() ? std::numeric_limits<double>::infinity() : stops_.back();
  }
  // The stops of the shot so far in time order (last: the latest alone).
  const std::vector<double>& stops() const { return stops_; }
  std::uint64_t offered() const { return offered_; }  // triggers offered this shot
  // Code of a measured time in LSB units, or -1 below the range / codes() beyond it
  // (rounding: code k covers [edge_k - 1/2, edge_k+1 - 1/2)).
  std::int64_t quantise(double t_lsb) const;

 private:
  TdcConfig cfg_;
  std::vector<double> stops_;
  std::uint64_t offered_ = 0;
};

}  // namespace dtof::pixel

// OR-tree kernel: each SPAD firing becomes a monostable pulse of width
// pulse_width (delayed by the input's skew); the tree outputs the OR. Pulses that
// overlap merge (a lost count). The bandwidth limit: a gap shorter than min_gap
// cannot pass (the pulses around it merge), then a pulse shorter than min_pulse
// cannot pass (it is suppressed). Deciding both takes min_pulse + min_gap, so the
// output lags the ideal OR by that latency; decisions are causal, which is what
// lets the pin-level module use this same kernel edge by edge. All its times
// (configuration included) are resolved to the 1 fs grid (timegrid.hpp).
#pragma once

#include <algorithm>
#include <cstdint>
#include <vector>

#include "pixel/timegrid.hpp"

namespace dtof::pixel {

struct OrTreeConfig {
  double pulse_width_s = 1e-12;
  double min_pulse_s = 0;
  double min_gap_s = 0;
  std::vector<double> skew_s;  // per input, >= 0; missing inputs have none
  double latency_s() const { return min_pulse_s + min_gap_s; }
  double skew(int input) const {
    return input < static_cast<int>(skew_s.size()) ? skew_s[static_cast<std::size_t>(input)] : 0.0;
  }
};

struct Edge {
  double t;
  bool rising;
};

// inputs = pulses + merged + suppressed: every input that is not an output
// pulse of its own is a lost count.
struct OrTreeCounts {
  std::uint64_t inputs = 0, pulses = 0;
  std::uint64_t merged = 0;      // inputs absorbed into another input's output pulse
  std::uint64_t suppressed = 0;  // inputs of pulses too short to pass
};

class OrTreeKernel {
 public:
  explicit OrTreeKernel(OrTreeConfig config);
  const OrTreeConfig& config() const { return cfg_; }  // as resolved to the grid
  void reset();

  // When a firing of input `input` at t (on the grid, as every detection is)
  // reaches the tree: its skew later, on the grid; without a skew t itself
  // (on_grid(t) == t). (Inline: the shot level calls it once per detection.)
  double arrival(int input, double t) const {
    const double skew = cfg_.skew(input);
    return skew == 0 ? t : on_grid(t + skew);
  }
  // A monostable pulse starting at s (already skewed; s non-decreasing).
  // Appends the output edges that became certain; all at or after s.
  void push(double s, std::vector<Edge>& out);
  // Time passes to `now` with no input: closes the open pulse once its gap is
  // long enough. Call before every push, and at deadline().
  void advance(double now, std::vector<Edge>& out);
  // When the open pulse will be closed if no input comes (kNever if none).
  double deadline() const;
  void flush(std::vector<Edge>& out);  // end of the window: close what is open

  const OrTreeCounts& counts() const { return counts_; }

  // The shortest time between the rising edges of two output pulses: a pulse
  // passes only if it lasts at least max(pulse_width, min_pulse) (merging
  // stretches a pulse, never shortens it), and the next one starts no earlier
  // than min_gap after it ends; the latency delays every edge alike.
  double min_rise_spacing_s() const {
    return std::max(cfg_.pulse_width_s, cfg_.min_pulse_s) + cfg_.min_gap_s;
  }

 private:
  void close(std::vector<Edge>& out);
  OrTreeConfig cfg_;
  bool open_ = false, rise_emitted_ = false;
  double start_ = 0, end_ = 0;  // the open (merged) ideal pulse [start_, end_)
  std::uint64_t members_ = 0;   // inputs in the open pulse
  OrTreeCounts counts_;
};

}  // namespace dtof::pixel

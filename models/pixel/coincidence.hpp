// Rolling-window coincidence kernel: fires on every OR-tree rising edge that
// completes N edges within the trailing window (the edge N-1 places back is no
// more than `window` earlier). The time stamp is that first edge or this (last)
// one. The window starts empty at each observation window: the logic is gated
// with the TDC.
#pragma once

#include <cstdint>
#include <deque>

#include "scene/scene.hpp"

namespace dtof::pixel {

enum class Timestamp { first, last };

struct CoincidenceConfig {
  int photons = 2;  // N >= 2 (N = 1 elaborates no coincidence block)
  double window_s = 2.3e-9;
  Timestamp timestamp = Timestamp::first;
};

// Whether N edges can ever fall within the window when successive edges are at
// least min_spacing_s apart (OrTreeKernel::min_rise_spacing_s): the N-th edge
// comes (N - 1) spacings after the first at the earliest.
inline bool can_fire(const CoincidenceConfig& c, double min_spacing_s) {
  return (c.photons - 1) * min_spacing_s <= c.window_s;
}

class CoincidenceKernel {
 public:
  explicit CoincidenceKernel(CoincidenceConfig config);
  const CoincidenceConfig& config() const { return cfg_; }
  void reset();
  // A rising edge at t (non-decreasing). Returns true and sets *stamp if it fires.
  bool push(double t, double* stamp);
  std::uint64_t triggers() const { return triggers_; }
  // Edges of the last N within the window that ends at the last edge.
  int in_window() const;

 private:
  CoincidenceConfig cfg_;
  std::deque<double> recent_;  // edges within the window, at most N
  std::uint64_t triggers_ = 0;
};

}  // namespace dtof::pixel

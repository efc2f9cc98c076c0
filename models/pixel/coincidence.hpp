// Rolling-window coincidence kernel: fires on every OR-tree rising edge that
// completes N edges within the trailing window (the edge N-1 places back is no
// more than `window` earlier). The time stamp is that first edge or this (last)
// one. The window starts empty at each observation window: the logic is gated
// with the TDC.
//
// For waveforms the kernel also keeps the rolling count: the OR-tree rising
// edges inside the window at each instant. An edge counts from its own time
// until edge + window (inclusive, as in the trigger rule), so the count rises
// at edges and decays, one grid instant after edge + window, as edges leave.
#pragma once

#include <cstdint>
#include <utility>
#include <vector>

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
  // The rolling count is for waveforms only; without it (off) push decides the
  // same triggers and count() stays 0. On by default.
  void keep_count(bool on) { keep_count_ = on; }
  void reset();
  // A rising edge at t (non-decreasing). Returns true and sets *stamp if it fires.
  bool push(double t, double* stamp);
  std::uint64_t triggers() const { return triggers_; }

  // The rolling count of edges in the window, as of the last push or advance.
  int count() const { return static_cast<int>(leaves_.size() - first_leave_); }
  // When the oldest counted edge leaves the window (kNever if none).
  double next_leave() const;
  // Time passes to `now` (non-decreasing, before each push): edges that left
  // the window by then are dropped, each drop appended as (time, count after).
  void advance(double now, std::vector<std::pair<double, int>>& changes);

 private:
  CoincidenceConfig cfg_;
  void drop_leaves_before(double t);
  // The last N edges, a ring: recent_[next_recent_] is the oldest once full.
  std::vector<double> recent_;
  std::size_t next_recent_ = 0;
  // When each edge still inside the window leaves it (computed once per edge:
  // two grid roundings), oldest from first_leave_; the vector is emptied when
  // the window is.
  std::vector<double> leaves_;
  std::size_t first_leave_ = 0;
  std::uint64_t triggers_ = 0;
  bool keep_count_ = true;
};

}  // namespace dtof::pixel

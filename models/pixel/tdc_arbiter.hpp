// Kernel of a TDC shared by a group of pixels (pure C++): first come first
// served arbitration of the pixels' triggers in one shot.
#pragma once

#include <cstdint>
#include <vector>

#include "pixel/photon_source.hpp"

namespace dtof::pixel {

// The arbitration: the earliest trigger wins, by the time it is recognised
// (a coincidence's last edge), the lower address on a tie, whatever order the
// pixels offer their triggers in; the winner's time stamp stops the TDC.
class TdcArbiter {
 public:
  explicit TdcArbiter(int pixels);
  void start();  // at the laser fire
  void offer(int pixel, double at, double stamp);
  int winner() const { return winner_; }  // -1: no trigger this shot
  double stop_s() const { return stop_s_; }
  std::uint64_t offered(int pixel) const { return offered_[static_cast<std::size_t>(pixel)]; }
  int pixels() const { return static_cast<int>(offered_.size()); }

 private:
  std::vector<std::uint64_t> offered_;  // triggers per pixel this shot
  int winner_ = -1;
  double at_ = kNever, stop_s_ = kNever;
};

}  // namespace dtof::pixel

#include "pixel/tdc_arbiter.hpp"

#include <algorithm>
#include <stdexcept>

namespace dtof::pixel {

TdcArbiter::TdcArbiter(int pixels) : offered_(static_cast<std::size_t>(pixels), 0) {
  if (pixels < 1) throw std::invalid_argument("shared tdc: needs at least one pixel");
}

void TdcArbiter::start() {
  std::fill(offered_.begin(), offered_.end(), 0);
  winner_ = -1;
  at_ = stop_s_ = kNever;
}

void TdcArbiter::offer(int pixel, double at, double stamp) {
  ++offered_[static_cast<std::size_t>(pixel)];
  if (at < at_ || (at == at_ && pixel < winner_)) {
    winner_ = pixel;
    at_ = at;
    stop_s_ = stamp;
  }
}

}  // namespace dtof::pixel

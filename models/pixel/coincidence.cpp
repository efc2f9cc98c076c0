#include "pixel/coincidence.hpp"

#include <stdexcept>

#include "pixel/photon_source.hpp"
#include "pixel/timegrid.hpp"

namespace dtof::pixel {

CoincidenceKernel::CoincidenceKernel(CoincidenceConfig config) : cfg_(config) {
  if (cfg_.photons < 2) throw std::invalid_argument("coincidence: photons must be >= 2");
  if (!(cfg_.window_s >= 0)) throw std::invalid_argument("coincidence: window_s must be >= 0");
}

void CoincidenceKernel::reset() {
  recent_.clear();
  counted_.clear();
  triggers_ = 0;
}

bool CoincidenceKernel::push(double t, double* stamp) {
  while (!counted_.empty() && next_leave() <= t) counted_.pop_front();
  counted_.push_back(t);
  recent_.push_back(t);
  if (recent_.size() > static_cast<std::size_t>(cfg_.photons)) recent_.pop_front();
  if (recent_.size() < static_cast<std::size_t>(cfg_.photons) ||
      t - recent_.front() > cfg_.window_s)
    return false;
  ++triggers_;
  *stamp = cfg_.timestamp == Timestamp::first ? recent_.front() : t;
  return true;
}

double CoincidenceKernel::next_leave() const {
  return counted_.empty() ? kNever : on_grid(on_grid(counted_.front() + cfg_.window_s) + kGridS);
}

void CoincidenceKernel::advance(double now, std::vector<std::pair<double, int>>& changes) {
  while (!counted_.empty() && next_leave() <= now) {
    const double left = next_leave();
    counted_.pop_front();
    changes.emplace_back(left, count());
  }
}

}  // namespace dtof::pixel

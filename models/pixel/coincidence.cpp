#include "pixel/coincidence.hpp"

#include <stdexcept>

namespace dtof::pixel {

CoincidenceKernel::CoincidenceKernel(CoincidenceConfig config) : cfg_(config) {
  if (cfg_.photons < 2) throw std::invalid_argument("coincidence: photons must be >= 2");
  if (!(cfg_.window_s >= 0)) throw std::invalid_argument("coincidence: window_s must be >= 0");
}

void CoincidenceKernel::reset() {
  recent_.clear();
  triggers_ = 0;
}

bool CoincidenceKernel::push(double t, double* stamp) {
  recent_.push_back(t);
  if (recent_.size() > static_cast<std::size_t>(cfg_.photons)) recent_.pop_front();
  if (recent_.size() < static_cast<std::size_t>(cfg_.photons) || t - recent_.front() > cfg_.window_s)
    return false;
  ++triggers_;
  *stamp = cfg_.timestamp == Timestamp::first ? recent_.front() : t;
  return true;
}

int CoincidenceKernel::in_window() const {
  int n = 0;
  for (double e : recent_) n += recent_.back() - e <= cfg_.window_s;
  return n;
}

}  // namespace dtof::pixel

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
  next_recent_ = 0;
  leaves_.clear();
  first_leave_ = 0;
  triggers_ = 0;
}

void CoincidenceKernel::drop_leaves_before(double t) {
  while (first_leave_ < leaves_.size() && leaves_[first_leave_] <= t) ++first_leave_;
  if (first_leave_ == leaves_.size()) {
    leaves_.clear();
    first_leave_ = 0;
  }
}

bool CoincidenceKernel::push(double t, double* stamp) {
  if (keep_count_) {
    drop_leaves_before(t);
    leaves_.push_back(on_grid(on_grid(t + cfg_.window_s) + kGridS));
  }
  const auto n = static_cast<std::size_t>(cfg_.photons);
  if (recent_.size() < n) {
    recent_.push_back(t);
    if (recent_.size() < n) return false;
  } else {
    recent_[next_recent_] = t;
    if (++next_recent_ == n) next_recent_ = 0;
  }
  // The oldest of the last N edges, N - 1 places before t.
  const double first = recent_[next_recent_];
  if (t - first > cfg_.window_s) return false;
  ++triggers_;
  *stamp = cfg_.timestamp == Timestamp::first ? first : t;
  return true;
}

double CoincidenceKernel::next_leave() const {
  return first_leave_ < leaves_.size() ? leaves_[first_leave_] : kNever;
}

void CoincidenceKernel::advance(double now, std::vector<std::pair<double, int>>& changes) {
  while (first_leave_ < leaves_.size() && leaves_[first_leave_] <= now) {
    const double left = leaves_[first_leave_++];
    changes.emplace_back(left, count());
  }
  if (first_leave_ == leaves_.size()) {
    leaves_.clear();
    first_leave_ = 0;
  }
}

}  // namespace dtof::pixel

#include "pixel/or_tree.hpp"

#include <algorithm>
#include <stdexcept>

#include "pixel/photon_source.hpp"
#include "pixel/timegrid.hpp"

namespace dtof::pixel {

OrTreeKernel::OrTreeKernel(OrTreeConfig config) : cfg_(std::move(config)) {
  // Resolved to the 1 fs grid, so every sum below is a grid time again and an
  // output edge is never before the wake-up that decides it.
  cfg_.pulse_width_s = on_grid(cfg_.pulse_width_s);
  cfg_.min_pulse_s = on_grid(cfg_.min_pulse_s);
  cfg_.min_gap_s = on_grid(cfg_.min_gap_s);
  for (double& s : cfg_.skew_s) s = on_grid(s);
  if (!(cfg_.pulse_width_s > 0))
    throw std::invalid_argument("or_tree: pulse_width_s must be >= 1 fs (the time grid)");
  if (!(cfg_.min_pulse_s >= 0) || !(cfg_.min_gap_s >= 0))
    throw std::invalid_argument("or_tree: min_pulse_s and min_gap_s must be >= 0");
  for (double s : cfg_.skew_s)
    if (!(s >= 0)) throw std::invalid_argument("or_tree: skews must be >= 0");
}

void OrTreeKernel::reset() {
  open_ = rise_emitted_ = false;
  members_ = 0;
  counts_ = {};
}

void OrTreeKernel::push(double s, std::vector<Edge>& out) {
  advance(s, out);
  ++counts_.inputs;
  const double end = on_grid(s + cfg_.pulse_width_s);
  if (open_) {  // within the open pulse or its unpassable gap: merge
    end_ = std::max(end_, end);
  } else {
    open_ = true;
    rise_emitted_ = false;
    start_ = s;
    end_ = end;
  }
  ++members_;
  // Long enough to pass whatever follows: the output rise is certain now.
  if (!rise_emitted_ && end_ - start_ >= cfg_.min_pulse_s) {
    out.push_back({on_grid(start_ + cfg_.latency_s()), true});
    rise_emitted_ = true;
  }
}

double OrTreeKernel::deadline() const { return open_ ? on_grid(end_ + cfg_.min_gap_s) : kNever; }

void OrTreeKernel::advance(double now, std::vector<Edge>& out) {
  if (open_ && now >= deadline()) close(out);
}

void OrTreeKernel::flush(std::vector<Edge>& out) {
  if (open_) close(out);
}

void OrTreeKernel::close(std::vector<Edge>& out) {
  open_ = false;
  if (rise_emitted_) {
    out.push_back({on_grid(end_ + cfg_.latency_s()), false});
    ++counts_.pulses;
    counts_.merged += members_ - 1;
  } else {
    counts_.suppressed += members_;
  }
  members_ = 0;
}

}  // namespace dtof::pixel

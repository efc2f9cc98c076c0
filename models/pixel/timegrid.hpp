// Every time that crosses a block boundary lies on the SystemC kernel's 1 fs
// grid, as k * 1e-15 computed in double. sc_time holds exactly these values and
// sc_time::to_seconds() returns exactly them, so a pin-level module that reads a
// time back from the simulation clock gets the very double the shot-level
// kernel used: both levels take the same decisions to the last bit.
#pragma once

#include <cmath>
#include <limits>

namespace dtof::pixel {

inline constexpr double kGridS = 1e-15;

inline double on_grid(double t) { return std::isfinite(t) ? std::round(t / kGridS) * kGridS : t; }

// First on-grid time strictly after x, after 0 and before limit, from a stream's
// raw next_after(x): points that round onto or before x (or onto the laser fire
// at 0) are passed over.
template <class RawNext>
double next_on_grid(double x, double limit, RawNext raw_next) {
  for (double raw = x;;) {
    raw = raw_next(raw);
    if (!std::isfinite(raw)) return raw;
    const double t = on_grid(raw);
    if (t >= limit) return std::numeric_limits<double>::infinity();
    if (t > x && t > 0) return t;
  }
}

}  // namespace dtof::pixel

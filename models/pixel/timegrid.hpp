// Every time that crosses a block boundary lies on the SystemC kernel's 1 fs
// grid, as k * 1e-15 computed in double. sc_time holds exactly these values and
// sc_time::to_seconds() returns exactly them, so a pin-level module that reads a
// time back from the simulation clock gets the very double the shot-level
// kernel used: both levels take the same decisions to the last bit.
#pragma once

#include <cmath>

namespace dtof::pixel {

inline constexpr double kGridS = 1e-15;

inline double on_grid(double t) { return std::isfinite(t) ? std::round(t / kGridS) * kGridS : t; }

}  // namespace dtof::pixel

// Every time that crosses a block boundary lies on the SystemC kernel's 1 fs
// grid, as k * 1e-15 computed in double. sc_time holds exactly these values and
// sc_time::to_seconds() returns exactly them, so a pin-level module that reads a
// time back from the simulation clock gets the very double the shot-level
// kernel used: both levels take the same decisions to the last bit.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>

namespace dtof::pixel {

inline constexpr double kGridS = 1e-15;

// std::nextafter(d, -inf), without the library call for the usual positive d:
// the next double down is one step down of its bit pattern.
inline double below(double d) {
  if (!(d > 0) || !std::isfinite(d))
    return std::nextafter(d, -std::numeric_limits<double>::infinity());
  std::uint64_t bits;
  std::memcpy(&bits, &d, sizeof bits);
  --bits;
  std::memcpy(&d, &bits, sizeof d);
  return d;
}

// std::round (half away from zero) without the library call: below 2^52 the
// fraction x - trunc(x) is exact; above, every double is an integer.
inline double round_half_away(double x) {
  if (!(std::fabs(x) < 0x1p52)) return std::round(x);
  double t = static_cast<double>(static_cast<std::int64_t>(x));
  const double f = x - t;
  if (f >= 0.5) t += 1;
  else if (f <= -0.5) t -= 1;
  return std::copysign(t, x);
}

// The grid index, as round_half_away(t / kGridS) gives it. Fast path: t * 1e15
// (a multiplication, not a division) lies within 4 ulp of t / kGridS, so
// wherever it is farther than 16 ulp from a half-integer, both round to the
// same integer; only near a tie is the division done.
inline double grid_index(double t) {
  const double a = std::fabs(t * 1e15);
  if (a < 0x1p52) {
    const double i = static_cast<double>(static_cast<std::int64_t>(a));
    const double f = a - i;  // exact
    if (std::fabs(f - 0.5) > a * 0x1p-49) return std::copysign(f > 0.5 ? i + 1 : i, t);
  }
  return round_half_away(t / kGridS);
}

inline double on_grid(double t) { return std::isfinite(t) ? grid_index(t) * kGridS : t; }

// The first grid instant at or after t: a wake-up there sees now >= t. A time
// already on the grid is its own ceiling (t / kGridS may be k +- 1 ulp).
inline double grid_ceil(double t) {
  double k = round_half_away(t / kGridS);
  if (k * kGridS < t) k += 1;
  return k * kGridS;
}

// The largest double that on_grid() rounds onto a time <= max(x, 0): every raw
// point up to it is passed over by next_on_grid.
inline double last_raw_at_or_before(double x) {
  if (!(x < 1e15 * kGridS)) return x;  // grid indices beyond exact integer steps: no skip
  double m = std::max(0.0, std::floor(x / kGridS));  // the last grid index <= x (or 0)
  while ((m + 1) * kGridS <= x) m += 1;
  while (m > 0 && m * kGridS > x) m -= 1;
  double c = (m + 0.5) * kGridS;
  while (round_half_away(c / kGridS) > m) c = below(c);
  return c;
}

// First on-grid time strictly after x, after 0 and before limit, from a stream's
// raw next_after(x): points that round onto or before x (or onto the laser fire
// at 0) are passed over. The search restarts after the last raw value that rounds
// there, so a rate of many points per grid step costs a few draws, not one per point.
template <class RawNext>
double next_on_grid(double x, double limit, RawNext raw_next) {
  // Usually the first raw point after x already lies on a later grid step; the
  // skip (every raw point up to it rounds onto or before x) is needed only when
  // it does not, and gives the same answer as starting there.
  double raw = raw_next(x);
  if (!std::isfinite(raw)) return raw;
  double t = on_grid(raw);
  if (t >= limit) return std::numeric_limits<double>::infinity();
  if (t > x && t > 0) return t;
  const double skip_to = last_raw_at_or_before(x);
  for (;;) {
    raw = raw_next(std::max(raw, skip_to));
    if (!std::isfinite(raw)) return raw;
    t = on_grid(raw);
    if (t >= limit) return std::numeric_limits<double>::infinity();
    if (t > x && t > 0) return t;
  }
}

}  // namespace dtof::pixel

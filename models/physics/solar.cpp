#include "physics/solar.hpp"

#include <fmt/format.h>
#include <algorithm>
#include <vector>

#include "physics/constants.hpp"

namespace dtof::phys {

BandIntegral integrate_solar(const Spectrum& sp, double lo, double hi) {
  const auto& x = sp.wavelength_m;
  const auto& y = sp.irradiance_w_m3;
  if (!(lo >= x.front() && hi <= x.back())) {
    // A band wider than the table on both sides, or around a centre inside the
    // table, is the width's fault; else the centre's.
    const double centre = lo + 0.5 * (hi - lo);
    const bool centre_out =
        (lo >= x.front() || hi <= x.back()) && !(centre >= x.front() && centre <= x.back());
    throw BandOutsideSpectrum(
        fmt::format("the filter band [{:.6g} m, {:.6g} m] lies outside the tabulated spectrum "
                    "[{:.6g} m, {:.6g} m]",
                    lo, hi, x.front(), x.back()),
        centre_out);
  }
  auto value_at = [&](double w) {
    const auto it = std::upper_bound(x.begin(), x.end(), w);
    const std::size_t i =
        std::min<std::size_t>(std::max<std::ptrdiff_t>(it - x.begin(), 1), x.size() - 1);
    const double f = (w - x[i - 1]) / (x[i] - x[i - 1]);
    return y[i - 1] + f * (y[i] - y[i - 1]);
  };
  // Breakpoints: band edges plus every tabulated wavelength inside. On each piece
  // E is linear, so E and E*lambda integrate exactly.
  std::vector<double> w{lo};
  for (double xi : x)
    if (xi > lo && xi < hi) w.push_back(xi);
  w.push_back(hi);
  BandIntegral r;
  for (std::size_t i = 1; i < w.size(); ++i) {
    const double a = w[i - 1], b = w[i], ea = value_at(a), eb = value_at(b), h = b - a;
    r.irradiance_w_m2 += 0.5 * h * (ea + eb);
    // integral of a linear E(w) times w over [a, b]
    r.photon_flux_m2 += h * (ea * (2 * a + b) + eb * (a + 2 * b)) / 6.0;
  }
  r.photon_flux_m2 /= kPlanck * kSpeedOfLight;
  return r;
}

}  // namespace dtof::phys

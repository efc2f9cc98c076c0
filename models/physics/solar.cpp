#include "physics/solar.hpp"

#include <algorithm>
#include <filesystem>
#include <fmt/format.h>
#include <fstream>
#include <sstream>
#include <vector>

#include "physics/constants.hpp"

namespace dtof::phys {

namespace {

struct Spectrum {
  std::vector<double> wavelength_m, irradiance_w_m3;  // E_lambda in W m^-2 m^-1
};

Spectrum read_spectrum(const std::string& file, scene::SolarColumn column) {
  // A device or a runaway file fails with a message instead of exhausting memory.
  std::error_code ec;
  if (!std::filesystem::is_regular_file(file, ec) ||
      std::filesystem::file_size(file, ec) > (std::uintmax_t{64} << 20))
    throw scene::SceneError(file, 0, "background.spectrum",
                            "not a regular file of at most 64 MiB");
  std::ifstream in(file);
  if (!in) throw scene::SceneError(file, 0, "background.spectrum", "cannot open the spectrum file");
  const int col = 1 + static_cast<int>(column);  // columns: wavelength, AM0, global, direct
  Spectrum sp;
  std::string line;
  int lineno = 0;
  while (std::getline(in, line)) {
    ++lineno;
    if (line.empty() || !(std::isdigit(static_cast<unsigned char>(line[0])) || line[0] == '.'))
      continue;  // header lines
    std::replace(line.begin(), line.end(), ',', ' ');
    std::istringstream fields(line);
    double v[4];
    for (double& x : v)
      if (!(fields >> x))
        throw scene::SceneError(file, lineno, "background.spectrum", "expected 4 numeric columns");
    const double wl = v[0] * 1e-9, e = v[col] * 1e9;  // nm -> m, W m^-2 nm^-1 -> W m^-3
    if (!sp.wavelength_m.empty() && wl <= sp.wavelength_m.back())
      throw scene::SceneError(file, lineno, "background.spectrum", "wavelengths must increase");
    if (!(e >= 0))
      throw scene::SceneError(file, lineno, "background.spectrum", "negative irradiance");
    sp.wavelength_m.push_back(wl);
    sp.irradiance_w_m3.push_back(e);
  }
  if (sp.wavelength_m.size() < 2)
    throw scene::SceneError(file, 0, "background.spectrum", "fewer than 2 spectrum rows");
  return sp;
}

}  // namespace

BandIntegral integrate_solar(const std::string& file, scene::SolarColumn column, double lo,
                             double hi) {
  const Spectrum sp = read_spectrum(file, column);
  const auto& x = sp.wavelength_m;
  const auto& y = sp.irradiance_w_m3;
  if (!(lo >= x.front() && hi <= x.back())) {
    // A band wider than the table on both sides, or around a centre inside the
    // table, is the width's fault; else the centre's.
    const double centre = lo + 0.5 * (hi - lo);
    const bool centre_out = (lo >= x.front() || hi <= x.back()) &&
                            !(centre >= x.front() && centre <= x.back());
    throw scene::SceneError(
        file, 0, centre_out ? "optics.filter_center" : "optics.filter_fwhm",
        fmt::format("the filter band [{:.6g} m, {:.6g} m] lies outside the tabulated spectrum "
                    "[{:.6g} m, {:.6g} m]",
                    lo, hi, x.front(), x.back()));
  }
  auto value_at = [&](double w) {
    const auto it = std::upper_bound(x.begin(), x.end(), w);
    const std::size_t i = std::min<std::size_t>(std::max<std::ptrdiff_t>(it - x.begin(), 1), x.size() - 1);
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

// Solar background: a tabulated spectrum integrated over the band-pass filter.
#pragma once

#include <stdexcept>
#include <string>
#include <vector>

namespace dtof::phys {

// One column of a solar spectrum (the scene layer reads the file).
struct Spectrum {
  std::vector<double> wavelength_m;     // strictly increasing, at least 2
  std::vector<double> irradiance_w_m3;  // E_lambda in W m^-2 m^-1, >= 0
};

struct BandIntegral {
  double irradiance_w_m2 = 0;  // integral of E_lambda over the band
  double photon_flux_m2 = 0;   // integral of E_lambda * lambda / (h c): photons / (s m^2)
};

// The filter band does not lie inside the tabulated wavelengths.
class BandOutsideSpectrum : public std::domain_error {
 public:
  BandOutsideSpectrum(const std::string& what, bool centre_outside)
      : std::domain_error(what), centre_outside(centre_outside) {}
  // The band's centre lies outside too (else its width is to blame).
  const bool centre_outside;
};

// Integrates the spectrum over [lo, hi] (metres), interpolating linearly
// between the tabulated wavelengths. Throws BandOutsideSpectrum.
BandIntegral integrate_solar(const Spectrum& spectrum, double lo_m, double hi_m);

}  // namespace dtof::phys

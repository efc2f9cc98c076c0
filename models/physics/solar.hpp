// Solar background from the ASTM G173 spectrum integrated over the band-pass filter.
#pragma once

#include <string>

#include "scene/scene.hpp"

namespace dtof::phys {

struct BandIntegral {
  double irradiance_w_m2 = 0;  // integral of E_lambda over the band
  double photon_flux_m2 = 0;   // integral of E_lambda * lambda / (h c): photons / (s m^2)
};

// Integrates the chosen column of the spectrum file over [lo, hi] (metres),
// interpolating linearly between the tabulated wavelengths. Throws
// scene::SceneError naming the file and line for a malformed table.
BandIntegral integrate_solar(const std::string& file, scene::SolarColumn column, double lo_m,
                             double hi_m);

}  // namespace dtof::phys

// The scene converted into the physics layer's parameters.
#include "scene/scene.hpp"

namespace dtof::scene {

phys::BudgetParams budget_params(const Scene& s) {
  phys::BudgetParams p;
  p.wavelength_m = s.emitter.wavelength_m;
  p.pulse_energy_j = s.emitter.pulse_energy_j;
  p.divergence_rad = s.emitter.divergence_rad;
  p.spot = s.emitter.spot;
  p.focal_length_m = s.optics.focal_length_m;
  p.aperture_diameter_m = s.optics.aperture_diameter_m;
  p.transmittance = s.optics.transmittance;
  p.filter_center_m = s.optics.filter_center_m;
  p.filter_fwhm_m = s.optics.filter_fwhm_m;
  p.distance_m = s.target.distance_m;
  p.reflectivity = s.target.reflectivity;
  p.attenuation = s.target.attenuation;
  p.illumination = s.array_pixel.illumination;
  p.area_m2 = s.pixel.area_m2;
  p.fill_factor = s.pixel.fill_factor;
  p.pdp = s.pixel.pdp;
  p.dcr_hz = s.pixel.dcr_hz;
  p.spads = s.pixel.spads;
  p.background = s.background.kind;
  p.irradiance_w_m2 = s.background.irradiance_w_m2;
  p.rate_hz = s.background.rate_hz;
  p.solar_scale = s.background.solar_scale;
  p.spectrum = s.background.spectrum;
  return p;
}

phys::Budget power_budget(const Scene& s) {
  try {
    return phys::compute_budget(budget_params(s));
  } catch (const phys::BandOutsideSpectrum& e) {
    // The message names the spectrum, whose range the filter band misses.
    throw SceneError(s.background.spectrum_file, 0,
                     e.centre_outside ? "optics.filter_center" : "optics.filter_fwhm", e.what());
  }
}

}  // namespace dtof::scene

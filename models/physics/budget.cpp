#include "physics/budget.hpp"

#include <cmath>

#include "physics/constants.hpp"
#include "physics/solar.hpp"

namespace dtof::phys {

double Budget::spad_event_rate_hz() const {
  return (background_detection_rate_hz + dark_count_rate_hz) / spads;
}

std::vector<std::pair<const char*, double>> Budget::fields() const {
  return {{"photon_energy_j", photon_energy_j},
          {"tof_s", tof_s},
          {"f_number", f_number},
          {"signal_energy_per_pulse_j", signal_energy_per_pulse_j},
          {"signal_photons_per_pulse", signal_photons_per_pulse},
          {"signal_detections_per_pulse", signal_detections_per_pulse},
          {"background_power_w", background_power_w},
          {"background_photon_rate_hz", background_photon_rate_hz},
          {"background_detection_rate_hz", background_detection_rate_hz},
          {"dark_count_rate_hz", dark_count_rate_hz}};
}

// tau_opt * rho * FF * A_pix / (F#^2 (4 z^2 + d^2)): common to Eq. 9 and 10.
static double common_factor(const BudgetParams& s) {
  const double z = s.distance_m, d = s.aperture_diameter_m;
  const double fnum = s.focal_length_m / d;
  return s.transmittance * s.reflectivity * s.fill_factor * s.area_m2 /
         (fnum * fnum * (4.0 * z * z + d * d));
}

double signal_transfer(const BudgetParams& s) {
  const double t = std::tan(s.divergence_rad / 2.0);
  const double spot = s.spot == SpotShape::circular ? kPi : 4.0;
  return common_factor(s) / (spot * t * t);
}

double background_transfer(const BudgetParams& s) {
  const double z = s.distance_m;
  return common_factor(s) * z * z;
}

Budget compute_budget(const BudgetParams& s) {
  Budget b;
  b.spads = s.spads;
  b.photon_energy_j = photon_energy_j(s.wavelength_m);
  b.tof_s = 2.0 * s.distance_m / kSpeedOfLight;
  b.f_number = s.focal_length_m / s.aperture_diameter_m;
  // Eq. 9 with the pulse energy in place of the power, or a given attenuation.
  b.signal_energy_per_pulse_j = (s.attenuation > 0 ? s.pulse_energy_j / s.attenuation
                                                   : signal_transfer(s) * s.pulse_energy_j) *
                                s.illumination;
  b.signal_photons_per_pulse = b.signal_energy_per_pulse_j / b.photon_energy_j;
  b.signal_detections_per_pulse = b.signal_photons_per_pulse * s.pdp;
  b.dark_count_rate_hz = s.dcr_hz * s.spads;

  switch (s.background) {
    case BackgroundKind::none: break;
    case BackgroundKind::irradiance:
      b.background_power_w = background_transfer(s) * s.irradiance_w_m2;
      b.background_photon_rate_hz = b.background_power_w / b.photon_energy_j;
      b.background_detection_rate_hz = b.background_photon_rate_hz * s.pdp;
      break;
    case BackgroundKind::solar: {
      // Each wavelength converts to photons with its own photon energy.
      const double lo = s.filter_center_m - s.filter_fwhm_m / 2.0;
      const double hi = s.filter_center_m + s.filter_fwhm_m / 2.0;
      const BandIntegral band = integrate_solar(s.spectrum, lo, hi);
      b.background_power_w = background_transfer(s) * band.irradiance_w_m2 * s.solar_scale;
      b.background_photon_rate_hz = background_transfer(s) * band.photon_flux_m2 * s.solar_scale;
      b.background_detection_rate_hz = b.background_photon_rate_hz * s.pdp;
      break;
    }
    case BackgroundKind::rate:
      // A detected rate given directly: the budget is bypassed.
      b.background_detection_rate_hz = s.rate_hz;
      b.background_photon_rate_hz = s.pdp > 0 ? s.rate_hz / s.pdp : 0.0;
      b.background_power_w = b.background_photon_rate_hz * b.photon_energy_j;
      break;
  }
  return b;
}

}  // namespace dtof::phys

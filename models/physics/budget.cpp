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
static double common_factor(const scene::Scene& s) {
  const double z = s.target.distance_m, d = s.optics.aperture_diameter_m;
  const double fnum = s.optics.focal_length_m / d;
  return s.optics.transmittance * s.target.reflectivity * s.pixel.fill_factor * s.pixel.area_m2 /
         (fnum * fnum * (4.0 * z * z + d * d));
}

double signal_transfer(const scene::Scene& s) {
  const double t = std::tan(s.emitter.divergence_rad / 2.0);
  const double spot = s.emitter.spot == scene::SpotShape::circular ? kPi : 4.0;
  return common_factor(s) / (spot * t * t);
}

double background_transfer(const scene::Scene& s) {
  const double z = s.target.distance_m;
  return common_factor(s) * z * z;
}

Budget compute_budget(const scene::Scene& s) {
  Budget b;
  b.spads = s.pixel.spads;
  b.photon_energy_j = photon_energy_j(s.emitter.wavelength_m);
  b.tof_s = 2.0 * s.target.distance_m / kSpeedOfLight;
  b.f_number = s.optics.focal_length_m / s.optics.aperture_diameter_m;
  // Eq. 9 with the pulse energy in place of the power, or a given attenuation.
  b.signal_energy_per_pulse_j = s.target.attenuation > 0
                                    ? s.emitter.pulse_energy_j / s.target.attenuation
                                    : signal_transfer(s) * s.emitter.pulse_energy_j;
  b.signal_photons_per_pulse = b.signal_energy_per_pulse_j / b.photon_energy_j;
  b.signal_detections_per_pulse = b.signal_photons_per_pulse * s.pixel.pdp;
  b.dark_count_rate_hz = s.pixel.dcr_hz * s.pixel.spads;

  const auto& bg = s.background;
  switch (bg.kind) {
    case scene::BackgroundKind::none:
      break;
    case scene::BackgroundKind::irradiance:
      b.background_power_w = background_transfer(s) * bg.irradiance_w_m2;
      b.background_photon_rate_hz = b.background_power_w / b.photon_energy_j;
      b.background_detection_rate_hz = b.background_photon_rate_hz * s.pixel.pdp;
      break;
    case scene::BackgroundKind::solar: {
      // Each wavelength converts to photons with its own photon energy.
      const double lo = s.optics.filter_center_m - s.optics.filter_fwhm_m / 2.0;
      const double hi = s.optics.filter_center_m + s.optics.filter_fwhm_m / 2.0;
      const BandIntegral band = integrate_solar(bg.spectrum_file, bg.solar, lo, hi);
      b.background_power_w = background_transfer(s) * band.irradiance_w_m2 * bg.solar_scale;
      b.background_photon_rate_hz = background_transfer(s) * band.photon_flux_m2 * bg.solar_scale;
      b.background_detection_rate_hz = b.background_photon_rate_hz * s.pixel.pdp;
      break;
    }
    case scene::BackgroundKind::rate:
      // A detected rate given directly: the budget is bypassed.
      b.background_detection_rate_hz = bg.rate_hz;
      b.background_photon_rate_hz = s.pixel.pdp > 0 ? bg.rate_hz / s.pixel.pdp : 0.0;
      b.background_power_w = b.background_photon_rate_hz * b.photon_energy_j;
      break;
  }
  return b;
}

}  // namespace dtof::phys

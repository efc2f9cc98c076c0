// Optical power budget of one pixel (seed Eq. 1-10) and the rates it implies.
#pragma once

#include <utility>
#include <vector>

#include "physics/solar.hpp"

namespace dtof::phys {

enum class SpotShape { circular, square };
enum class BackgroundKind { none, irradiance, rate, solar };

// What the budget is computed from (the scene layer fills it).
struct BudgetParams {
  double wavelength_m = 0, pulse_energy_j = 0, divergence_rad = 0;  // full angle
  SpotShape spot = SpotShape::circular;
  double focal_length_m = 0, aperture_diameter_m = 0, transmittance = 0;
  double filter_center_m = 0, filter_fwhm_m = 0;
  double distance_m = 0, reflectivity = 0;
  double attenuation = 0;   // > 0: emitted / returned photons, replacing Eq. 9 for the echo
  double illumination = 1;  // the echo's share of the spot's irradiance (an array's pixel)
  double area_m2 = 0, fill_factor = 0, pdp = 0, dcr_hz = 0;  // dcr per SPAD
  int spads = 1;
  BackgroundKind background = BackgroundKind::none;
  double irradiance_w_m2 = 0;  // irradiance: in-band power density on the target
  double rate_hz = 0;          // rate: detected rate per pixel (all SPADs)
  double solar_scale = 1;      // solar: multiplies the spectrum
  Spectrum spectrum;           // solar: the chosen column
};

struct Budget {
  double photon_energy_j = 0;               // at the emitter wavelength
  double tof_s = 0;                         // round trip 2 z / c
  double f_number = 0;                      // f_lens / d_lens
  double signal_energy_per_pulse_j = 0;     // echo energy on the SPAD-active area (Eq. 9)
  double signal_photons_per_pulse = 0;      // impinging on the SPAD-active area of the pixel
  double signal_detections_per_pulse = 0;   // times PDP
  double background_power_w = 0;            // Eq. 10 (or the solar integral), SPAD-active area
  double background_photon_rate_hz = 0;     // pixel total
  double background_detection_rate_hz = 0;  // pixel total, before dead time
  double dark_count_rate_hz = 0;            // pixel total
  // Per-SPAD rate of avalanche-capable events (background detections + dark counts):
  // the rate that the SPAD's dead-time process sees outside the echo.
  double spad_event_rate_hz() const;
  // Every quantity above by its summary.json name ("signal_photons_per_pulse").
  std::vector<std::pair<const char*, double>> fields() const;
  int spads = 1;
};

// Throws BandOutsideSpectrum for a solar background whose filter band is off the spectrum.
Budget compute_budget(const BudgetParams& params);

// Geometric transfer of Eq. 9 and 10 without the source term: multiply by the
// pulse energy (signal) or by the in-band irradiance on the target (background).
double signal_transfer(const BudgetParams& params);
double background_transfer(const BudgetParams& params);

}  // namespace dtof::phys

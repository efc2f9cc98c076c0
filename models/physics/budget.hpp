// Optical power budget of one pixel (seed Eq. 1-10) and the rates it implies.
#pragma once

#include <utility>
#include <vector>

#include "scene/scene.hpp"

namespace dtof::phys {

struct Budget {
  double photon_energy_j = 0;             // at the emitter wavelength
  double tof_s = 0;                       // round trip 2 z / c
  double f_number = 0;                    // f_lens / d_lens
  double signal_energy_per_pulse_j = 0;   // echo energy on the SPAD-active area (Eq. 9)
  double signal_photons_per_pulse = 0;    // impinging on the SPAD-active area of the pixel
  double signal_detections_per_pulse = 0; // times PDP
  double background_power_w = 0;          // Eq. 10 (or the solar integral), SPAD-active area
  double background_photon_rate_hz = 0;   // pixel total
  double background_detection_rate_hz = 0;// pixel total, before dead time
  double dark_count_rate_hz = 0;          // pixel total
  // Per-SPAD rate of avalanche-capable events (background detections + dark counts):
  // the rate that the SPAD's dead-time process sees outside the echo.
  double spad_event_rate_hz() const;
  // Every quantity above by its summary.json name ("signal_photons_per_pulse").
  std::vector<std::pair<const char*, double>> fields() const;
  int spads = 1;
};

Budget compute_budget(const scene::Scene& scene);

// Geometric transfer of Eq. 9 and 10 without the source term: multiply by the
// pulse energy (signal) or by the in-band irradiance on the target (background).
double signal_transfer(const scene::Scene& scene);
double background_transfer(const scene::Scene& scene);

}  // namespace dtof::phys

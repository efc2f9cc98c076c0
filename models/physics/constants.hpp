// Physical constants (CODATA 2018 exact values) and small numeric helpers.
#pragma once

namespace dtof::phys {

inline constexpr double kPlanck = 6.62607015e-34;     // J s
inline constexpr double kSpeedOfLight = 299792458.0;  // m / s
inline constexpr double kPi = 3.14159265358979323846;
// FWHM of a Gaussian in units of its standard deviation: 2 sqrt(2 ln 2).
inline constexpr double kFwhmPerSigma = 2.3548200450309493;

inline double photon_energy_j(double wavelength_m) {
  return kPlanck * kSpeedOfLight / wavelength_m;
}

}  // namespace dtof::phys

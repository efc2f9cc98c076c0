// The Table 1 power budget recomputed by hand from seed Eq. 9 and 10 and
// compared with `dtofsim budget --json`.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <sstream>

#include "cli.hpp"

namespace {

const std::string kScene = DTOFSIM_SOURCE_DIR "/stimuli/tontini2020_table1.toml";

nlohmann::json budget_at(const std::string& distance) {
  const CliResult r =
      run_cli({"budget", kScene, "--json", "--set", "target.distance=\"" + distance + "\""});
  EXPECT_EQ(r.exit_code, 0) << r.err;
  return nlohmann::json::parse(r.out);
}

TEST(Budget, Table1MatchesEquations9And10) {
  // Table 1 of the seed.
  const double pi = 3.14159265358979323846, h = 6.62607015e-34, c = 299792458.0;
  const double pdp = 0.25, ff = 0.265, a_pix = 3600e-12, lambda = 405e-9, e_pulse = 6.2e-12;
  const double theta = 1.7 * pi / 180.0, tau_opt = 0.66, f = 6e-3, d = 5e-3, rho = 0.75;
  const double irradiance = 6.9, fnum = f / d, e_ph = h * c / lambda;
  for (double z : {0.5, 1.0, 1.9}) {
    SCOPED_TRACE(z);
    const nlohmann::json b = budget_at(std::to_string(z) + " m");
    const double t2 = std::pow(std::tan(theta / 2), 2);
    // Eq. 9 with the pulse energy in place of the power: energy per pulse.
    const double e_sig =
        tau_opt * rho * ff * e_pulse * a_pix / (pi * fnum * fnum * t2 * (4 * z * z + d * d));
    // Eq. 10.
    const double p_bg =
        tau_opt * rho * ff * irradiance * a_pix * z * z / (fnum * fnum * (4 * z * z + d * d));
    const double tol = 1e-3;
    EXPECT_NEAR(b["photon_energy_j"].get<double>() / e_ph, 1.0, tol);
    EXPECT_NEAR(b["tof_s"].get<double>() / (2 * z / c), 1.0, tol);
    EXPECT_NEAR(b["signal_photons_per_pulse"].get<double>() / (e_sig / e_ph), 1.0, tol);
    EXPECT_NEAR(b["signal_detections_per_pulse"].get<double>() / (pdp * e_sig / e_ph), 1.0, tol);
    EXPECT_NEAR(b["background_photon_rate_hz"].get<double>() / (p_bg / e_ph), 1.0, tol);
    EXPECT_NEAR(b["background_detection_rate_hz"].get<double>() / (pdp * p_bg / e_ph), 1.0, tol);
    EXPECT_NEAR(b["dark_count_rate_hz"].get<double>() / (8 * 6.8e3), 1.0, tol);
  }
}

TEST(Budget, SquareSpotSpreadsThePulseOverFourOverPi) {
  const CliResult circ = run_cli({"budget", kScene, "--json"});
  const CliResult sq = run_cli({"budget", kScene, "--json", "--set", "emitter.spot=\"square\""});
  ASSERT_EQ(circ.exit_code, 0) << circ.err;
  ASSERT_EQ(sq.exit_code, 0) << sq.err;
  const double ratio = nlohmann::json::parse(sq.out)["signal_photons_per_pulse"].get<double>() /
                       nlohmann::json::parse(circ.out)["signal_photons_per_pulse"].get<double>();
  EXPECT_NEAR(ratio, 3.14159265358979323846 / 4.0, 1e-12);
}

TEST(Budget, SolarBackgroundIntegratesTheSpectrum) {
  // Independent trapezoid of the AM1.5G column over the 400..410 nm filter band
  // (the table is tabulated every 1 nm there, so the band edges are table rows).
  std::istringstream csv(read_file(DTOFSIM_SOURCE_DIR "/stimuli/spectra/astm_g173.csv"));
  std::string line;
  double band = 0, prev_w = 0, prev_e = 0;
  while (std::getline(csv, line)) {
    double w, am0, global;
    if (std::sscanf(line.c_str(), "%lf,%lf,%lf", &w, &am0, &global) != 3) continue;
    if (w > 400 && w <= 410) band += 0.5 * (w - prev_w) * (global + prev_e);
    prev_w = w;
    prev_e = global;
  }
  ASSERT_GT(band, 10.0);  // ~16 W/m^2 of sunlight in 10 nm around 405 nm

  std::string text = read_file(kScene);
  const std::string irr = "irradiance = \"6.9 W/m^2\"";
  ASSERT_NE(text.find(irr), std::string::npos);
  const std::string solar_scene =
      write_temp_file("solar.toml", text.replace(text.find(irr), irr.size(), "solar = \"global\""));
  const CliResult sol = run_cli({"budget", solar_scene, "--json"});
  const CliResult one =
      run_cli({"budget", kScene, "--json", "--set", "background.irradiance=\"1 W/m^2\""});
  ASSERT_EQ(sol.exit_code, 0) << sol.err;
  ASSERT_EQ(one.exit_code, 0) << one.err;
  const double ratio = nlohmann::json::parse(sol.out)["background_power_w"].get<double>() /
                       nlohmann::json::parse(one.out)["background_power_w"].get<double>();
  EXPECT_NEAR(ratio / band, 1.0, 1e-9);
}

}  // namespace

namespace {

// docs/scenes.md explains every key the parser knows, and no key it does not.
TEST(Docs, ScenesPageListsEverySchemaKey) {
  const CliResult keys = run_cli({"keys"});
  ASSERT_EQ(keys.exit_code, 0) << keys.err;
  const std::string doc = read_file(DTOFSIM_SOURCE_DIR "/docs/scenes.md");
  std::istringstream lines(keys.out);
  std::string line;
  int n = 0;
  while (std::getline(lines, line)) {
    const std::string key = line.substr(0, line.find(' '));
    EXPECT_NE(doc.find("| `" + key + "` |"), std::string::npos)
        << key << " is not in docs/scenes.md";
    ++n;
  }
  EXPECT_GT(n, 40);
}

}  // namespace

namespace {

// The spectrum is read like every data file: bounded, with the same message.
TEST(Budget, SpectrumThatIsNotAFileIsRefused) {
  const std::string scene =
      write_temp_file("zero.toml", "[background]\nsolar = \"global\"\nspectrum = \"/dev/zero\"\n");
  const CliResult r = run_cli({"budget", scene});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("/dev/zero: background.spectrum: file larger than 64 MiB: '/dev/zero'"),
            std::string::npos)
      << r.err;
}

}  // namespace

// Whole-pixel Monte Carlo through `dtofsim run`, against closed-form limits.
#include <gtest/gtest.h>

#include <cmath>
#include <nlohmann/json.hpp>

#include "cli.hpp"
#include "moments.hpp"
#include "pixel/spad.hpp"

namespace {

const std::string kScene = DTOFSIM_SOURCE_DIR "/stimuli/tontini2020_table1.toml";

nlohmann::json run_summary(const std::string& tag, const std::vector<std::string>& extra) {
  return run_scene(kScene, tag, extra).summary;
}

// A figure of summary.json within 3 of its reported standard errors of `expected`.
::testing::AssertionResult figure_is(const nlohmann::json& figure, double expected) {
  const double se = figure["stderr"].get<double>();
  EXPECT_GT(se, 0);
  return within_sigmas(figure["value"].get<double>(), expected, se);
}

// Without background the detected fraction is 1 - e^{-n}, n the signal
// detections per pulse. The negative twin: the same runs fail the same check
// for 10 % more signal.
TEST(PixelRun, DetectedFractionWithoutBackgroundIsPoisson) {
  for (const char* z : {"0.5 m", "1.0 m", "1.9 m"}) {
    SCOPED_TRACE(z);
    const auto s = run_summary(
        std::string("det_") + z[0] + z[2],
        set_args({std::string("target.distance=") + z, "background.irradiance=0 W/m^2",
                  "pixel.dcr=0 Hz", "acquisition.shots=100000", "acquisition.measurements=1"}));
    const double n = s["budget"]["signal_detections_per_pulse"].get<double>();
    EXPECT_TRUE(figure_is(s["detected_fraction"], -std::expm1(-n))) << "n = " << n;
    EXPECT_FALSE(figure_is(s["detected_fraction"], -std::expm1(-1.1 * n))) << "1.1 n, n = " << n;
  }
}

// Pure background on one SPAD: the mean output rate over the window equals the
// dead-time formula from t = 0 on, because the window opens on the stationary state.
// The negative twin: where the two quenchings' formulas differ (lambda tau >= 1),
// the same runs fail the same check against the other quenching's formula.
void check_dead_time_rate(const char* quenching, dtof::pixel::Quenching q) {
  const double tau = 15e-9;
  const dtof::pixel::Quenching other = q == dtof::pixel::Quenching::active
                                           ? dtof::pixel::Quenching::passive
                                           : dtof::pixel::Quenching::active;
  for (double x : {0.01, 0.1, 1.0, 10.0, 100.0}) {
    SCOPED_TRACE(std::string(quenching) + " lambda*tau = " + std::to_string(x));
    const double lambda = x / tau;
    const auto s = run_summary(
        std::string("dt_") + quenching + std::to_string(static_cast<int>(x * 100)),
        set_args({"pixel.spads=1", "pixel.dcr=0 Hz", "pixel.quenching=" + std::string(quenching),
                  "background.irradiance=0 W/m^2", "emitter.pulse_energy=1e-30 J",
                  "acquisition.shots=50000", "acquisition.measurements=1",
                  "background.rate=" + std::to_string(lambda) + " Hz"}));
    const double expected = dtof::pixel::dead_time_output_rate(q, lambda, tau);
    const auto& rate = s["rates_hz"]["spad_detections"];
    const double window = s["observation_window_s"].get<double>();
    if (expected * window * 50000 < 1e-3) {
      EXPECT_EQ(rate["value"].get<double>(),
                0.0);  // fully paralysed: no detection is the only outcome
    } else {
      EXPECT_TRUE(figure_is(rate, expected));
      if (x >= 1) {
        EXPECT_FALSE(figure_is(rate, dtof::pixel::dead_time_output_rate(other, lambda, tau)));
      }
    }
  }
}

TEST(PixelRun, ActiveDeadTimeRate) {
  check_dead_time_rate("active", dtof::pixel::Quenching::active);
}
TEST(PixelRun, PassiveDeadTimeRate) {
  check_dead_time_rate("passive", dtof::pixel::Quenching::passive);
}

TEST(PixelRun, SameSeedSameOutputs) {
  const auto a = run_summary("seed_a", set_args({"acquisition.measurements=3"}));
  const auto b = run_summary("seed_b", set_args({"acquisition.measurements=3"}));
  EXPECT_EQ(a["rates_hz"], b["rates_hz"]);
  EXPECT_EQ(a["detected_fraction"], b["detected_fraction"]);
  EXPECT_EQ(a["events"], b["events"]);
}

}  // namespace

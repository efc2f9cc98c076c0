// Whole-pixel Monte Carlo through `dtofsim run`, against closed-form limits.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <sstream>
#include <set>
#include <string>
#include <vector>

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

// tdc.quantization = round: the same shots (same seed), each code one higher
// where the measured time's fraction of an LSB is >= 1/2, so the mean code
// rises by half a code (Table 1 at 1.0 m without background: an echo 2.6 LSB
// wide, whose fractions are uniform to 1e-6), the histogram's edges move half an
// LSB earlier, and the readout, knowing it, gives the same distances as floor
// within their standard errors (3, conservative: the runs share their shots).
TEST(PixelRun, RoundingShiftsCodesByHalfAnLsbAndNotTheDistance) {
  const auto scene = set_args(
      {"target.distance=1.0 m", "background.irradiance=0 W/m^2", "acquisition.measurements=20"});
  auto with = [&](const char* q) {
    auto a = scene;
    a.insert(a.end(), {"--set", std::string("tdc.quantization=") + q});
    return a;
  };
  const SceneRun f = run_scene(kScene, "floor", with("floor"));
  const SceneRun r = run_scene(kScene, "round", with("round"));
  const auto mean_code = [](const SceneRun& run, double* lower0) {
    std::istringstream in(read_file(run.dir + "/histogram.csv"));
    std::string line;
    std::getline(in, line);
    double n = 0, sum = 0;
    for (int code = 0; std::getline(in, line); ++code) {
      std::istringstream row(line);
      std::string cell[3];
      for (auto& c : cell) std::getline(row, c, ',');
      if (code == 0) *lower0 = std::stod(cell[2]);
      n += std::stod(cell[1]);
      sum += code * std::stod(cell[1]);
    }
    return std::make_pair(sum / n, n);
  };
  double lower_f = 1, lower_r = 1;
  const auto [code_f, n] = mean_code(f, &lower_f);
  const auto code_r = mean_code(r, &lower_r).first;
  // Per shot the code rises by 0 or 1, each with probability 1/2: binomial.
  EXPECT_TRUE(within_sigmas(code_r - code_f, 0.5, 0.5 / std::sqrt(n)));
  EXPECT_FALSE(within_sigmas(code_r - code_f, 0.0, 0.5 / std::sqrt(n)));  // the twin
  EXPECT_DOUBLE_EQ(lower_f, 0.0);
  EXPECT_DOUBLE_EQ(lower_r, -125e-12);
  for (const char* e : {"centroid", "matched_filter", "mean_timestamp"}) {
    const auto& a = f.summary["readout"][e]["distance_m"];
    const auto& b = r.summary["readout"][e]["distance_m"];
    EXPECT_TRUE(within_sigmas(b["value"].get<double>(), a["value"].get<double>(),
                              a["stderr"].get<double>()))
        << e;
  }
}

TEST(PixelRun, SameSeedSameOutputs) {
  const auto a = run_summary("seed_a", set_args({"acquisition.measurements=3"}));
  const auto b = run_summary("seed_b", set_args({"acquisition.measurements=3"}));
  EXPECT_EQ(a["rates_hz"], b["rates_hz"]);
  EXPECT_EQ(a["detected_fraction"], b["detected_fraction"]);
  EXPECT_EQ(a["events"], b["events"]);
}


// ------------------------------------------------------- dtofsim spads --
// The SPADs alone (docs/validation.md, seed Figs. 6 and 8): one SPAD, 100 ns
// dead time, Poisson light of rate lambda (background only), 1 ns bins.

struct SpadStudyFiles {
  CliResult cli;
  std::vector<std::vector<double>> activity, first;  // rows of numbers, header dropped
};

SpadStudyFiles study(const std::string& tag, const std::string& rate,
                     const std::string& start_state, int bits = 9, int shots = 20000) {
  const std::string scene = write_temp_file(
      "spads_" + tag + ".toml",
      "[target]\nreflectivity = 0\n[background]\nrate = \"" + rate +
          "\"\n[pixel]\nspads = 1\ndcr = \"0 Hz\"\ndead_time = \"100 ns\"\nstart_state = \"" +
          start_state + "\"\n[tdc]\nlsb = \"1 ns\"\nbits = " + std::to_string(bits) + "\n");
  const std::string dir = temp_dir() + "/spads_" + tag;
  SpadStudyFiles f;
  f.cli = run_cli({"spads", scene, "--out", dir, "--shots", std::to_string(shots)});
  const auto numbers = [](const std::string& path) {
    std::vector<std::vector<double>> rows;
    const auto cells = read_csv(path);
    for (std::size_t i = 1; i < cells.size(); ++i) {
      rows.emplace_back();
      for (const std::string& c : cells[i]) rows.back().push_back(std::stod(c));
    }
    return rows;
  };
  f.activity = numbers(dir + "/activity.csv");
  f.first = numbers(dir + "/first_detection.csv");
  return f;
}

// Switched on at t = 0, a SPAD is active at t < tau iff nothing came in
// (0, t): exp(-lambda t), averaged over each bin. Every bin of the first dead
// time within 4.5 standard errors (100 bins: a false alarm about 1 in 1500);
// the twin, 10 % more light, fails.
TEST(SpadStudy, SynchronousStartIsActiveUntilTheFirstPhoton) {
  const SpadStudyFiles f = study("sync", "10 MHz", "synchronous");
  ASSERT_EQ(f.cli.exit_code, 0) << f.cli.err;
  ASSERT_EQ(f.activity.size(), 512u);
  const double lambda = 1e7;
  const auto expected = [&](double a, double b, double l) {
    return (std::exp(-l * a) - std::exp(-l * b)) / (l * (b - a));
  };
  int twin_failures = 0;
  for (std::size_t k = 0; k < 100; ++k) {
    const auto& row = f.activity[k];  // lower_s, upper_s, active_fraction, stderr
    EXPECT_TRUE(within_sigmas(row[2], expected(row[0], row[1], lambda), row[3], 4.5)) << k;
    twin_failures += std::abs(row[2] - expected(row[0], row[1], 1.1 * lambda)) > 4.5 * row[3];
  }
  EXPECT_GT(twin_failures, 50);
}

// Settled (lambda tau = 1 settles within a few cycles; the tail is 1.8 us in),
// the active fraction is 1 / (1 + lambda tau); 10 % more light is refused.
TEST(SpadStudy, ActiveFractionSettlesToTheSteadyState) {
  const SpadStudyFiles f = study("settle", "10 MHz", "synchronous", 11);
  ASSERT_EQ(f.cli.exit_code, 0) << f.cli.err;
  const auto at = f.cli.out.find("window: ");
  ASSERT_NE(at, std::string::npos) << f.cli.out;
  double tail = 0, se = 0;
  ASSERT_EQ(std::sscanf(f.cli.out.c_str() + at, "window: %lf +- %lf", &tail, &se), 2);
  EXPECT_TRUE(within_sigmas(tail, 1.0 / (1.0 + 1.0), se, 4));
  EXPECT_FALSE(within_sigmas(tail, 1.0 / (1.0 + 1.1), se, 4));
}

// The first detection after the window opens: the exact stationary start and
// a SPAD left running from shot to shot both follow the stationary
// distribution (Kolmogorov distance under the 0.1 % critical value
// 1.95 / sqrt(n)); the synchronous start and the seed's offset trick do not
// (seed Fig. 8, at lambda tau = 1).
TEST(SpadStudy, OnlyTheStationaryStartMatchesAFreeRunningSpad) {
  const auto distance = [](const std::vector<std::vector<double>>& rows, std::size_t column) {
    double a = 0, b = 0, d = 0;
    for (const auto& r : rows) d = std::max(d, std::abs((a += r[column]) - (b += r[6])));
    return d;
  };
  const double critical = 1.95 / std::sqrt(20000.0);
  const SpadStudyFiles exact = study("stationary", "10 MHz", "stationary");
  ASSERT_EQ(exact.cli.exit_code, 0) << exact.cli.err;
  EXPECT_LT(distance(exact.first, 2), critical);
  EXPECT_LT(distance(exact.first, 4), critical);  // the free-running reference
  for (const char* approximate : {"synchronous", "offset_trick"}) {
    const SpadStudyFiles f = study(approximate, "10 MHz", approximate);
    ASSERT_EQ(f.cli.exit_code, 0) << f.cli.err;
    EXPECT_GT(distance(f.first, 2), 5 * critical) << approximate;
  }
}

TEST(SpadStudy, BadShotsAreRefused) {
  const SpadStudyFiles f = study("bad", "10 MHz", "stationary", 9, 0);
  EXPECT_EQ(f.cli.exit_code, 2);
  EXPECT_NE(f.cli.err.find("--shots"), std::string::npos) << f.cli.err;
}

TEST(SpadStudy, DocsListEveryColumn) {
  const std::string dir = temp_dir() + "/spads_docs";
  ASSERT_EQ(run_cli({"spads", kScene, "--out", dir, "--shots", "10", "--quiet"}).exit_code, 0);
  for (const char* file : {"activity.csv", "first_detection.csv"}) {
    const auto rows = read_csv(dir + "/" + file);
    ASSERT_FALSE(rows.empty()) << file;
    EXPECT_EQ(documented(DTOFSIM_SOURCE_DIR "/docs/outputs.md", std::string(file) + " column"),
              std::set<std::string>(rows[0].begin(), rows[0].end()))
        << file;
  }
}

}  // namespace

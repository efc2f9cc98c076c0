// Acceptance tests of the readout in a whole run (issue 4): `dtofsim run`
// against closed-form expectations, Coates under strong pile-up, blind against
// ground-truth correct fractions, the --target-rel-error stopping rule on the
// Table 1 scene, and `dtofsim plot`. Fixed seeds (the scene's 2020); every
// tolerance is k standard errors of the figure under test.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "cli.hpp"
#include "moments.hpp"

namespace {

const std::string kScene = DTOFSIM_SOURCE_DIR "/stimuli/tontini2020_table1.toml";
constexpr double kC = 299792458.0;
constexpr double kFwhmPerSigma = 2.3548200450309493;  // 2 sqrt(2 ln 2)

SceneRun run(const std::string& tag, const std::vector<std::string>& extra) {
  return run_scene(kScene, tag, extra);
}

double value(const nlohmann::json& j) { return j.at("value").get<double>(); }
double stderr_of(const nlohmann::json& j) { return j.at("stderr").get<double>(); }
// Half-width of a fraction's 68 % Wilson interval: its error even at 0 or 1.
double half_width(const nlohmann::json& f) {
  return (f.at("interval_68")[1].get<double>() - f.at("interval_68")[0].get<double>()) / 2;
}
// A figure within 3 of its reported standard errors of `expected`.
::testing::AssertionResult figure_is(const nlohmann::json& f, double expected) {
  return within_sigmas(value(f), expected, stderr_of(f));
}
// The ground-truth and blind correct fractions within 3 combined half-widths.
::testing::AssertionResult fractions_agree(const nlohmann::json& truth,
                                           const nlohmann::json& blind) {
  return within_sigmas(value(truth), value(blind),
                       std::hypot(half_width(truth), half_width(blind)));
}

// Mean and variance, in units of sigma and sigma^2, of the first arrival of a
// Poisson number K (mean n) of arrivals i.i.d. N(0, sigma^2), given K >= 1: its
// density is n phi(x) exp(-n Phi(x)) / (1 - exp(-n)). Simpson's rule on [-12, 12].
struct ArrivalMoments {
  double mean, variance;
};
ArrivalMoments first_arrival(double n) {
  const int steps = 24000;
  const double a = -12, h = 24.0 / steps;
  double m0 = 0, m1 = 0, m2 = 0;
  for (int i = 0; i <= steps; ++i) {
    const double x = a + i * h;
    const double f = n * std::exp(-x * x / 2) / std::sqrt(2 * M_PI) *
                     std::exp(-n * 0.5 * std::erfc(-x / std::sqrt(2.0)));
    const double w = (i == 0 || i == steps) ? 1 : (i % 2 ? 4 : 2);
    m0 += w * f;
    m1 += w * f * x;
    m2 += w * f * x * x;
  }
  const double mean = m1 / m0;
  return {mean, m2 / m0 - mean * mean};
}
double first_arrival_variance(double n) { return first_arrival(n).variance; }

// The pixel's signal detections per pulse from `dtofsim budget --json`.
double detections_per_pulse(std::vector<std::string> overrides) {
  std::vector<std::string> args{"budget", kScene, "--json"};
  args.insert(args.end(), overrides.begin(), overrides.end());
  const CliResult r = run_cli(args);
  EXPECT_EQ(r.exit_code, 0) << r.err;
  return nlohmann::json::parse(r.out)["signal_detections_per_pulse"].get<double>();
}

// E[1/K | K >= 1] for K ~ Binomial(shots, p).
double mean_inverse_binomial(int shots, double p) {
  double sum = 0, mass = 0;
  for (int k = 1; k <= shots; ++k) {
    const double log_pmf = std::lgamma(shots + 1.0) - std::lgamma(k + 1.0) -
                           std::lgamma(shots - k + 1.0) + k * std::log(p) +
                           (shots - k) * std::log1p(-p);
    sum += std::exp(log_pmf) / k;
    mass += std::exp(log_pmf);
  }
  return sum / mass;
}

// Without background and dark counts every histogrammed shot is an echo shot,
// so a measurement of S shots holds K ~ Binomial(S, 1 - e^{-n}) timestamps, n
// the pixel's signal detections per pulse. The TDC stops on the pixel's first
// detection: with 8 SPADs and a 15 ns dead time against a 250 ps pulse, each SPAD
// detects at most its first photon, so that is the first of a Poisson(n) number
// of photons from the Gaussian pulse (dead time plays no part). Its spread is
// sigma_L^2 v(n) with v the first-arrival variance above: at 0.5 m (n = 1.5)
// v = 0.93, i.e. first-event pile-up shrinks the laser term by 7 %, which is
// 0.09 % of sigma_1 since the jitter dominates; the exact v is used anyway. The
// TDC's jitter is added after the first photon is chosen (a global jitter), so
// it is not narrowed. Single-shot spread:
//   centroid (code centres):      sigma_1^2 = sigma_L^2 v(n) + sigma_J^2 + LSB^2/12
//   mean_timestamp (times before quantisation, as the TDC kernel hands them on):
//                                 sigma_1^2 = sigma_L^2 v(n) + sigma_J^2
// A measurement's estimate has variance sigma_1^2 / K, so the spread over
// measurements (the reported precision) estimates sigma_1 sqrt(E[1/K]), not
// sigma_1 / sqrt(E[K]): with E[K] = 50 the two differ by (1-p)/(2 E[K]), up to
// 0.9 % at 1.9 m. Using E[1/K] puts the spread of K into the expectation; the
// remaining randomness is the sample's, which the reported stderr (fourth-moment
// formula) carries. Neglected: the +-4 sigma_e window cuts 2e-5 of the echo
// (docs/readout.md measured the window effect at 0.997 +- 0.0035), and
// Sheppard's LSB^2/12 is exact to e^{-2 pi^2 sigma_1^2/LSB^2} ~ 1e-58 here.
// The negative twin: the same runs fail the same check for a TDC jitter of
// 1.2 ns FWHM instead of 1.5 ns (the dominant term).
TEST(ReadoutRun, PrecisionWithoutBackgroundIsSingleShotSpreadOverRootN) {
  SKIP_UNDER_ASAN("1.4e6 shots take 18 s");
  struct Case {
    const char* distance;
    int shots;  // about 50 detections per measurement
  };
  const int measurements = 2000;
  for (const Case c : {Case{"0.5 m", 64}, Case{"1.0 m", 160}, Case{"1.9 m", 500}}) {
    SCOPED_TRACE(c.distance);
    const SceneRun r =
        run(std::string("prec_") + c.distance[0] + c.distance[2],
            set_args({std::string("target.distance=") + c.distance, "background.irradiance=0 W/m^2",
                      "pixel.dcr=0 Hz", "readout.estimator=all",
                      "acquisition.shots=" + std::to_string(c.shots),
                      "acquisition.measurements=" + std::to_string(measurements)}));
    const auto& s = r.summary;
    ASSERT_TRUE(s.contains("readout"));
    const double n = s["budget"]["signal_detections_per_pulse"].get<double>();
    const double p = -std::expm1(-n);
    const double sigma_l = 250e-12 / kFwhmPerSigma, lsb = 250e-12;
    const double v = first_arrival_variance(n);
    const double inv_k = mean_inverse_binomial(c.shots, p);
    for (const double jitter_fwhm : {1500e-12, 1200e-12}) {
      const double sigma_j = jitter_fwhm / kFwhmPerSigma;
      const double var_times = sigma_l * sigma_l * v + sigma_j * sigma_j;
      for (const auto& [name, var1] :
           {std::pair<std::string, double>{"centroid", var_times + lsb * lsb / 12},
            std::pair<std::string, double>{"mean_timestamp", var_times}}) {
        const auto& prec = s["readout"][name]["precision_m"];
        const double expected = kC / 2 * std::sqrt(var1 * inv_k);
        const double got = value(prec), se = stderr_of(prec);
        std::printf(
            "%s %-14s n = %.4f, E[K] = %.2f, E[1/K] = 1/%.3f, v = %.4f, jitter %.0f ps: precision "
            "%.4f +- "
            "%.4f mm, expected %.4f mm (%+.2f stderr)\n",
            c.distance, name.c_str(), n, c.shots * p, 1 / inv_k, v, jitter_fwhm * 1e12, got * 1e3,
            se * 1e3, expected * 1e3, (got - expected) / se);
        EXPECT_EQ(s["readout"][name]["detected_fraction"]["count"].get<int>(), measurements);
        ASSERT_GT(se, 0);
        if (jitter_fwhm == 1500e-12) {
          EXPECT_TRUE(figure_is(prec, expected)) << name;
        } else {
          EXPECT_FALSE(figure_is(prec, expected)) << name << ", the wrong jitter";
        }
      }
    }
  }
}

// Strong pile-up, no background: 0.5 m, 20 pJ, a 1 ns FWHM pulse (sigma 1.7
// LSB, so the echo spans several codes and its first-event distortion is
// resolved) and no TDC jitter (a jitter added after the first event is chosen
// is not a Poisson first event, and Coates is then approximate, docs/readout.md).
// About 5 detections per pulse: the first photon comes 1.06 sigma_L early on
// average. Coates (readout.pileup_correction) recovers the echo; it is
// consistent, not unbiased, with a bias falling with the shots per measurement,
// hence 5000 of them.
TEST(ReadoutRun, CoatesRemovesTheEarlyBiasOfStrongPileUp) {
  SKIP_UNDER_ASAN("1e6 shots of strong pile-up take 16 s");
  const auto scene =
      set_args({"target.distance=0.5 m", "emitter.pulse_energy=20 pJ", "emitter.pulse.fwhm=1 ns",
                "tdc.jitter_fwhm=0 s", "background.irradiance=0 W/m^2", "pixel.dcr=0 Hz",
                "readout.estimator=all", "acquisition.shots=5000", "acquisition.measurements=100"});
  const SceneRun raw = run("pileup_raw", scene);
  auto corrected_args = scene;
  corrected_args.insert(corrected_args.end(), {"--set", "readout.pileup_correction=true"});
  const SceneRun cor = run("pileup_coates", corrected_args);
  ASSERT_TRUE(raw.summary.contains("readout") && cor.summary.contains("readout"));
  const double n = raw.summary["budget"]["signal_detections_per_pulse"].get<double>();
  const double sigma_l = 1e-9 / kFwhmPerSigma;
  std::printf(
      "signal detections per pulse n = %.3f: the first photon comes %.3f sigma_L = %.2f mm "
      "early on average\n",
      n, -first_arrival(n).mean, -first_arrival(n).mean * sigma_l * kC / 2 * 1e3);
  ASSERT_GT(n, 4);
  for (const char* e : {"peak", "centroid", "matched_filter"}) {
    const auto& a = raw.summary["readout"][e];
    const auto& b = cor.summary["readout"][e];
    std::printf(
        "%-14s uncorrected accuracy %+.2f +- %.2f mm (precision %.2f mm), Coates %+.2f +- "
        "%.2f mm (precision %.2f mm)\n",
        e, value(a["accuracy_m"]) * 1e3, stderr_of(a["accuracy_m"]) * 1e3,
        value(a["precision_m"]) * 1e3, value(b["accuracy_m"]) * 1e3,
        stderr_of(b["accuracy_m"]) * 1e3, value(b["precision_m"]) * 1e3);
    // Early by more than 5 standard errors of the mean and 5 single-measurement spreads.
    EXPECT_LT(value(a["accuracy_m"]), -5 * stderr_of(a["accuracy_m"])) << e;
    EXPECT_LT(value(a["accuracy_m"]), -5 * value(a["precision_m"])) << e;
  }
  // The raw centroid is the mean first arrival, which the order statistics above
  // predict: the window cuts less than 1e-4 of its mass, and codes of 0.76 of its sd
  // move a mean by about exp(-2 pi^2 / 0.76^2) = e^-34.
  const auto& raw_acc = raw.summary["readout"]["centroid"]["accuracy_m"];
  EXPECT_TRUE(figure_is(raw_acc, first_arrival(n).mean * sigma_l * kC / 2));
  // The Coates-corrected centroid must agree with the truth. Not asserted, only
  // printed: the peak is a code centre, biased by the truth's offset from it
  // (here the truth is at code 13.34: +6 mm); the matched filter's parabola
  // vertex has its own sub-code bias, +0.354 +- 0.059 mm at these settings
  // with 2000 measurements (the corrected centroid: +0.145 +- 0.062 mm, the
  // late bias of Coates at 5000 shots), a property of the interpolation, not of
  // the pile-up correction.
  const auto& acc = cor.summary["readout"]["centroid"]["accuracy_m"];
  ASSERT_GT(stderr_of(acc), 0);
  EXPECT_TRUE(figure_is(acc, 0.0));
  EXPECT_FALSE(figure_is(raw_acc, 0.0));  // the negative twin: without Coates
  // and of the first arrival's mean: with no pile-up (one detection per pulse)
  EXPECT_FALSE(figure_is(raw_acc, first_arrival(1.0).mean * sigma_l * kC / 2));
}

// Both fractions on one scene where the blind method's assumption (one bell
// around the truth) holds: no background, 1.0 m, the required precision set to
// the expected spread of the centroid (as in the precision test), so both count
// the measurements within 3 sigma of the truth or of the distances' centroid.
TEST(ReadoutRun, BlindAndTruthCorrectFractionsAgreeWithoutBackground) {
  const int shots = 160;
  const double n = detections_per_pulse(set_args({"target.distance=1.0 m"}));
  const double sigma_l = 250e-12 / kFwhmPerSigma, sigma_j = 1500e-12 / kFwhmPerSigma, lsb = 250e-12;
  const double var1 =
      sigma_l * sigma_l * first_arrival_variance(n) + sigma_j * sigma_j + lsb * lsb / 12;
  const double req = kC / 2 * std::sqrt(var1 * mean_inverse_binomial(shots, -std::expm1(-n)));
  const SceneRun r =
      run("blind_agree",
          set_args({"target.distance=1.0 m", "background.irradiance=0 W/m^2", "pixel.dcr=0 Hz",
                    "readout.estimator=all", "acquisition.shots=" + std::to_string(shots),
                    "acquisition.measurements=1000",
                    "readout.required_precision=" + std::to_string(req) + " m"}));
  ASSERT_TRUE(r.summary.contains("readout"));
  for (const char* e : {"centroid", "matched_filter", "mean_timestamp"}) {
    const auto& t = r.summary["readout"][e]["correct_fraction"];
    const auto& b = r.summary["readout"][e]["correct_fraction_blind"];
    std::printf(
        "%-14s required precision %.2f mm: truth %.4f (%d/%d), blind %.4f (%d/%d), "
        "difference %+.4f, 68%% half-widths %.4f, %.4f\n",
        e, req * 1e3, value(t), t["count"].get<int>(), t["of"].get<int>(), value(b),
        b["count"].get<int>(), b["of"].get<int>(), value(t) - value(b), half_width(t),
        half_width(b));
    EXPECT_TRUE(fractions_agree(t, b)) << e;
    EXPECT_GT(value(t), 0.95) << e;  // the scene is one where both apply
  }
}

// Where the blind method's assumption fails: the Table 1 scene (6.9 W/m^2, no
// pile-up correction). The first-event histogram decays from the window start
// and every estimator locks on that background pile-up about 1.6 m short of the
// target, so no measurement is within 3 sigma of the truth, while the blind
// method finds a tight cluster (of wrong distances) and calls a large part of it
// correct.
TEST(ReadoutRun, BlindCorrectFractionCountsBackgroundPileUpOnTable1) {
  const SceneRun r = run("blind_table1", {});
  ASSERT_TRUE(r.summary.contains("readout"));
  for (const char* e : {"peak", "centroid", "matched_filter", "mean_timestamp"}) {
    const auto& t = r.summary["readout"][e]["correct_fraction"];
    const auto& b = r.summary["readout"][e]["correct_fraction_blind"];
    const double tol = std::hypot(half_width(t), half_width(b));
    std::printf("%-14s accuracy %+.3f m: truth %.4f [%.4f, %.4f], blind %.4f [%.4f, %.4f]\n", e,
                value(r.summary["readout"][e]["accuracy_m"]), value(t),
                t["interval_68"][0].get<double>(), t["interval_68"][1].get<double>(), value(b),
                b["interval_68"][0].get<double>(), b["interval_68"][1].get<double>());
    EXPECT_EQ(t["count"].get<int>(), 0) << e;
    EXPECT_GT(value(b) - value(t), 5 * tol) << e;
    EXPECT_FALSE(fractions_agree(t, b)) << e;  // the negative twin of the scene without background
  }
}

// --target-rel-error 0.01 on the Table 1 precision. One estimator keeps the
// log short; the peak, whose distances have the lightest tails on this scene
// (kurtosis about 3.4 against 6 for the centroid), needs about 8000
// measurements of the scene's 1000 shots (about 40 s of CPU in Release), the centroid 13000.
// The budget is 20000 measurements, so the run must stop on the target.
TEST(ReadoutRun, TargetRelErrorStopsAtOnePercentOnTable1Precision) {
  SKIP_UNDER_ASAN("8e6 shots take about 10 times as long");
  const int budget = 20000;
  const SceneRun r = run("converge", [&] {
    auto a =
        set_args({"readout.estimator=peak", "acquisition.measurements=" + std::to_string(budget)});
    a.insert(a.end(), {"--target-rel-error", "0.01", "--figure", "precision_m"});
    return a;
  }());
  ASSERT_TRUE(r.summary.contains("readout"));
  const auto rows = read_csv(r.dir + "/convergence.csv");
  ASSERT_GE(rows.size(), 3u);
  EXPECT_EQ(rows[0],
            (std::vector<std::string>{"shots", "runtime_s", "estimator", "value", "stderr"}));
  const auto& last = rows.back();
  const auto& before = rows[rows.size() - 2];
  ASSERT_EQ(last.size(), 5u);
  const double v = std::stod(last[3]), se = std::stod(last[4]);
  const long long m = r.summary["measurements"].get<long long>();
  std::printf(
      "stopped after %lld of %d measurements (%s shots, %s s): precision %.5f +- %.5f m, "
      "relative stderr %.5f (one row before: %.5f)\n",
      m, budget, last[0].c_str(), last[1].c_str(), v, se, se / v,
      std::stod(before[4]) / std::stod(before[3]));
  EXPECT_EQ(last[2], "peak");
  EXPECT_LE(se / std::abs(v), 0.01);
  EXPECT_LT(m, budget);  // stopped on the target, not on the budget
  EXPECT_EQ(static_cast<long long>(rows.size()) - 1, m);  // one row per measurement
  EXPECT_EQ(std::stoll(last[0]), r.summary["shots"].get<long long>());
  // It stopped at the first measurement that reached the target.
  EXPECT_GT(std::stod(before[4]) / std::abs(std::stod(before[3])), 0.01);
  // The last row is the reported figure.
  EXPECT_DOUBLE_EQ(v, value(r.summary["readout"]["peak"]["precision_m"]));
  EXPECT_DOUBLE_EQ(se, stderr_of(r.summary["readout"]["peak"]["precision_m"]));
}

bool is_png(const std::string& path, std::uintmax_t* size) {
  const std::string data = read_file(path);
  *size = data.size();
  return data.compare(0, 8, std::string("\x89PNG\r\n\x1a\n", 8)) == 0;
}

TEST(ReadoutRun, PlotWritesValidPngs) {
  auto args = set_args({"acquisition.measurements=40", "acquisition.shots=200"});
  args.insert(args.end(), {"--target-rel-error", "1e-9"});  // never reached: convergence.csv
  const SceneRun r = run("plot", args);
  ASSERT_TRUE(std::filesystem::exists(r.dir + "/convergence.csv"));
  const CliResult p = run_cli({"plot", r.dir});
  if (p.exit_code == 2 && p.err.find("python3-matplotlib") != std::string::npos) {
    if (std::getenv("CI"))
      FAIL() << "CI installs python3-matplotlib (scripts/setup), yet: " << p.err;
    GTEST_SKIP() << "dtofsim plot cannot run here: " << p.err;
  }
  ASSERT_EQ(p.exit_code, 0) << p.out << p.err;
  for (const char* f : {"histogram.png", "measurements.png", "convergence.png"}) {
    std::uintmax_t size = 0;
    EXPECT_TRUE(is_png(r.dir + "/" + f, &size)) << f;
    EXPECT_GT(size, 10000u) << f;
    std::printf("%s: %ju bytes\n", f, size);
  }
  for (const auto& entry : std::filesystem::directory_iterator(r.dir))
    EXPECT_EQ(entry.path().string().find("partial"), std::string::npos) << entry.path();

  // A folder without a run's outputs: exit 2, naming what is missing.
  const std::string empty = temp_dir() + "/plot_empty";
  std::filesystem::create_directories(empty);
  const CliResult e = run_cli({"plot", empty});
  EXPECT_EQ(e.exit_code, 2);
  EXPECT_NE(e.err.find("summary.json"), std::string::npos) << e.err;
}

}  // namespace

// Stress suite: extreme scenes through `dtofsim run`, each against the analytic
// limit it must approach (docs/stress.md lists them with a command to reproduce).
//
// Every run, whatever its group, must also
// - exit 0 (or 2 with the expected message, for scenes that must be refused),
// - write a summary.json with no NaN, infinity or null anywhere,
// - keep its books: codes + overflows + underflows + no stop = shots, SPAD
//   detections = OR-tree pulses + merged + suppressed, histogram.csv sums to the
//   histogrammed codes,
// - stay within a memory bound that depends on the TDC's code count, not on the
//   shots (peak_rss_mb), and within a work bound per shot (SPAD events examined)
//   derived for its case.
// Wall-clock time is never a pass criterion. Fixed seeds; statistical checks at
// 3 reported standard errors, and exact zeros where fewer than 1e-3 counts are
// expected over the whole run.
//
// A runaway child (a kernel that loops, a vector that grows without end) must
// fail its test, not the machine: every child inherits an address-space cap and
// a CPU-time cap (a hang guard only, far above any run's need).
#include <gtest/gtest.h>
#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <nlohmann/json.hpp>
#include <ostream>
#include <sstream>
#include <string>
#include <vector>

#include "../cli.hpp"  // tests/cli.hpp (testbenches/ has a cli.hpp too)

namespace {

using nlohmann::json;

const std::string kScene = DTOFSIM_SOURCE_DIR "/stimuli/tontini2020_table1.toml";
constexpr double kC = 299792458.0;     // m/s
constexpr double kH = 6.62607015e-34;  // J s
constexpr double kFwhmPerSigma = 2.3548200450309493;
// ln(1e30) (spad.cpp: below this recovery probability a passive SPAD is
// declared paralysed for the rest of the window).
constexpr double kLogParalysed = 69.07755278982137;

#if defined(__SANITIZE_ADDRESS__)
constexpr bool kAsan = true;  // ASan reserves terabytes of address space: no AS cap
#else
constexpr bool kAsan = false;
#endif

constexpr std::uint64_t kMiB = 1024 * 1024;
constexpr std::uint64_t kDefaultAsCapMiB = 1024;

// Soft caps inherited by the next child (the test process itself is small);
// the hard limits stay as they are, so a later run may raise the soft cap again.
void soft_limit(int resource, rlim_t value) {
  rlimit l{};
  if (getrlimit(resource, &l) != 0) return;
  l.rlim_cur = l.rlim_max == RLIM_INFINITY ? value : std::min<rlim_t>(value, l.rlim_max);
  setrlimit(resource, &l);
}

// Under ASan the cap is ASan's own hard_rss_limit_mb, passed in ASAN_OPTIONS.
void cap_children(std::uint64_t address_space_mib) {
  if (kAsan) {
    static const std::string base = [] {
      const char* v = std::getenv("ASAN_OPTIONS");
      return std::string(v ? v : "");
    }();
    const std::string opts =
        base + (base.empty() ? "" : ":") + "hard_rss_limit_mb=" + std::to_string(address_space_mib);
    setenv("ASAN_OPTIONS", opts.c_str(), 1);
  } else {
    soft_limit(RLIMIT_AS, address_space_mib * kMiB);
  }
  soft_limit(RLIMIT_CPU, 300);  // seconds of CPU: a hang guard, not a timing criterion
}

double phi(double x) { return 0.5 * std::erfc(-x / std::sqrt(2.0)); }

// ---------------------------------------------------------------------------
// Running a scene and the checks every run must pass.

struct Outcome {
  CliResult cli;
  std::string command;  // to reproduce by hand, from the repository root
  std::string dir;
  json s;  // summary.json, null if none was written
  std::string histogram;
  bool ok() const { return cli.exit_code == 0 && !s.is_null(); }
};

std::vector<std::string> sets(std::initializer_list<std::string> kv) {
  std::vector<std::string> out;
  for (const auto& x : kv) {
    out.push_back("--set");
    out.push_back(x);
  }
  return out;
}

std::vector<std::string> operator+(std::vector<std::string> a, const std::vector<std::string>& b) {
  a.insert(a.end(), b.begin(), b.end());
  return a;
}

std::string slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

Outcome run(const std::string& tag, const std::vector<std::string>& overrides,
            std::uint64_t as_cap_mib = kDefaultAsCapMiB) {
  static int calls = 0;
  Outcome o;
  o.dir = temp_dir() + "/" + tag + "_" + std::to_string(++calls);
  std::vector<std::string> args{"run", kScene, "--out", o.dir};
  args.insert(args.end(), overrides.begin(), overrides.end());
  o.command = "build/release/app/dtofsim run stimuli/tontini2020_table1.toml";
  for (const std::string& a : overrides)
    o.command += a.find(' ') == std::string::npos ? " " + a : " '" + a + "'";
  cap_children(as_cap_mib);
  o.cli = run_cli(args);
  cap_children(kDefaultAsCapMiB);
  const std::string summary = o.dir + "/summary.json";
  if (std::filesystem::exists(summary)) {
    o.s = json::parse(slurp(summary));
    o.histogram = slurp(o.dir + "/histogram.csv");
  }
  return o;
}

// Every number finite, no null (nlohmann writes NaN and infinity as null).
void expect_all_finite(const json& j, const std::string& path = "") {
  switch (j.type()) {
    case json::value_t::null:
      ADD_FAILURE() << "summary.json" << path << " is null (NaN or infinity?)";
      break;
    case json::value_t::number_float:
      EXPECT_TRUE(std::isfinite(j.get<double>())) << "summary.json" << path << " = " << j;
      break;
    case json::value_t::object:
      // A figure the data cannot give is null with its reason, nothing else is.
      for (auto it = j.begin(); it != j.end(); ++it)
        if (!(it.value().is_null() && j.contains("reason")))
          expect_all_finite(it.value(), path + "." + it.key());
      break;
    case json::value_t::array:
      for (std::size_t i = 0; i < j.size(); ++i)
        expect_all_finite(j[i], path + "[" + std::to_string(i) + "]");
      break;
    default: break;
  }
}

std::uint64_t count(const Outcome& o, const char* key) {
  return o.s["counts"][key].get<std::uint64_t>();
}
double num(const json& j) { return j.get<double>(); }
double stderr_or_0(const json& e) { return e["stderr"].is_null() ? 0.0 : num(e["stderr"]); }
double window_s(const Outcome& o) { return num(o.s["observation_window_s"]); }
double shots(const Outcome& o) { return static_cast<double>(o.s["shots"].get<std::uint64_t>()); }
int scene_int(const Outcome& o, const char* key) {
  return std::stoi(o.s["scene"][key].get<std::string>());
}

// Peak memory may grow with the TDC's code count (a few histograms of 8-byte
// counters), never with the shots.
double rss_bound_mb(int bits) {
  return 64.0 + 5.0 * 8.0 * std::ldexp(1.0, bits) / static_cast<double>(kMiB);
}

// histogram.csv: "code,count,lower_s,upper_s", then increasing codes; every code
// up to 2^16 codes, beyond only those with counts (so at most one row per
// histogrammed shot). The edges of a linear TDC are code x LSB.
void check_histogram(const Outcome& o, int bits) {
  std::istringstream in(o.histogram);
  std::string line;
  ASSERT_TRUE(std::getline(in, line)) << "histogram.csv is empty";
  EXPECT_EQ(line, "code,count,lower_s,upper_s");
  const double lsb = std::stod(o.s["scene"]["tdc.lsb"].get<std::string>());
  std::uint64_t rows = 0, sum = 0;
  long long last = -1;
  bool all_positive = true;
  while (std::getline(in, line)) {
    const auto comma = line.find(',');
    ASSERT_NE(comma, std::string::npos) << "histogram.csv row '" << line << "'";
    const long long code = std::stoll(line.substr(0, comma));
    std::istringstream fields(line.substr(comma + 1));
    unsigned long long c = 0;
    double lower = 0, upper = 0;
    char sep1 = 0, sep2 = 0;
    fields >> c >> sep1 >> lower >> sep2 >> upper;
    ASSERT_TRUE(fields && sep1 == ',' && sep2 == ',') << "histogram.csv row '" << line << "'";
    EXPECT_NEAR(lower, static_cast<double>(code) * lsb, 1e-9 * lsb) << "row '" << line << "'";
    EXPECT_NEAR(upper, static_cast<double>(code + 1) * lsb, 1e-9 * lsb) << "row '" << line << "'";
    EXPECT_GT(code, last) << "histogram.csv codes must increase";
    EXPECT_LT(code, 1LL << bits);
    last = code;
    all_positive &= c > 0;
    sum += c;
    ++rows;
  }
  EXPECT_EQ(sum, count(o, "tdc_codes")) << "histogram.csv must sum to counts.tdc_codes";
  if (bits <= 16) {
    EXPECT_EQ(rows, std::uint64_t{1} << bits) << "dense histogram: one row per code";
  } else {
    EXPECT_TRUE(all_positive) << "sparse histogram: only non-zero codes";
    EXPECT_LE(rows + 1, static_cast<std::uint64_t>(shots(o)) + 1) << "rows (header included)";
  }
}

// The invariants of every successful run.
void check_run(const Outcome& o) {
  ASSERT_EQ(o.cli.exit_code, 0) << o.cli.err;
  ASSERT_FALSE(o.s.is_null()) << "no summary.json in " << o.dir;
  expect_all_finite(o.s);
  const std::uint64_t n = o.s["shots"].get<std::uint64_t>();
  const auto planned = std::stoull(o.s["scene"]["acquisition.shots"].get<std::string>()) *
                       std::stoull(o.s["scene"]["acquisition.measurements"].get<std::string>());
  EXPECT_EQ(n, planned) << "every planned shot ran";
  EXPECT_EQ(count(o, "tdc_codes") + count(o, "tdc_overflows") + count(o, "tdc_underflows") +
                count(o, "no_stop"),
            n)
      << "every shot ends as a code, an overflow, an underflow or no stop";
  EXPECT_EQ(count(o, "spad_detections"), count(o, "or_tree_pulses") + count(o, "or_tree_merged") +
                                             count(o, "or_tree_suppressed"))
      << "every SPAD detection is an OR-tree pulse, merged or suppressed";
  EXPECT_EQ(o.s["events"].get<std::uint64_t>(),
            count(o, "spad_detections") + count(o, "or_tree_pulses") + count(o, "triggers") +
                (n - count(o, "no_stop")))
      << "events = SPAD detections + OR-tree pulses + triggers + TDC stops";
  EXPECT_LE(count(o, "spad_detections"), count(o, "spad_events_examined"))
      << "a detection is an examined event";
  const double f = num(o.s["detected_fraction"]["value"]);
  EXPECT_NEAR(f, 1.0 - static_cast<double>(count(o, "no_stop")) / static_cast<double>(n), 1e-12);
  const int bits = scene_int(o, "tdc.bits");
  // Under ASan the peak RSS is mostly ASan's (shadow, quarantine of freed blocks).
  if (!kAsan) {
    EXPECT_LT(num(o.s["peak_rss_mb"]), rss_bound_mb(bits))
        << "peak memory bound for 2^" << bits << " codes";
  }
  check_histogram(o, bits);
}

// A refused scene: exit 2, the message names the key, nothing written.
void check_refused(const Outcome& o, const std::string& key) {
  EXPECT_EQ(o.cli.exit_code, 2) << o.cli.out << o.cli.err;
  EXPECT_NE(o.cli.err.find(key), std::string::npos)
      << "message must name " << key << ": " << o.cli.err;
  EXPECT_TRUE(o.s.is_null()) << "a refused scene writes no summary.json";
}

// An estimate {"value","stderr"} against its expectation. `expected_count` is
// the expected number of counted events over the whole run behind the
// estimate: below 1e-3 the only acceptable outcome is exactly zero; otherwise
// the case must expect enough counts for its reported stderr to mean something.
// Between 1e-3 and 30 expected counts the reported stderr means little (it is
// 0 when nothing was counted), so the count itself is tested against the
// Poisson law at the same two-sided level as 3 sigma (0.27 %).
void expect_estimate(const json& e, double expected, double expected_count, const char* what) {
  const double v = num(e["value"]), se = stderr_or_0(e);
  if (expected_count < 1e-3) {
    EXPECT_EQ(v, 0.0) << what << ": expected " << expected_count << " counts in the run";
    return;
  }
  if (expected_count < 30.0) {
    const double k = std::round(v / expected * expected_count);  // the observed count
    double below = 0, pk = std::exp(-expected_count);            // P(X < k), P(X = k)
    for (int i = 0; i < k; ++i) {
      below += pk;
      pk *= expected_count / (i + 1);
    }
    const double alpha = 0.0027;
    EXPECT_GE(below + pk, alpha / 2) << what << ": " << k << " counts, expected " << expected_count;
    EXPECT_GE(1 - below, alpha / 2) << what << ": " << k << " counts, expected " << expected_count;
    return;
  }
  ASSERT_GT(se, 0.0) << what << " = " << v << ", expected " << expected;
  EXPECT_NEAR(v, expected, 3 * se) << what << " (" << (v - expected) / se << " standard errors)";
}

// A Bernoulli fraction over `n` shots: exactly 0 (or 1) where fewer than 1e-3
// shots are expected to differ, else within 3 reported standard errors.
void expect_fraction(const json& e, double p, double n, const char* what) {
  const double v = num(e["value"]), se = stderr_or_0(e);
  if (p * n < 1e-3) {
    EXPECT_EQ(v, 0.0) << what << ": expected p = " << p;
  } else if ((1 - p) * n < 1e-3) {
    EXPECT_EQ(v, 1.0) << what << ": expected 1 - p = " << 1 - p;
  } else {
    ASSERT_GE(std::min(p, 1 - p) * n, 30.0) << what << ": case design, too few shots";
    ASSERT_GT(se, 0.0) << what;
    EXPECT_NEAR(v, p, 3 * se) << what << " (" << (v - p) / se << " standard errors)";
  }
}

// Work bound of the shot-level SPAD kernels. `events` is the expected number of
// avalanche-capable events (photons + dark counts) per SPAD per window.
// - Active: every examined event is a detection, and detections are at least
//   tau apart, so at most floor(W / tau) + 1 per SPAD per window (a hard bound),
//   and never more than the events (Poisson: mean + 6 sigma over the run).
// - Passive, paralysed (lambda tau > ln 1e30 + ln(1 + lambda W)): the kernel
//   stops at the first event that finds the SPAD dead, so at most 2 per window.
// - Passive otherwise: at most the events.
void expect_bounded_work(const Outcome& o, const char* quenching, double tau, double lambda,
                         double events) {
  const double n = shots(o), w = window_s(o), spads = scene_int(o, "pixel.spads");
  const double examined = static_cast<double>(count(o, "spad_events_examined"));
  const double mu = events * spads * n;
  double bound = mu + 6 * std::sqrt(mu) + 1;
  if (std::string(quenching) == "active" && tau > 0)
    bound = std::min(bound, n * spads * (std::floor(w / tau) + 1));
  if (std::string(quenching) == "passive" &&
      lambda * tau > kLogParalysed + std::log1p(lambda * w) + 1)
    bound = std::min(bound, 2 * n * spads);
  EXPECT_LE(examined, bound) << "SPAD events examined per shot " << examined / n << " > bound "
                             << bound / n;
}

// ---------------------------------------------------------------------------
// Photon and dark rates 1e-2 /s .. 1e13 /s on one SPAD, both quenchings.

struct RateCase {
  const char* name;
  bool dark;  // pixel.dcr instead of background.rate
  const char* quenching;
  double rate_hz;
  bool long_window;  // 1 us x 2^20 = 1.05 s window, for rates that a 64 ns window never sees
  std::uint64_t shots;
};

void PrintTo(const RateCase& c, std::ostream* os) { *os << c.name; }
class Rates : public ::testing::TestWithParam<RateCase> {};

TEST_P(Rates, OutputRateIsTheDeadTimeFormula) {
  const RateCase& c = GetParam();
  const double tau = 15e-9;
  char rate[64];
  std::snprintf(rate, sizeof rate, "%.17g Hz", c.rate_hz);
  std::vector<std::string> o =
      sets({"pixel.spads=1", "pixel.quenching=" + std::string(c.quenching),
            "emitter.pulse_energy=1e-30 J", "readout.estimator=centroid",
            "acquisition.measurements=1", "acquisition.shots=" + std::to_string(c.shots)});
  o = o + (c.dark ? sets({"background.rate=0 Hz", std::string("pixel.dcr=") + rate})
                  : sets({"pixel.dcr=0 Hz", std::string("background.rate=") + rate}));
  if (c.long_window)
    o = o + sets({"tdc.lsb=1 us", "tdc.bits=20", "emitter.repetition_period=1.1 s"});
  const Outcome r = run(c.name, o);
  SCOPED_TRACE(r.command);
  check_run(r);
  if (!r.ok()) return;
  const double lambda = c.rate_hz, w = window_s(r), n = shots(r);
  const bool active = std::string(c.quenching) == "active";
  const double expected = active ? lambda / (1 + lambda * tau) : lambda * std::exp(-lambda * tau);
  expect_estimate(r.s["rates_hz"]["spad_detections"], expected, expected * w * n,
                  "rates_hz.spad_detections");
  expect_bounded_work(r, c.quenching, tau, lambda, lambda * w);
  EXPECT_EQ(num(r.s["budget"][c.dark ? "dark_count_rate_hz" : "background_detection_rate_hz"]),
            lambda);
}

// Shots: enough for >= 30 expected counts (or < 1e-3), few enough for a fraction of a second.
std::vector<RateCase> rate_cases() {
  struct R {
    const char* tag;
    double rate;
    bool long_window;
    std::uint64_t shots;
  };
  const R rates[] = {
      {"1e_2_long", 1e-2, true, 15000},  // 157 counts expected, 16500 s simulated
      {"1_long", 1.0, true, 2000},
      {"1e2_long", 1e2, true, 200},
      {"1e4_long", 1e4, true, 100},
      {"1e_2", 1e-2, false, 100000},  // 6.4e-5 expected: exactly zero
      {"1e5", 1e5, false, 100000},
      {"1e6", 1e6, false, 100000},
      {"1e7", 1e7, false, 50000},
      {"6p67e7_lt1", 1.0 / 15e-9, false, 50000},  // lambda tau = 1
      {"1e8", 1e8, false, 50000},
      {"3p33e8_lt5", 5.0 / 15e-9, false, 50000},  // lambda tau = 5
      {"1e9", 1e9, false, 20000},  // passive: lambda tau = 15, 0.39 expected (Poisson test)
      {"1e10", 1e10, false, 20000},
      {"1e11", 1e11, false, 20000},
      {"6p67e11_lt1e4", 1e4 / 15e-9, false, 20000},  // lambda tau = 1e4
      {"1e12", 1e12, false, 20000},
      {"1e13", 1e13, false, 20000},  // lambda tau = 1.5e5
  };
  static std::vector<std::string> names;
  names.reserve(4 * std::size(rates));
  std::vector<RateCase> out;
  for (bool dark : {false, true})
    for (const char* q : {"active", "passive"})
      for (const R& r : rates) {
        names.push_back(std::string(dark ? "dark_" : "photon_") + q + "_" + r.tag);
        out.push_back({names.back().c_str(), dark, q, r.rate, r.long_window, r.shots});
      }
  return out;
}

INSTANTIATE_TEST_SUITE_P(Stress, Rates, ::testing::ValuesIn(rate_cases()),
                         [](const auto& info) { return std::string(info.param.name); });

// ---------------------------------------------------------------------------
// Dead time 0 and 1 fs: the output rate tends to lambda for both quenchings.

struct DeadTimeCase {
  const char* name;
  const char* quenching;
  const char* dead_time;
  bool dark;
};

void PrintTo(const DeadTimeCase& c, std::ostream* os) { *os << c.name; }
class DeadTime : public ::testing::TestWithParam<DeadTimeCase> {};

TEST_P(DeadTime, RateTendsToLambda) {
  const DeadTimeCase& c = GetParam();
  const double lambda = 1e9;
  std::vector<std::string> o =
      sets({"pixel.spads=1", "pixel.quenching=" + std::string(c.quenching),
            "pixel.dead_time=" + std::string(c.dead_time), "emitter.pulse_energy=1e-30 J",
            "readout.estimator=centroid", "acquisition.measurements=1", "acquisition.shots=20000"});
  o = o + (c.dark ? sets({"background.rate=0 Hz", "pixel.dcr=1e9 Hz"})
                  : sets({"pixel.dcr=0 Hz", "background.rate=1e9 Hz"}));
  const Outcome r = run(c.name, o);
  SCOPED_TRACE(r.command);
  check_run(r);
  if (!r.ok()) return;
  const double tau = std::string(c.dead_time) == "0 s" ? 0.0 : 1e-15;
  const double w = window_s(r), n = shots(r);
  // lambda / (1 + lambda tau) = lambda (1 - 1e-6) at 1 fs; events on the same
  // 1 fs grid point are one (a relative 1e-6 too): both far below 3 SE (~3e-3).
  expect_estimate(r.s["rates_hz"]["spad_detections"], lambda, lambda * w * n,
                  "rates_hz.spad_detections");
  expect_bounded_work(r, c.quenching, tau, lambda, lambda * w);
}

// Regression: active quenching with pixel.dead_time = 0 s never finished its
// first shot (SpadKernel::run_window searched from just below the detection it
// had just made, found it again and appended it forever); fixed in aa71e0e. The
// address-space cap turns a relapse into a quick failure (bad_alloc, exit 1).
INSTANTIATE_TEST_SUITE_P(Stress, DeadTime,
                         ::testing::Values(DeadTimeCase{"active_0s", "active", "0 s", false},
                                           DeadTimeCase{"active_1fs", "active", "1 fs", false},
                                           DeadTimeCase{"passive_0s", "passive", "0 s", false},
                                           DeadTimeCase{"passive_1fs", "passive", "1 fs", false},
                                           DeadTimeCase{"dark_active_0s", "active", "0 s", true},
                                           DeadTimeCase{"dark_active_1fs", "active", "1 fs", true},
                                           DeadTimeCase{"dark_passive_0s", "passive", "0 s", true},
                                           DeadTimeCase{"dark_passive_1fs", "passive", "1 fs",
                                                        true}),
                         [](const auto& info) { return std::string(info.param.name); });

// ---------------------------------------------------------------------------
// TDC LSB 1 ps .. 10 ns: the histogram of the first echo photon, quantised.

struct LsbCase {
  const char* name;
  const char* lsb;
  double lsb_s;
  int bits;
};

void PrintTo(const LsbCase& c, std::ostream* os) { *os << c.name; }
class TdcLsb : public ::testing::TestWithParam<LsbCase> {};

// No background, no dark counts, no jitter: the pixel's first detection is the
// first point of a Poisson process of mean n whose intensity is the Gaussian
// envelope (sigma = 250 ps / 2.3548) centred on the time of flight, so
// P(first <= t) = 1 - exp(-G(t)), G(t) = n (Phi((t - tof)/sigma) - Phi(-tof/sigma)),
// and code k has probability P(first in [k L, (k+1) L)) for any LSB L.
TEST_P(TdcLsb, MeanCodeIsTheQuantisedFirstPhoton) {
  const LsbCase& c = GetParam();
  const Outcome r =
      run(c.name, sets({"tdc.lsb=" + std::string(c.lsb), "tdc.bits=" + std::to_string(c.bits),
                        "background.irradiance=0 W/m^2", "pixel.dcr=0 Hz", "tdc.jitter_fwhm=0 s",
                        "acquisition.measurements=1", "acquisition.shots=100000"}));
  SCOPED_TRACE(r.command);
  check_run(r);
  if (!r.ok()) return;
  const double n_sig = num(r.s["budget"]["signal_detections_per_pulse"]);
  const double tof = num(r.s["budget"]["tof_s"]);
  const double sigma = 250e-12 / kFwhmPerSigma, L = c.lsb_s, w = window_s(r);
  EXPECT_NEAR(w, L * std::ldexp(1.0, c.bits), 1e-12 * w);
  const auto G = [&](double t) { return n_sig * (phi((t - tof) / sigma) - phi(-tof / sigma)); };
  const double p_detect = -std::expm1(-G(w));
  expect_fraction(r.s["detected_fraction"], p_detect, shots(r), "detected_fraction");
  EXPECT_EQ(count(r, "tdc_overflows"), 0u);
  EXPECT_EQ(count(r, "tdc_underflows"), 0u);

  // Expected mean code over the codes that can be hit (+-12 sigma).
  const auto kmin = static_cast<long long>(std::max(0.0, std::floor((tof - 12 * sigma) / L)));
  const auto kmax = static_cast<long long>(std::floor((tof + 12 * sigma) / L));
  double mass = 0, moment = 0;
  for (long long k = kmin; k <= kmax; ++k) {
    const double p = std::exp(-G(k * L)) - std::exp(-G((k + 1) * L));
    mass += p;
    moment += p * static_cast<double>(k);
  }
  const double expected_mean = moment / mass;
  // The observed histogram.
  std::istringstream in(r.histogram);
  std::string line;
  std::getline(in, line);
  double N = 0, s1 = 0, s2 = 0;
  std::uint64_t outside = 0;
  while (std::getline(in, line)) {
    const auto comma = line.find(',');
    const long long k = std::stoll(line.substr(0, comma));
    const double cnt = std::stod(line.substr(comma + 1));
    if (cnt > 0 && (k < kmin || k > kmax)) outside += static_cast<std::uint64_t>(cnt);
    N += cnt;
    s1 += cnt * static_cast<double>(k);
    s2 += cnt * static_cast<double>(k) * static_cast<double>(k);
  }
  EXPECT_EQ(outside, 0u) << "codes beyond tof +- 12 sigma";
  ASSERT_GT(N, 30);
  const double mean = s1 / N, var = std::max(0.0, s2 / N - mean * mean);
  const double se = std::sqrt(var / (N - 1));
  EXPECT_NEAR(mean, expected_mean, 3 * se + 1e-9 * expected_mean)
      << "mean code (LSB " << c.lsb << "), " << (mean - expected_mean) / se << " standard errors";
  expect_bounded_work(r, "active", 15e-9, 0, (n_sig / 8) + 1e-12);
}

INSTANTIATE_TEST_SUITE_P(Stress, TdcLsb,
                         ::testing::Values(LsbCase{"lsb_1ps", "1 ps", 1e-12, 16},
                                           LsbCase{"lsb_10ps", "10 ps", 1e-11, 13},
                                           LsbCase{"lsb_100ps", "100 ps", 1e-10, 10},
                                           LsbCase{"lsb_250ps", "250 ps", 250e-12, 8},
                                           LsbCase{"lsb_1ns", "1 ns", 1e-9, 7},
                                           LsbCase{"lsb_10ns", "10 ns", 1e-8, 4}),
                         [](const auto& info) { return std::string(info.param.name); });

// 24 bits: 16.8 million codes, so histogram.csv lists only the non-zero ones.
TEST(StressTdc, Bits24SparseHistogram) {
  const Outcome r = run(
      "bits24",
      sets({"tdc.lsb=1 ps", "tdc.bits=24", "emitter.repetition_period=20 us", "pixel.spads=1",
            "readout.estimator=centroid", "acquisition.measurements=1", "acquisition.shots=2000"}),
      2048);
  SCOPED_TRACE(r.command);
  check_run(r);  // header, increasing codes, only counts > 0, <= shots + 1 rows, memory O(codes)
  if (!r.ok()) return;
  EXPECT_NEAR(window_s(r), 16.777216e-6, 1e-15);
  EXPECT_GT(count(r, "tdc_codes"), 1000u);
  const double lambda =
      num(r.s["budget"]["background_detection_rate_hz"]) + num(r.s["budget"]["dark_count_rate_hz"]);
  expect_bounded_work(r, "active", 15e-9, lambda, lambda * window_s(r) + 1);
}

// The repetition period must hold the window and the pixel's settling time.
TEST(StressTdc, RepetitionPeriodShorterThanWindowIsRefused) {
  // 10 ns x 2^10 = 10.24 us > the 10 us period: refused by the scene check.
  check_refused(run("rep_short", sets({"tdc.lsb=10 ns", "tdc.bits=10"})),
                "emitter.repetition_period");
  // 160 ns window, period = window: the 15 ns dead time does not settle.
  check_refused(
      run("rep_settle", sets({"tdc.lsb=10 ns", "tdc.bits=4", "emitter.repetition_period=160 ns"})),
      "emitter.repetition_period");
  // ... and with the settling time added it runs.
  const Outcome r =
      run("rep_ok", sets({"tdc.lsb=10 ns", "tdc.bits=4", "emitter.repetition_period=176 ns",
                          "acquisition.measurements=1"}));
  SCOPED_TRACE(r.command);
  check_run(r);
}

// ---------------------------------------------------------------------------
// Distances 1 cm .. 10 km, no background, no dark counts.

struct DistanceCase {
  const char* name;
  const char* distance;
  double z;
};

void PrintTo(const DistanceCase& c, std::ostream* os) { *os << c.name; }
class Distance : public ::testing::TestWithParam<DistanceCase> {};

TEST_P(Distance, DetectedFractionAndNoStopBeyondRange) {
  const DistanceCase& c = GetParam();
  const Outcome r = run(
      c.name, sets({"target.distance=" + std::string(c.distance), "background.irradiance=0 W/m^2",
                    "pixel.dcr=0 Hz", "acquisition.measurements=1", "acquisition.shots=20000"}));
  SCOPED_TRACE(r.command);
  check_run(r);
  if (!r.ok()) return;
  const double z = c.z, tof = num(r.s["budget"]["tof_s"]), w = window_s(r), n = shots(r);
  EXPECT_NEAR(tof, 2 * z / kC, 1e-12 * tof) << "tof_s = 2 z / c";
  // Eq. 9 (circular spot, pulse energy): n(z) = E T rho FF A PDP / (F#^2 (4 z^2 + d^2) pi
  // tan^2(theta/2) h c / lambda).
  const double d = 5e-3, fnum = 6e-3 / d, t = std::tan(1.7 * M_PI / 180 / 2);
  const double photons = 6.2e-12 * 0.66 * 0.75 * 0.265 * 3600e-12 /
                         (fnum * fnum * (4 * z * z + d * d) * M_PI * t * t) / (kH * kC / 405e-9);
  const double n_sig = num(r.s["budget"]["signal_detections_per_pulse"]);
  EXPECT_NEAR(n_sig, 0.25 * photons, 1e-9 * n_sig);
  const double sigma = 250e-12 / kFwhmPerSigma;
  const double in_window = phi((w - tof) / sigma) - phi(-tof / sigma);
  const double p = -std::expm1(-n_sig * in_window);
  expect_fraction(r.s["detected_fraction"], p, n, "detected_fraction");
  if (tof - w > 10 * sigma) {  // beyond the TDC range: a clean "no stop", counted
    EXPECT_EQ(count(r, "no_stop"), r.s["shots"].get<std::uint64_t>());
    EXPECT_EQ(count(r, "spad_detections"), 0u);
    EXPECT_EQ(num(r.s["detected_fraction"]["value"]), 0.0);
  }
  if (z <= 0.01) {
    EXPECT_EQ(num(r.s["detected_fraction"]["value"]), 1.0) << "saturated pixel";
  }
  expect_bounded_work(r, "active", 15e-9, 0, n_sig * in_window / 8);
}

INSTANTIATE_TEST_SUITE_P(
    Stress, Distance,
    ::testing::Values(DistanceCase{"z_1cm", "1 cm", 0.01}, DistanceCase{"z_10cm", "10 cm", 0.1},
                      DistanceCase{"z_1m", "1 m", 1.0}, DistanceCase{"z_5m", "5 m", 5.0},
                      DistanceCase{"z_9m", "9 m", 9.0},     // tof 60 ns of 64
                      DistanceCase{"z_10m", "10 m", 10.0},  // tof 66.7 ns: beyond
                      DistanceCase{"z_100m", "100 m", 100.0}, DistanceCase{"z_1km", "1 km", 1e3},
                      DistanceCase{"z_10km", "10 km", 1e4}),
    [](const auto& info) { return std::string(info.param.name); });

// ---------------------------------------------------------------------------
// Attenuation 1e10 .. 1e15 (seed Fig. 5) with a 1 uJ pulse.

class Attenuation : public ::testing::TestWithParam<double> {};

TEST_P(Attenuation, DetectedFractionIsPoisson) {
  const double a = GetParam();
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g", a);
  // 10 measurements of 1e4 shots: every estimator's statistics are written too.
  const Outcome r = run(std::string("att") + buf,
                        sets({std::string("target.attenuation=") + buf, "emitter.pulse_energy=1 uJ",
                              "background.irradiance=0 W/m^2", "pixel.dcr=0 Hz",
                              "acquisition.shots=10000", "acquisition.measurements=10"}));
  SCOPED_TRACE(r.command);
  check_run(r);
  if (!r.ok()) return;
  const double n_expected = 1e-6 / a / (kH * kC / 405e-9) * 0.25;
  const double n_sig = num(r.s["budget"]["signal_detections_per_pulse"]);
  EXPECT_NEAR(n_sig, n_expected, 1e-12 * n_expected) << "E / attenuation / (h c / lambda) x PDP";
  expect_fraction(r.s["detected_fraction"], -std::expm1(-n_sig), shots(r), "detected_fraction");
  expect_bounded_work(r, "active", 15e-9, 0, n_sig / 8);
}

INSTANTIATE_TEST_SUITE_P(Stress, Attenuation, ::testing::Values(1e10, 1e11, 1e12, 1e13, 1e14, 1e15),
                         [](const auto& info) {
                           return "att_1e" + std::to_string(static_cast<int>(
                                                 std::lround(std::log10(info.param))));
                         });

// ---------------------------------------------------------------------------
// Zero reflectivity, zero PDP.

// No signal, and no background either (Eq. 10 scales with the reflectivity):
// only the dark counts remain, 8 SPADs x 6.8 kHz through the 15 ns dead time.
TEST(StressZero, ReflectivityLeavesOnlyDarkCounts) {
  const Outcome r = run("refl0", sets({"target.reflectivity=0", "acquisition.measurements=1",
                                       "acquisition.shots=100000"}));
  SCOPED_TRACE(r.command);
  check_run(r);
  if (!r.ok()) return;
  const json& b = r.s["budget"];
  EXPECT_EQ(num(b["signal_photons_per_pulse"]), 0.0);
  EXPECT_EQ(num(b["signal_detections_per_pulse"]), 0.0);
  EXPECT_EQ(num(b["background_photon_rate_hz"]), 0.0);
  EXPECT_EQ(num(b["background_detection_rate_hz"]), 0.0);
  EXPECT_EQ(num(r.s["rates_hz"]["photons"]["value"]), 0.0);
  const double dcr = 6.8e3, tau = 15e-9, w = window_s(r), n = shots(r);
  EXPECT_EQ(num(b["dark_count_rate_hz"]), 8 * dcr);
  const double expected = 8 * dcr / (1 + dcr * tau);
  expect_estimate(r.s["rates_hz"]["spad_detections"], expected, expected * w * n,
                  "rates_hz.spad_detections");
  // Active, stationary start: a SPAD stays silent over [0, W] with probability
  // exp(-lambda (W - tau)) / (1 + lambda tau); 8 independent SPADs.
  const double silent = std::exp(-dcr * (w - tau)) / (1 + dcr * tau);
  expect_fraction(r.s["detected_fraction"], 1 - std::pow(silent, 8), n, "detected_fraction");
  expect_bounded_work(r, "active", tau, dcr, dcr * w);
}

// Photons arrive (Eq. 10 background and the echo) but none is detected.
TEST(StressZero, PdpDetectsNothing) {
  const Outcome r = run("pdp0", sets({"pixel.pdp=0", "pixel.dcr=0 Hz", "acquisition.measurements=1",
                                      "acquisition.shots=20000"}));
  SCOPED_TRACE(r.command);
  check_run(r);
  if (!r.ok()) return;
  const json& b = r.s["budget"];
  EXPECT_EQ(num(b["signal_detections_per_pulse"]), 0.0);
  EXPECT_EQ(num(b["background_detection_rate_hz"]), 0.0);
  EXPECT_EQ(count(r, "spad_detections"), 0u);
  EXPECT_EQ(count(r, "spad_events_examined"), 0u);
  EXPECT_EQ(count(r, "no_stop"), r.s["shots"].get<std::uint64_t>());
  EXPECT_EQ(num(r.s["detected_fraction"]["value"]), 0.0);
  // The impinging photons are still counted: background + the echo in the window.
  const double w = window_s(r), n = shots(r);
  const double expected =
      num(b["background_photon_rate_hz"]) + num(b["signal_photons_per_pulse"]) / w;
  EXPECT_GT(num(b["background_photon_rate_hz"]), 1e8);
  expect_estimate(r.s["rates_hz"]["photons"], expected, expected * w * n, "rates_hz.photons");
}

// ---------------------------------------------------------------------------
// Coincidence and OR-tree extremes (8 SPADs).

// Poisson edges of rate lambda, N = 2 within T, window [0, W) that opens empty:
// E[triggers] = lambda int_0^W (1 - exp(-lambda min(t, T))) dt.
double expected_pair_triggers(double lambda, double T, double W) {
  const double q = -std::expm1(-lambda * T);
  return lambda * (T - q / lambda + (W - T) * q);
}

// P(no trigger) for the same edges: given k Poisson points on [0, W], no two
// consecutive ones are within T with probability (1 - (k - 1) T / W)^k
// (uniform spacings), summed over k ~ Poisson(lambda W).
double no_pair_probability(double lambda, double T, double W) {
  const double m = lambda * W;
  double p = 0, log_pk = -m;  // log Poisson(k; m), from k = 0
  for (int k = 0; k < 100000; ++k) {
    if (k > 0) log_pk += std::log(m) - std::log(static_cast<double>(k));
    const double room = 1 - (k - 1) * T / W;
    if (k > 0 && room <= 0) break;
    p += std::exp(log_pk + (k > 0 ? k * std::log(room) : 0.0));
    if (k > m && std::exp(log_pk) < 1e-18) break;
  }
  return p;
}

// Coincidence windows shorter than one TDC LSB (250 ps): triggers only from
// near-simultaneous edges. 1 fs dead times and OR-tree pulses keep the OR-tree
// edges Poisson at the pixel rate.
TEST(StressCoincidence, WindowShorterThanLsb) {
  const double lambda = 1e9;
  for (const char* window : {"10 ps", "1 ps", "0 s"}) {
    SCOPED_TRACE(window);
    const Outcome r = run(
        "coinc", sets({"coincidence.photons=2", std::string("coincidence.window=") + window,
                       "pixel.dead_time=1 fs", "or_tree.pulse_width=1 fs", "background.rate=1e9 Hz",
                       "pixel.dcr=0 Hz", "emitter.pulse_energy=1e-30 J",
                       "acquisition.measurements=1", "acquisition.shots=20000"}));
    SCOPED_TRACE(r.command);
    check_run(r);
    if (!r.ok()) continue;
    const double T = std::string(window) == "10 ps"  ? 10e-12
                     : std::string(window) == "1 ps" ? 1e-12
                                                     : 0.0;
    const double w = window_s(r), n = shots(r);
    const double e = expected_pair_triggers(lambda, T, w);  // per window
    if (T == 0) {
      // Distinct edges are at least 1 fs apart: a closed window of 0 holds one.
      EXPECT_EQ(count(r, "triggers"), 0u) << "coincidence window 0 s";
    } else {
      expect_estimate(r.s["rates_hz"]["triggers"], e / w, e * n, "rates_hz.triggers");
    }
    expect_fraction(r.s["detected_fraction"], 1 - no_pair_probability(lambda, T, w), n,
                    "detected_fraction");
    expect_bounded_work(r, "active", 1e-15, lambda / 8, lambda / 8 * w);
  }
}

TEST(StressCoincidence, MorePhotonsThanSpadsIsRefused) {
  check_refused(run("n9", sets({"coincidence.photons=9"})), "coincidence.photons");
  check_refused(run("n2s1", sets({"coincidence.photons=2", "pixel.spads=1"})),
                "coincidence.photons");
  check_refused(run("n4096", sets({"coincidence.photons=4096", "pixel.spads=4095"})),
                "coincidence.photons");
}

// OR-tree pulses longer than the 15 ns dead time (and than the 64 ns window):
// every SPAD detection is accounted for exactly (check_run), with the Table 1
// background at 8 SPADs.
TEST(StressOrTree, PulsesLongerThanDeadTimeKeepTheBooks) {
  struct C {
    const char* pulse;
    const char* min_pulse;
    const char* min_gap;
  };
  for (const C& c : {C{"20 ns", "0 s", "0 s"}, C{"100 ns", "0 s", "0 s"}, C{"1 us", "0 s", "0 s"},
                     C{"20 ns", "200 ps", "200 ps"}, C{"100 ps", "500 ps", "0 s"}}) {
    SCOPED_TRACE(std::string(c.pulse) + " " + c.min_pulse + " " + c.min_gap);
    const Outcome r =
        run("ortree", sets({std::string("or_tree.pulse_width=") + c.pulse,
                            std::string("or_tree.min_pulse=") + c.min_pulse,
                            std::string("or_tree.min_gap=") + c.min_gap,
                            "acquisition.measurements=1", "acquisition.shots=20000"}));
    SCOPED_TRACE(r.command);
    check_run(r);
    if (!r.ok()) continue;
    EXPECT_GT(count(r, "spad_detections"), 100000u);
    if (std::string(c.min_pulse) == "500 ps") {
      EXPECT_GT(count(r, "or_tree_suppressed"), 0u);
    } else {
      EXPECT_GT(count(r, "or_tree_merged"), 0u);
    }
    const double lambda = (num(r.s["budget"]["background_detection_rate_hz"]) +
                           num(r.s["budget"]["dark_count_rate_hz"])) /
                          8;
    expect_bounded_work(r, "active", 15e-9, lambda, lambda * window_s(r) + 1);
  }
}

// Poisson input (1 fs dead time) of rate lambda into a tree of pulse width d:
// E[pulses] = (1 - e^{-lambda d}) + lambda (W - d) e^{-lambda d} (docs/dsipm.md).
TEST(StressOrTree, LongPulsesMatchTheMergeFormula) {
  const double lambda = 1e8;
  for (double d : {20e-9, 50e-9}) {
    SCOPED_TRACE(d);
    const Outcome r =
        run("ortree_poisson",
            sets({"or_tree.pulse_width=" + std::to_string(d * 1e9) + " ns", "pixel.dead_time=1 fs",
                  "background.rate=1e8 Hz", "pixel.dcr=0 Hz", "emitter.pulse_energy=1e-30 J",
                  "acquisition.measurements=1", "acquisition.shots=20000"}));
    SCOPED_TRACE(r.command);
    check_run(r);
    if (!r.ok()) continue;
    const double w = window_s(r), n = shots(r);
    const double e = -std::expm1(-lambda * d) + lambda * (w - d) * std::exp(-lambda * d);
    expect_estimate(r.s["rates_hz"]["or_tree_pulses"], e / w, e * n, "rates_hz.or_tree_pulses");
    expect_estimate(r.s["rates_hz"]["spad_detections"], lambda, lambda * w * n,
                    "rates_hz.spad_detections");
  }
}

// ---------------------------------------------------------------------------
// 1e7 shots in one run: counters exact, memory independent of the shots.

// ---------------------------------------------------------------------------
// Bounded memory and work per shot whatever the input (issue 9). Each case has a
// memory bound (the address-space cap and peak_rss_mb) and a generous wall-time
// bound for this shared 2-core machine; a regression used to take gigabytes or
// never finish.

double wall_s(const std::function<void()>& f) {
  const auto t0 = std::chrono::steady_clock::now();
  f();
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// Table 1 through a 1 us x 2^18 = 0.26 s window: 4.9e7 SPAD detections in one
// shot, streamed in slices; every estimator. Used to keep 57 B per detection (2.9 GB).
TEST(StressBounds, FiftyMillionDetectionsInOneShotAreNotStored) {
  SKIP_UNDER_ASAN("5e7 detections take 46 s");
  Outcome o;
  const double t = wall_s([&] {
    o = run("huge_shot", sets({"tdc.lsb=1 us", "tdc.bits=18", "emitter.repetition_period=20 s",
                               "acquisition.shots=1", "acquisition.measurements=1"}));
  });
  SCOPED_TRACE(o.command);
  check_run(o);  // peak_rss_mb < 64 + 5 x 8 B x 2^18 = 74 MiB
  if (!o.ok()) return;
  EXPECT_GT(count(o, "spad_detections"), 40000000u)
      << "the case must hold tens of millions of detections";
  expect_bounded_work(o, "active", 15e-9, 0, 1e300);
  EXPECT_LT(t, 150.0) << "wall seconds";
}

// Memory independent of the shots for every estimator (mean_timestamp used to
// keep 8 B per stop: +15 MB per 1e6 shots).
TEST(StressBounds, EveryEstimatorsMemoryIsIndependentOfShots) {
  SKIP_UNDER_ASAN("3e6 shots take 10 s, and ASan's own memory hides the bound");
  const auto scene = sets({"pixel.spads=1", "background.rate=0 Hz", "pixel.dcr=0 Hz",
                           "acquisition.measurements=1", "readout.estimator=all"});
  const Outcome small = run("est_small", scene + sets({"acquisition.shots=10000"}));
  const Outcome big = run("est_big", scene + sets({"acquisition.shots=3000000"}));
  check_run(small);
  check_run(big);
  if (!small.ok() || !big.ok()) return;
  const double grow = num(big.s["peak_rss_mb"]) - num(small.s["peak_rss_mb"]);
  EXPECT_LT(grow, 4.0) << "peak_rss_mb " << num(small.s["peak_rss_mb"]) << " at 1e4 shots, "
                       << num(big.s["peak_rss_mb"]) << " at 3e6 shots";
}

// Memory independent of the measurements for every estimator: the rows go to
// measurements.csv as they come and the assessment keeps running sums (the
// blind count's distances wait in a scratch file). Used to grow 280 B per measurement.
TEST(StressBounds, EveryEstimatorsMemoryIsIndependentOfMeasurements) {
  SKIP_UNDER_ASAN("1e5 measurements take 16 s, and ASan's own memory hides the bound");
  const auto scene = sets({"pixel.spads=1", "acquisition.shots=10", "readout.estimator=all"});
  const Outcome small = run("meas_small", scene + sets({"acquisition.measurements=1000"}));
  const Outcome big = run("meas_big", scene + sets({"acquisition.measurements=100000"}));
  check_run(small);
  check_run(big);
  if (!small.ok() || !big.ok()) return;
  EXPECT_EQ(big.s["measurements"].get<std::uint64_t>(), 100000u);
  const double grow = num(big.s["peak_rss_mb"]) - num(small.s["peak_rss_mb"]);
  EXPECT_LT(grow, 4.0) << "peak_rss_mb " << num(small.s["peak_rss_mb"]) << " at 1e3 measurements, "
                       << num(big.s["peak_rss_mb"]) << " at 1e5 measurements (28 MB before)";
}

struct BoundCase {
  const char* name;
  std::vector<std::string> args;
  const char* refused_key;  // nullptr: must run, within the work bound
  double tau = 15e-9;
  const char* quenching = "active";
};
void PrintTo(const BoundCase& c, std::ostream* os) { *os << c.name; }

class Bounds : public ::testing::TestWithParam<BoundCase> {};

TEST_P(Bounds, RunBoundedOrRefusedWithTheReason) {
  const BoundCase& c = GetParam();
  Outcome o;
  const double t = wall_s([&] {
    o = run(c.name, c.args + sets({"acquisition.shots=10", "acquisition.measurements=1"}));
  });
  SCOPED_TRACE(o.command);
  EXPECT_LT(t, 10.0) << "wall seconds (about 0.1 s each; the unbounded 5e14 echo took 14 s)";
  if (c.refused_key) {
    check_refused(o, c.refused_key);
    return;
  }
  check_run(o);
  if (o.ok()) expect_bounded_work(o, c.quenching, c.tau, 0, 1e300);
}

INSTANTIATE_TEST_SUITE_P(
    Stress, Bounds,
    ::testing::Values(
        // 6.4e16 events per SPAD and window: beyond exact stream indices.
        BoundCase{"dcr_1e24", sets({"pixel.dcr=1e24 Hz"}), "pixel.dcr"},
        BoundCase{"dcr_1e25", sets({"pixel.dcr=1e25 Hz"}), "pixel.dcr"},
        // Saturated: one draw per detection, floor(W / tau) + 1 per SPAD.
        BoundCase{"dcr_1e22", sets({"pixel.dcr=1e22 Hz"}), nullptr},
        // 5e14 signal detections per pulse (Table 1: 0.104 at 6.2 pJ).
        BoundCase{"signal_5e14", sets({"emitter.pulse_energy=29.87 mJ"}), nullptr},
        BoundCase{"divergence_1e_8deg", sets({"emitter.divergence=1e-8 deg"}), nullptr},
        BoundCase{"1J_at_1cm", sets({"emitter.pulse_energy=1 J", "target.distance=1 cm"}), nullptr},
        BoundCase{"1J_attenuation_1", sets({"emitter.pulse_energy=1 J", "target.attenuation=1"}),
                  "emitter.pulse_energy"},
        // The overflowing budget names its key (budget checks); here: refused, exit 2.
        BoundCase{"area_1e300", sets({"pixel.area=1e300 m^2"}), ""},
        BoundCase{"sampling_bin_1fs_1us_pulse",
                  sets({"emitter.sampling_bin=1 fs",
                        "emitter.pulse={shape=\"gaussian\", fwhm=\"1 us\"}"}),
                  "emitter.sampling_bin"},
        // Dead time 0: every event is a step; 6.4e9 per SPAD and shot.
        BoundCase{"dead_time_0_dcr_1e17", sets({"pixel.dead_time=0 s", "pixel.dcr=1e17 Hz"}),
                  "pixel.dcr"},
        // Passive in a huge echo: every photon extends the dead time.
        BoundCase{"passive_signal_5e14",
                  sets({"pixel.quenching=passive", "emitter.pulse_energy=29.87 mJ"}),
                  "emitter.pulse_energy", 15e-9, "passive"},
        // Pin level: one activation per event, refused past 1e7 per shot.
        BoundCase{"pin_dcr_1e21",
                  sets({"pixel.dcr=1e21 Hz"}) + std::vector<std::string>{"--level", "pin"},
                  "pixel.dcr"}),
    [](const auto& info) { return std::string(info.param.name); });

// A traced shot holds its events to draw them: capped at 1e7 per shot.
TEST(StressBounds, TracingAHugeShotIsRefused) {
  const std::string vcd = temp_dir() + "/huge.vcd";
  const Outcome o =
      run("huge_vcd", sets({"tdc.lsb=1 us", "tdc.bits=18", "emitter.repetition_period=20 s",
                            "acquisition.shots=1", "acquisition.measurements=1"}) +
                          std::vector<std::string>{"--vcd", vcd});
  SCOPED_TRACE(o.command);
  check_refused(o, "--vcd");
  EXPECT_FALSE(std::filesystem::exists(vcd)) << "a refused trace leaves no VCD";
  const Outcome small =
      run("small_vcd", sets({"acquisition.shots=10", "acquisition.measurements=1"}) +
                           std::vector<std::string>{"--vcd", temp_dir() + "/small.vcd"});
  EXPECT_EQ(small.cli.exit_code, 0) << small.cli.err;
}

TEST(StressShots, TenMillionShotsInOneRun) {
  SKIP_UNDER_ASAN("1e7 shots take 28 s");
  const auto scene = sets({"pixel.spads=1", "background.rate=0 Hz", "pixel.dcr=0 Hz",
                           "acquisition.measurements=1", "readout.estimator=centroid"});
  const Outcome small = run("shots1e5", scene + sets({"acquisition.shots=100000"}));
  const Outcome big = run("shots1e7", scene + sets({"acquisition.shots=10000000"}));
  {
    SCOPED_TRACE(small.command);
    check_run(small);
  }
  SCOPED_TRACE(big.command);
  check_run(big);
  if (!small.ok() || !big.ok()) return;
  EXPECT_EQ(big.s["shots"].get<std::uint64_t>(), 10000000u);
  EXPECT_EQ(big.s["measurements"].get<std::uint64_t>(), 1u);
  const double n_sig = num(big.s["budget"]["signal_detections_per_pulse"]);
  expect_fraction(big.s["detected_fraction"], -std::expm1(-n_sig), shots(big), "detected_fraction");
  // One SPAD, no background: one detection per detected shot, no overflow
  // beyond the jitter's reach, the same counts at every stage.
  EXPECT_EQ(count(big, "spad_detections"), count(big, "spad_events_examined"));
  EXPECT_EQ(count(big, "or_tree_pulses"), count(big, "spad_detections"));
  EXPECT_EQ(count(big, "triggers"), count(big, "spad_detections"));
  EXPECT_EQ(count(big, "tdc_codes") + count(big, "tdc_overflows") + count(big, "tdc_underflows"),
            count(big, "spad_detections"));
  expect_bounded_work(big, "active", 15e-9, 0, n_sig);
  // Memory does not grow with the shots: within a few MB of the 1e5-shot run.
  // (Regression: every histogrammed shot's measured time used to be kept for the
  // mean_timestamp estimator whatever the estimator, +15 MB at 1e7 shots.)
  // Not under ASan: its quarantine of freed blocks (256 MB) fills with the shots.
  const double grow = num(big.s["peak_rss_mb"]) - num(small.s["peak_rss_mb"]);
  if (!kAsan) {
    EXPECT_LT(grow, 4.0) << "peak_rss_mb " << num(small.s["peak_rss_mb"]) << " at 1e5 shots, "
                         << num(big.s["peak_rss_mb"]) << " at 1e7 shots";
  }
}

}  // namespace

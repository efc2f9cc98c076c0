// Seed Fig. 14 and 15 as regression tests (numbers in docs/dsipm.md): without
// correlation the histogram is background pile-up at the window start; with
// N = 2 within 2.3 ns the echo stands out of it, and the readout finds it
// within the jitter.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>
#include <sstream>

#include "cli.hpp"

namespace {

struct Figure {
  std::vector<long long> counts;
  double tof_code = 0, jitter_fwhm_codes = 0;
  double distance_m = 0, truth_m = 0;  // the matched filter's mean over the measurements
};

Figure run(const std::string& name) {
  const std::string dir = temp_dir() + "/" + name;
  const CliResult r =
      run_cli({"run", DTOFSIM_SOURCE_DIR "/stimuli/tontini2020_" + name + ".toml", "--out", dir});
  EXPECT_EQ(r.exit_code, 0) << r.err;
  const auto s = nlohmann::json::parse(read_file(dir + "/summary.json"));
  const double lsb = 250e-12;  // both scenes
  Figure f;
  // The true time of flight as the TDC sees it: plus the OR-tree's latency.
  f.tof_code = (s["budget"]["tof_s"].get<double>() + s["or_tree_latency_s"].get<double>()) / lsb;
  f.jitter_fwhm_codes = 1500e-12 / lsb;
  f.distance_m = s["readout"]["matched_filter"]["distance_m"]["value"].get<double>();
  f.truth_m = 299792458.0 * s["budget"]["tof_s"].get<double>() / 2;
  std::istringstream csv(read_file(dir + "/histogram.csv"));
  std::string line;
  std::getline(csv, line);
  while (std::getline(csv, line)) f.counts.push_back(std::stoll(line.substr(line.find(',') + 1)));
  return f;
}

// Counts within half a jitter FWHM of `code`.
double counts_around(const Figure& f, double code) {
  double n = 0;
  for (std::size_t k = 0; k < f.counts.size(); ++k)
    if (std::abs(static_cast<double>(k) + 0.5 - code) <= f.jitter_fwhm_codes / 2)
      n += static_cast<double>(f.counts[k]);
  return n;
}

// The echo stands out: the counts within half a jitter FWHM of the time of
// flight exceed those of as many codes at the window start by more than 5
// standard deviations of their (Poisson) difference (Fig. 15: z = 34 on the
// shipped scene; Fig. 14: z = -6.6, the start holds more).
::testing::AssertionResult echo_stands_out(const Figure& f) {
  const double echo = counts_around(f, f.tof_code);
  const double start = counts_around(f, f.jitter_fwhm_codes / 2);
  const double z = (echo - start) / std::sqrt(echo + start);
  return (z > 5 ? ::testing::AssertionSuccess() : ::testing::AssertionFailure())
         << "echo region " << echo << " counts, window start " << start << ", z = " << z;
}

// The readout's distance within a jitter FWHM (0.22 m) of the truth: the
// OR-tree's merging pulls it early by about 0.15 m (docs/dsipm.md; 1.747 +-
// 0.012 m for 1.9 m on the shipped scene), inside it.
::testing::AssertionResult found_at_the_truth(const Figure& f, double tolerance_m) {
  return (std::abs(f.distance_m - f.truth_m) <= tolerance_m ? ::testing::AssertionSuccess()
                                                            : ::testing::AssertionFailure())
         << "matched filter " << f.distance_m << " m, truth " << f.truth_m << " m, tolerance "
         << tolerance_m << " m";
}

const double kJitterFwhmM = 299792458.0 * 1500e-12 / 2;

// Fig. 14 is the negative twin of Fig. 15: without coincidence the echo does
// not stand out of the pile-up, and the readout misses it even with 4 times
// the tolerance (0.31 m for 1.9 m).
TEST(DsipmFigures, Fig14EchoDoesNotStandOutOfThePileUp) {
  const Figure f = run("fig14");
  ASSERT_EQ(f.counts.size(), 256u);
  EXPECT_FALSE(echo_stands_out(f));
  EXPECT_FALSE(found_at_the_truth(f, 4 * kJitterFwhmM));
}

TEST(DsipmFigures, Fig15EchoStandsOutAndIsFoundAtTheTimeOfFlight) {
  const Figure f = run("fig15");
  ASSERT_EQ(f.counts.size(), 256u);
  EXPECT_TRUE(echo_stands_out(f));
  EXPECT_TRUE(found_at_the_truth(f, kJitterFwhmM));
}

}  // namespace

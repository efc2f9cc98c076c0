// Seed Fig. 14 and 15 as regression tests (numbers in docs/dsipm.md): without
// correlation the histogram's maximum is background pile-up at the window
// start; with N = 2 within 2.3 ns it sits at the echo, within the jitter.
#include <gtest/gtest.h>

#include <algorithm>
#include <nlohmann/json.hpp>
#include <sstream>

#include "cli.hpp"

namespace {

struct Figure {
  std::vector<long long> counts;
  double tof_code = 0, jitter_fwhm_codes = 0;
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
  std::istringstream csv(read_file(dir + "/histogram.csv"));
  std::string line;
  std::getline(csv, line);
  while (std::getline(csv, line)) f.counts.push_back(std::stoll(line.substr(line.find(',') + 1)));
  return f;
}

long long argmax(const std::vector<long long>& v) {
  return std::max_element(v.begin(), v.end()) - v.begin();
}

// The histogram's maximum within `codes` of the time of flight.
::testing::AssertionResult maximum_near_tof(const Figure& f, double codes) {
  const double peak = static_cast<double>(argmax(f.counts));
  return (std::abs(peak - f.tof_code) <= codes ? ::testing::AssertionSuccess()
                                               : ::testing::AssertionFailure())
         << "maximum at code " << peak << ", time of flight at code " << f.tof_code
         << ", tolerance " << codes;
}

// Fig. 14 is the negative twin of Fig. 15: the same check fails without
// coincidence, even with 4 times the tolerance.
TEST(DsipmFigures, Fig14EchoDoesNotStandOutOfThePileUp) {
  const Figure f = run("fig14");
  ASSERT_EQ(f.counts.size(), 256u);
  EXPECT_FALSE(maximum_near_tof(f, 4 * f.jitter_fwhm_codes));
}

TEST(DsipmFigures, Fig15MaximumSitsAtTheTimeOfFlight) {
  const Figure f = run("fig15");
  ASSERT_EQ(f.counts.size(), 256u);
  EXPECT_TRUE(maximum_near_tof(f, f.jitter_fwhm_codes));
}

}  // namespace

// Golden VCD of a short fixed-seed run of the d-SiPM pixel (seed Fig. 15
// scene, traced shots 7, 16 and 20, each with photons, triggers and a stop),
// compared from $timescale on (the header carries a date).
// After an intended change: scripts/update-golden, and review the diff.
#include <gtest/gtest.h>

#include <sstream>

#include "cli.hpp"

namespace {

std::string from_timescale(const std::string& path) {
  const std::string text = read_file(path);
  const auto at = text.find("$timescale");
  return at == std::string::npos ? "" : text.substr(at);
}

TEST(GoldenVcd, DsipmPixelMatchesTheGolden) {
  const std::string out = temp_dir() + "/golden";
  const CliResult r =
      run_cli({"run", DTOFSIM_SOURCE_DIR "/stimuli/tontini2020_fig15.toml", "--out", out, "--set",
               "acquisition.shots=21", "--set", "acquisition.measurements=1", "--vcd",
               out + "/run.vcd", "--vcd-shots", "7,16,20"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::string golden =
      from_timescale(DTOFSIM_SOURCE_DIR "/tests/golden/dsipm_fig15_3shots.golden");
  ASSERT_FALSE(golden.empty());
  const std::string got = from_timescale(out + "/run.vcd");
  if (got != golden) {
    std::istringstream a(got), b(golden);
    std::string la, lb;
    for (int line = 1;; ++line) {
      const bool more_a = static_cast<bool>(std::getline(a, la));
      const bool more_b = static_cast<bool>(std::getline(b, lb));
      if (!more_a) la = "<end>";
      if (!more_b) lb = "<end>";
      if (la != lb) {
        ADD_FAILURE() << "first difference at line " << line << " after $timescale: got '" << la
                      << "', golden '" << lb << "'";
        break;
      }
    }
  }
}

}  // namespace

// The VCD of a run: GTKWave's vcd2fst accepts it, and the TDC code it shows is
// the one the histogram got.
#include <gtest/gtest.h>

#include <sstream>

#include "cli.hpp"
#include "vcd.hpp"

namespace {

const std::string kScene = DTOFSIM_SOURCE_DIR "/stimuli/tontini2020_table1.toml";

// Last value of the VCD integer `name` (-2 if it is never set to a number).
long long last_value(const std::string& vcd, const std::string& name) {
  long long value = -2, v = 0;
  for (const VcdChange& c : parse_vcd(vcd).changes)
    if (c.name == name && vcd_integer(c.value, &v)) value = v;
  return value;
}

TEST(Vcd, ConvertsToFstAndShowsTheHistogrammedCode) {
  const std::string out = temp_dir() + "/vcd";
  const std::string vcd = out + "/pixel.vcd";
  const CliResult r =
      run_cli({"run", kScene, "--out", out, "--vcd", vcd, "--vcd-shots", "1", "--set",
               "acquisition.shots=1", "--set", "acquisition.measurements=1"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const CliResult fst = run_process({"vcd2fst", vcd, out + "/pixel.fst"});
  ASSERT_EQ(fst.exit_code, 0) << fst.err;

  std::istringstream hist(read_file(out + "/histogram.csv"));
  std::string line;
  std::getline(hist, line);
  long long code = -1;
  while (std::getline(hist, line)) {
    const auto comma = line.find(',');
    if (std::stoll(line.substr(comma + 1)) > 0) code = std::stoll(line.substr(0, comma));
  }
  ASSERT_GE(code, 0) << "the traced shot had no TDC code; the background should make one certain";
  EXPECT_EQ(last_value(read_file(vcd), "pixel.tdc.code"), code);
}

}  // namespace

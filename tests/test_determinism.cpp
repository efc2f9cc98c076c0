// The same scene and seed give byte-identical outputs (cost fields aside:
// runtime_s, peak_rss_mb, counts.spad_events_examined, and the provenance of how
// the run was started: command line, level, start time) across repeated runs and
// across the two abstraction levels.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>
#include <sstream>

#include "cli.hpp"

namespace {

struct Outputs {
  nlohmann::json summary;
  std::string histogram, measurements;
};

Outputs run(const std::string& tag, const std::string& level) {
  const std::string dir = temp_dir() + "/" + tag;
  const CliResult r = run_cli({"run", DTOFSIM_SOURCE_DIR "/stimuli/tontini2020_fig15.toml",
                               "--level", level, "--out", dir, "--set", "acquisition.shots=500",
                               "--set", "acquisition.measurements=8"});
  EXPECT_EQ(r.exit_code, 0) << r.err;
  Outputs o{nlohmann::json::parse(read_file(dir + "/summary.json")),
            read_file(dir + "/histogram.csv"), read_file(dir + "/measurements.csv")};
  o.summary.erase("runtime_s");
  o.summary.erase("peak_rss_mb");
  for (const char* run_specific : {"command_line", "level", "started_utc"})  // how it was started
    o.summary["provenance"].erase(run_specific);
  o.summary["counts"].erase("spad_events_examined");
  return o;
}

TEST(Determinism, RepeatedRunsAndBothLevelsGiveIdenticalOutputs) {
  const Outputs a = run("first", "shot"), b = run("again", "shot"), pin = run("pin", "pin");
  EXPECT_GT(a.summary["counts"]["tdc_codes"].get<int>(), 100);
  for (const Outputs* o : {&b, &pin}) {
    EXPECT_EQ(a.summary.dump(), o->summary.dump());
    EXPECT_EQ(a.histogram, o->histogram);
    EXPECT_EQ(a.measurements, o->measurements);
  }
}

}  // namespace

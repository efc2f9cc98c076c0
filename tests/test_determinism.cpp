// The same scene and seed give byte-identical outputs (cost fields aside:
// runtime_s, peak_rss_mb, counts.spad_events_examined, and the provenance of how
// the run was started: command line, level, batch, start time) across repeated
// runs, across the two abstraction levels and across shot-level batch sizes.
#include <gtest/gtest.h>

#include <algorithm>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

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
  for (const char* run_specific :
       {"command_line", "level", "batch", "started_utc"})  // how it was started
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

std::string from_timescale(const std::string& vcd) {  // the header carries a date
  const auto at = vcd.find("$timescale");
  return at == std::string::npos ? "" : vcd.substr(at);
}

// convergence.csv less its runtime_s column (the second).
std::string without_runtime(const std::string& csv) {
  std::istringstream in(csv);
  std::string line, out;
  while (std::getline(in, line)) {
    const auto a = line.find(','), b = line.find(',', a + 1);
    out += line.substr(0, a) + line.substr(b) + "\n";
  }
  return out;
}

// Shots per activation change nothing: batch 1, an odd 7 and the default,
// with traced shots inside and across batches, a shot log, several
// measurements and a convergence target that stops the run inside a batch
// (the odd size is 7, or 11 or 13 if 7 divides the shots run).
TEST(Determinism, BatchSizeChangesNoOutput) {
  struct Run {
    Outputs o;
    std::string shots, convergence, vcd;
  };
  const std::string scene = DTOFSIM_SOURCE_DIR "/stimuli/tontini2020_fig15.toml";
  const auto run_batch = [&scene](const std::string& batch) {
    const std::string dir = temp_dir() + "/batch_" + (batch.empty() ? "default" : batch);
    std::vector<std::string> args{"run",
                                  scene,
                                  "--out",
                                  dir,
                                  "--set",
                                  "acquisition.shots=100",
                                  "--set",
                                  "acquisition.measurements=30",
                                  "--target-rel-error",
                                  "0.2",
                                  "--shot-log",
                                  dir + "/shots.csv",
                                  "--vcd",
                                  dir + "/w.vcd",
                                  "--vcd-shots",
                                  "0,6-8,63-65,127,1999"};
    if (!batch.empty()) args.insert(args.end(), {"--batch", batch});
    const CliResult r = run_cli(args);
    EXPECT_EQ(r.exit_code, 0) << r.err;
    Run x{{nlohmann::json::parse(read_file(dir + "/summary.json")),
           read_file(dir + "/histogram.csv"), read_file(dir + "/measurements.csv")},
          read_file(dir + "/shots.csv"),
          without_runtime(read_file(dir + "/convergence.csv")),
          from_timescale(read_file(dir + "/w.vcd"))};
    x.o.summary.erase("runtime_s");
    x.o.summary.erase("peak_rss_mb");
    for (const char* run_specific : {"command_line", "batch", "started_utc"})
      x.o.summary["provenance"].erase(run_specific);
    return x;
  };
  const Run one = run_batch("1");
  const long shots_run = std::count(one.shots.begin(), one.shots.end(), '\n') - 1;
  EXPECT_LT(shots_run, 3000) << "the target should stop the run early";
  EXPECT_NE(shots_run % 64, 0) << "the run should stop inside a batch of the default size";
  int odd = 13;
  for (int b : {11, 7})
    if (shots_run % b != 0) odd = b;
  const Run odd_run = run_batch(std::to_string(odd)), dflt = run_batch("");
  EXPECT_NE(one.vcd.find('#'), std::string::npos);
  for (const Run* x : {&odd_run, &dflt}) {
    EXPECT_EQ(one.o.summary.dump(), x->o.summary.dump());
    EXPECT_EQ(one.o.histogram, x->o.histogram);
    EXPECT_EQ(one.o.measurements, x->o.measurements);
    EXPECT_EQ(one.shots, x->shots);
    EXPECT_EQ(one.convergence, x->convergence);
    EXPECT_EQ(one.vcd, x->vcd);
  }
}

}  // namespace

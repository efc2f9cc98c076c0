// `dtofsim run -j N`: every output is byte for byte the same for N = 1, 2, 3
// (summary.json but for its runtime and provenance fields, convergence.csv
// but for its runtime column, the VCD from $timescale on), at both levels,
// with and without a convergence target; a different seed does differ (the
// comparison can fail). Signals and a killed worker end a -j run as
// documented (docs/robustness.md), with no worker left behind.
#include <gtest/gtest.h>

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <functional>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "cli.hpp"

namespace {

namespace fs = std::filesystem;
using namespace std::chrono_literals;

const std::string kFig15 = DTOFSIM_SOURCE_DIR "/stimuli/tontini2020_fig15.toml";
const std::string kTable1 = DTOFSIM_SOURCE_DIR "/stimuli/tontini2020_table1.toml";

// Every output of a run, as the comparison sees it.
struct Outputs {
  std::string summary, histogram, measurements, shots, convergence, vcd;
};

std::string without_column(const std::string& csv, std::size_t column) {
  std::istringstream in(csv);
  std::string line, out;
  while (std::getline(in, line)) {
    std::vector<std::string> cells;
    std::stringstream row(line);
    for (std::string c; std::getline(row, c, ',');) cells.push_back(c);
    for (std::size_t i = 0; i < cells.size(); ++i)
      if (i != column) out += cells[i] + ",";
    out += "\n";
  }
  return out;
}

// Traces shots 0, 3 and 41, and `last` too.
Outputs run_with(const std::string& scene, const std::string& tag,
                 const std::vector<std::string>& extra, const std::string& last = "") {
  const std::string dir = temp_dir() + "/" + tag;
  std::vector<std::string> args{"run",         scene,
                                "--out",       dir,
                                "--shot-log",  dir + "/s.csv",
                                "--vcd",       dir + "/w.vcd",
                                "--vcd-shots", "0,3,41" + (last.empty() ? "" : "," + last)};
  args.insert(args.end(), extra.begin(), extra.end());
  const CliResult r = run_cli(args);
  EXPECT_EQ(r.exit_code, 0) << r.err;
  nlohmann::json s = nlohmann::json::parse(read_file(dir + "/summary.json"));
  for (const char* cost : {"runtime_s", "peak_rss_mb"}) s.erase(cost);
  s.erase("provenance");  // how it was started: the command line, the time
  const std::string vcd = read_file(dir + "/w.vcd");
  return {s.dump(1),
          read_file(dir + "/histogram.csv"),
          read_file(dir + "/measurements.csv"),
          read_file(dir + "/s.csv"),
          without_column(read_file(dir + "/convergence.csv"), 1),     // its runtime_s
          vcd.substr(std::min(vcd.find("$timescale"), vcd.size()))};  // the header has a date
}

void expect_same(const Outputs& a, const Outputs& b, const std::string& what) {
  EXPECT_EQ(a.summary, b.summary) << what;
  EXPECT_EQ(a.histogram, b.histogram) << what;
  EXPECT_EQ(a.measurements, b.measurements) << what;
  EXPECT_EQ(a.shots, b.shots) << what;
  EXPECT_EQ(a.convergence, b.convergence) << what;
  EXPECT_EQ(a.vcd, b.vcd) << what;
}

struct Case {
  const char* name;
  std::string scene;
  std::vector<std::string> args;
  bool target;
  std::string last_traced;  // with a target: a shot beyond where it stops
};

void PrintTo(const Case& c, std::ostream* os) { *os << c.name; }

class Jobs : public ::testing::TestWithParam<Case> {};

TEST_P(Jobs, OutputsAreIdenticalForOneTwoAndThreeWorkers) {
  const Case& c = GetParam();
  const auto run_j = [&](const char* j) {
    std::vector<std::string> a = c.args;
    a.insert(a.end(), {"-j", j});
    return run_with(c.scene, std::string(c.name) + "_j" + j, a, c.last_traced);
  };
  const Outputs one = run_j("1");
  ASSERT_FALSE(one.summary.empty());
  const auto s = nlohmann::json::parse(one.summary);
  ASSERT_GE(s["measurements"].get<int>(), 3) << "several measurements";
  EXPECT_GT(s["counts"]["tdc_codes"].get<int>(), 100);
  EXPECT_NE(one.vcd.find('#'), std::string::npos) << "the VCD holds traced shots";
  if (c.target)  // the target ends the run early: the units beyond it are abandoned
    EXPECT_LT(s["shots"].get<std::uint64_t>(), s["shots_planned"].get<std::uint64_t>());
  else EXPECT_EQ(s["shots"].get<std::uint64_t>(), s["shots_planned"].get<std::uint64_t>());
  expect_same(one, run_j("2"), "-j 2");
  expect_same(one, run_j("3"), "-j 3");
}

INSTANTIATE_TEST_SUITE_P(
    Levels, Jobs,
    ::testing::Values(Case{"shot", kFig15,
                           set_args({"acquisition.shots=400", "acquisition.measurements=6"}), false,
                           ""},
                      Case{"pin",
                           kFig15,
                           {"--level", "pin", "--set", "acquisition.shots=250", "--set",
                            "acquisition.measurements=5"},
                           false,
                           ""},
                      // The time sums shift into the histogram's frame in each worker too.
                      Case{"shot_round", kTable1,
                           set_args({"acquisition.shots=300", "acquisition.measurements=5",
                                     "tdc.quantization=round"}),
                           false, ""},
                      Case{"shot_target",
                           kTable1,
                           {"--set", "acquisition.shots=200", "--set",
                            "acquisition.measurements=400", "--target-rel-error", "0.12"},
                           true,
                           "79999"},
                      Case{"pin_target",
                           kTable1,
                           {"--level", "pin", "--set", "acquisition.shots=60", "--set",
                            "acquisition.measurements=100", "--target-rel-error", "0.3"},
                           true,
                           "5999"}),
    [](const auto& info) { return std::string(info.param.name); });

// The negative twin: the comparison sees a run with another seed.
TEST(Jobs, ADifferentSeedGivesDifferentOutputs) {
  const auto args = [](const char* seed) {
    return std::vector<std::string>{"-j",    "2",
                                    "--set", "acquisition.shots=400",
                                    "--set", "acquisition.measurements=6",
                                    "--set", std::string("acquisition.seed=") + seed};
  };
  const Outputs a = run_with(kFig15, "seed1", args("1")), b = run_with(kFig15, "seed2", args("2"));
  EXPECT_NE(a.histogram, b.histogram);
  EXPECT_NE(a.measurements, b.measurements);
  EXPECT_NE(a.shots, b.shots);
  EXPECT_NE(a.summary, b.summary);
}

TEST(Jobs, BadValuesAreRefused) {
  for (const char* j : {"0", "-1", "two", "1.5", "", "100000", "99999999999999999999"}) {
    const CliResult r = run_cli({"run", kFig15, "-j", j, "--out", temp_dir() + "/bad"});
    EXPECT_EQ(r.exit_code, 2) << j;
    EXPECT_NE(r.err.find("--jobs needs a whole number from 1 to 1024"), std::string::npos)
        << j << ": " << r.err;
  }
  EXPECT_FALSE(fs::exists(temp_dir() + "/bad"));
}

// Each warning once, from the parent: a static one (the echo beyond the TDC
// range) and one found after the run (no trigger at all).
TEST(Jobs, WarningsArePrintedOnceAsWithOneWorker) {
  const auto stderr_of = [](const char* j) {
    const CliResult r =
        run_cli({"run", kTable1, "-j", j, "--quiet", "--out", temp_dir() + "/warn" + j, "--set",
                 "tdc.bits=3", "--set", "emitter.pulse_energy=1e-30 J", "--set",
                 "background.rate=0 Hz", "--set", "pixel.dcr=0 Hz", "--set",
                 "acquisition.shots=100", "--set", "acquisition.measurements=5"});
    EXPECT_EQ(r.exit_code, 0) << r.err;
    return r.err;
  };
  const std::string one = stderr_of("1");
  EXPECT_NE(one.find("beyond the TDC range"), std::string::npos) << one;
  EXPECT_NE(one.find("no trigger in 500 shots"), std::string::npos) << one;
  EXPECT_EQ(stderr_of("3"), one);
}

TEST(Jobs, MoreWorkersThanShotsIsFine) {
  const Outputs a = run_with(kFig15, "few1", {"-j", "1", "--set", "acquisition.shots=2"});
  const Outputs b = run_with(kFig15, "few8", {"-j", "8", "--set", "acquisition.shots=2"});
  expect_same(a, b, "-j 8 on 2 shots");
}

// ---------------------------------------------------------------- signals, failures

std::vector<int> children_of(int pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/task/" + std::to_string(pid) + "/children");
  std::vector<int> out;
  for (int c; in >> c;) out.push_back(c);
  return out;
}

// Processes whose command line names `marker` (the workers are forks of the
// parent: they carry its command line).
int processes_naming(const std::string& marker) {
  int n = 0;
  for (const auto& e : fs::directory_iterator("/proc")) {
    const std::string name = e.path().filename().string();
    if (name.find_first_not_of("0123456789") != std::string::npos) continue;
    std::string cmd = read_file(e.path().string() + "/cmdline");
    if (cmd.find(marker) != std::string::npos) ++n;
  }
  return n;
}

// Starts a long -j 2 run into ROOT/out, waits for its progress line and its
// two workers, calls act(pid, workers), and waits for the end.
CliResult interrupt(const std::string& root,
                    const std::function<void(int, const std::vector<int>&)>& act) {
  const Process p =
      start_process({DTOFSIM_EXE, "run", kTable1, "-j", "2", "--progress", "--out", root + "/out",
                     "--shot-log", root + "/out/s.csv", "--set", "acquisition.shots=1000", "--set",
                     "acquisition.measurements=1e6"});
  const auto deadline = std::chrono::steady_clock::now() + 60s;
  while (read_file(p.err_path).find("shots/s") == std::string::npos &&
         std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(20ms);
  act(p.pid, children_of(p.pid));
  return finish_process(p);
}

TEST(JobsSignals, SigintWritesTheCompletedMeasurementsAndLeavesNoWorker) {
  const std::string root = temp_dir() + "/jobs_int";
  std::vector<int> workers;
  const CliResult r = interrupt(root, [&](int pid, const std::vector<int>& w) {
    workers = w;
    kill(pid, SIGINT);
  });
  EXPECT_EQ(workers.size(), 2u);
  EXPECT_EQ(r.exit_code, 130) << r.err;
  EXPECT_NE(r.err.find("marked \"complete\": false"), std::string::npos) << r.err;
  const auto s = nlohmann::json::parse(read_file(root + "/out/summary.json"));
  EXPECT_EQ(s["complete"], false);
  const std::uint64_t m = s["measurements"], shots = s["shots"];
  EXPECT_GE(m, 1u);
  EXPECT_EQ(shots, 1000 * m);
  // The shot log holds the completed measurements' shots, in order.
  std::istringstream log(read_file(root + "/out/s.csv"));
  std::string line;
  std::getline(log, line);
  std::uint64_t rows = 0;
  while (std::getline(log, line)) EXPECT_EQ(line.substr(0, line.find(',')), std::to_string(rows++));
  EXPECT_EQ(rows, shots);
  EXPECT_EQ(processes_naming(root), 0) << "a worker is left";
  for (int w : workers) EXPECT_NE(kill(w, 0), 0) << "worker " << w << " is left (or a zombie)";
}

TEST(JobsSignals, SigtermWritesNothing) {
  const std::string root = temp_dir() + "/jobs_term";
  const CliResult r = interrupt(root, [](int pid, const std::vector<int>&) { kill(pid, SIGTERM); });
  EXPECT_EQ(r.exit_code, 143) << r.err;
  EXPECT_NE(r.err.find("no outputs written"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(root + "/out"));
  EXPECT_EQ(processes_naming(root), 0) << "a worker is left";
}

TEST(JobsSignals, AKilledWorkerFailsTheRunWithNoOutput) {
  const std::string root = temp_dir() + "/jobs_kill";
  const CliResult r = interrupt(root, [](int, const std::vector<int>& w) {
    ASSERT_FALSE(w.empty());
    kill(w.front(), SIGKILL);
  });
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_NE(r.err.find("was killed by signal 9"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("no outputs written"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(root + "/out"));
  EXPECT_EQ(processes_naming(root), 0) << "a worker is left";
}

// True once `sig` is no longer pending for `pid` (its handler has taken it).
bool delivered(int pid, int sig) {
  for (const auto deadline = std::chrono::steady_clock::now() + 5s;
       std::chrono::steady_clock::now() < deadline; std::this_thread::sleep_for(1ms)) {
    std::istringstream status(read_file("/proc/" + std::to_string(pid) + "/status"));
    bool pending = false;
    for (std::string line; std::getline(status, line);)
      if (line.rfind("SigPnd:", 0) == 0 || line.rfind("ShdPnd:", 0) == 0)
        pending = pending || ((std::stoull(line.substr(7), nullptr, 16) >> (sig - 1)) & 1);
    if (!pending) return true;
  }
  return false;
}

// The parent is held (SIGSTOP) around each SIGINT, so that the second comes
// after the first's handler and, mostly, before the run can act on it.
TEST(JobsSignals, ASecondSigintAbortsAtOnceAndLeavesNoWorker) {
  const std::string root = temp_dir() + "/jobs_twice";
  int aborted = 0;
  for (int attempt = 0; attempt < 3 && aborted == 0; ++attempt) {
    const CliResult r = interrupt(root, [](int pid, const std::vector<int>&) {
      kill(pid, SIGSTOP);
      kill(pid, SIGINT);
      kill(pid, SIGCONT);
      ASSERT_TRUE(delivered(pid, SIGINT));
      kill(pid, SIGSTOP);
      kill(pid, SIGINT);
      kill(pid, SIGCONT);
    });
    EXPECT_EQ(r.exit_code, 130) << r.err;
    // The rare attempt whose first signal had already ended the run: try again.
    if (r.err.find("dtofsim: aborted by a second signal; no outputs written") !=
        std::string::npos) {
      ++aborted;
      EXPECT_FALSE(fs::exists(root + "/out")) << "an abort writes nothing";
    }
    std::this_thread::sleep_for(100ms);  // the workers die with the parent
    EXPECT_EQ(processes_naming(root), 0) << "a worker is left";
    fs::remove_all(root);
  }
  EXPECT_EQ(aborted, 1) << "no attempt saw the second signal abort";
}

}  // namespace

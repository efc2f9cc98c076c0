// SIGINT/SIGTERM during `dtofsim run`. A first SIGINT stops at the next shot
// and writes the completed measurements as a consistent result marked
// "complete": false (exit 130), or nothing if none was complete; a second
// signal aborts at once and writes nothing; SIGTERM writes nothing (exit 143).
// Nothing written means no file, no temporary file and no directory the run
// created. The signals are sent once the child reports progress, i.e. it is
// simulating with its handler installed.
#include <gtest/gtest.h>

#include <signal.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstring>
#include <filesystem>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "cli.hpp"

namespace {

namespace fs = std::filesystem;
using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;

const std::string kTable1 = DTOFSIM_SOURCE_DIR "/stimuli/tontini2020_table1.toml";

struct Interrupted {
  int exit_code = -1;
  double stop_s = -1;  // from the first signal to the exit
  std::string err;
};

// Runs `dtofsim run kTable1 --progress ARGS`, waits for its first progress
// line, sends `signals` (the second one `gap` after the first) and waits.
Interrupted interrupt_run(const std::vector<std::string>& extra, const std::vector<int>& signals,
                          std::chrono::milliseconds gap = 0ms) {
  std::vector<std::string> args{DTOFSIM_EXE, "run", kTable1, "--progress"};
  args.insert(args.end(), extra.begin(), extra.end());
  const Process p = start_process(args);
  const pid_t pid = p.pid;
  const std::string& err_path = p.err_path;

  int status = 0;
  const auto wait_until = [&](Clock::time_point deadline) {
    while (waitpid(pid, &status, WNOHANG) == 0) {
      if (Clock::now() > deadline) return false;
      std::this_thread::sleep_for(10ms);
    }
    return true;
  };
  const auto give_up = [&](const char* why) {
    kill(pid, SIGKILL);
    waitpid(pid, &status, 0);
    ADD_FAILURE() << why << "; stderr: " << read_file(err_path);
    return Interrupted{};
  };
  for (const auto deadline = Clock::now() + 60s;
       read_file(err_path).find("shots/s") == std::string::npos;) {
    if (Clock::now() > deadline || waitpid(pid, &status, WNOHANG) != 0)
      return give_up("no progress line from dtofsim");
    std::this_thread::sleep_for(20ms);
  }
  const auto first = Clock::now();
  for (std::size_t i = 0; i < signals.size(); ++i) {
    if (i > 0) std::this_thread::sleep_for(gap);
    kill(pid, signals[i]);
  }
  if (!wait_until(first + 30s)) return give_up("dtofsim did not stop within 30 s of the signal");
  Interrupted r;
  r.stop_s = std::chrono::duration<double>(Clock::now() - first).count();
  r.exit_code = exit_code_of(status);
  r.err = read_file(err_path);
  return r;
}

// Everything under `root`, relative to it.
std::vector<std::string> files_under(const std::string& root) {
  std::vector<std::string> out;
  std::error_code ec;
  if (fs::exists(root, ec))
    for (const auto& e : fs::recursive_directory_iterator(root))
      out.push_back(fs::relative(e.path(), root).string());
  return out;
}

// The outputs of a run into ROOT/out (ROOT/out and ROOT/vcd do not exist yet).
std::vector<std::string> outputs_into(const std::string& root) {
  return {"--out",       root + "/out", "--vcd",      root + "/vcd/pixel.vcd",
          "--vcd-shots", "2",           "--shot-log", root + "/out/shots.csv"};
}

std::vector<std::string> with(std::vector<std::string> a, const std::vector<std::string>& b) {
  a.insert(a.end(), b.begin(), b.end());
  return a;
}

// A run that writes nothing leaves nothing, not even the directories it created.
void expect_nothing_written(const std::string& root) {
  EXPECT_TRUE(files_under(root).empty())
      << "left behind: " << ::testing::PrintToString(files_under(root));
}

TEST(Signals, FirstSigintWritesTheCompletedMeasurements) {
  const std::string root = temp_dir() + "/int_partial";
  fs::create_directories(root);
  const Interrupted r =
      interrupt_run(with(set_args({"acquisition.shots=1000", "acquisition.measurements=1e6"}),
                         outputs_into(root)),
                    {SIGINT});
  EXPECT_EQ(r.exit_code, 130) << r.err;
  EXPECT_LT(r.stop_s, 3.0) << "a first SIGINT stops at the next shot";
  EXPECT_NE(r.err.find("completed measurements"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("marked \"complete\": false"), std::string::npos) << r.err;

  const std::string summary_text = read_file(root + "/out/summary.json");
  ASSERT_FALSE(summary_text.empty()) << r.err;
  const auto s = nlohmann::json::parse(summary_text);
  EXPECT_EQ(s["complete"], false);
  EXPECT_EQ(s["shots_planned"], 1000000000u);
  const std::uint64_t m = s["measurements"], shots = s["shots"];
  EXPECT_GE(m, 1u);
  EXPECT_EQ(shots, 1000 * m) << "the completed measurements' shots only";
  // Every figure covers those shots: the histogram's codes, the TDC results
  // and the readout.
  const auto& c = s["counts"];
  EXPECT_EQ(c["tdc_codes"].get<std::uint64_t>() + c["tdc_overflows"].get<std::uint64_t>() +
                c["tdc_underflows"].get<std::uint64_t>() + c["no_stop"].get<std::uint64_t>(),
            shots);
  std::istringstream hist(read_file(root + "/out/histogram.csv"));
  std::string line;
  std::getline(hist, line);
  std::uint64_t codes = 0;
  while (std::getline(hist, line)) codes += std::stoull(line.substr(line.find(',') + 1));
  EXPECT_EQ(codes, c["tdc_codes"].get<std::uint64_t>());
  for (const auto& [name, e] : s["readout"].items()) EXPECT_EQ(e["measurements"], m) << name;
  std::istringstream ms(read_file(root + "/out/measurements.csv"));
  std::uint64_t rows = 0;
  while (std::getline(ms, line)) ++rows;
  EXPECT_EQ(rows, m + 1) << "header + one row per completed measurement";
  std::istringstream log(read_file(root + "/out/shots.csv"));
  rows = 0;
  while (std::getline(log, line)) ++rows;
  EXPECT_EQ(rows, shots + 1) << "the shot log holds the completed measurements' shots";
  EXPECT_TRUE(fs::is_regular_file(root + "/vcd/pixel.vcd"));
  EXPECT_TRUE(fs::is_regular_file(root + "/vcd/pixel.gtkw"));
  for (const std::string& f : files_under(root))
    EXPECT_EQ(f.find("partial"), std::string::npos) << f;
}

TEST(Signals, SigintBeforeTheFirstMeasurementWritesNothing) {
  const std::string root = temp_dir() + "/int_none";
  fs::create_directories(root);
  const Interrupted r =
      interrupt_run(with(set_args({"acquisition.shots=100000000", "acquisition.measurements=1"}),
                         outputs_into(root)),
                    {SIGINT});
  EXPECT_EQ(r.exit_code, 130) << r.err;
  EXPECT_LT(r.stop_s, 3.0);
  EXPECT_NE(r.err.find(" of 100000000 shots, before the first measurement was complete; no "
                       "outputs written"),
            std::string::npos)
      << r.err;
  expect_nothing_written(root);
}

TEST(Signals, SigtermStopsTheRunAndWritesNothing) {
  const std::string root = temp_dir() + "/term";
  fs::create_directories(root);
  const Interrupted r =
      interrupt_run(with(set_args({"acquisition.shots=1000", "acquisition.measurements=1e6"}),
                         outputs_into(root)),
                    {SIGTERM});
  EXPECT_EQ(r.exit_code, 143) << r.err;
  EXPECT_NE(r.err.find("dtofsim: interrupted after "), std::string::npos) << r.err;
  EXPECT_NE(r.err.find(" of 1000000000 shots; no outputs written"), std::string::npos) << r.err;
  expect_nothing_written(root);
}

// A run that fails removes its own temporaries and the directories it
// created; a file it did not create (it may be a concurrent run's temporary)
// stays.
TEST(Signals, FailedRunRemovesItsTemporariesAndDirectories) {
  const std::string other = write_temp_file("failed/.histogram.csv.AbC123", "code,count\n");
  const CliResult r = run_cli({"run", kTable1, "--set", "acquisition.shots=1000000000000", "--set",
                               "acquisition.measurements=1", "--out", temp_dir() + "/failed",
                               "--shot-log", temp_dir() + "/failed/shots.csv"});
  EXPECT_EQ(r.exit_code, 2) << r.err;  // beyond SystemC's time range, after the temporaries exist
  EXPECT_EQ(files_under(temp_dir() + "/failed"), std::vector<std::string>{".histogram.csv.AbC123"});

  const std::string root = temp_dir() + "/failed_new";
  const CliResult f = run_cli({"run", kTable1, "--set", "emitter.repetition_period=1 ns", "--out",
                               root + "/a/b", "--shot-log", root + "/log/shots.csv"});
  EXPECT_EQ(f.exit_code, 2) << f.err;
  EXPECT_NE(f.err.find("emitter.repetition_period"), std::string::npos) << f.err;
  EXPECT_FALSE(fs::exists(root)) << ::testing::PrintToString(files_under(root));
}

// ---------------------------------------------------------------- before the simulation

// Starts `dtofsim ARGS` (stderr to a file); `blocked`: with SIGINT and SIGTERM
// blocked, as a parent may leave them, so that a signal sent at once stays
// pending until dtofsim's first instructions take it.
Process spawn(const std::vector<std::string>& args, bool blocked = false) {
  std::vector<std::string> argv{DTOFSIM_EXE};
  argv.insert(argv.end(), args.begin(), args.end());
  return start_process(argv, blocked);
}

// Waits up to `limit` for the child; its exit code (128 + signal if killed),
// -1 (and killed) if it did not end in time.
int wait_for(pid_t pid, std::chrono::duration<double> limit, bool* exited = nullptr) {
  int status = 0;
  for (const auto deadline = Clock::now() + limit; waitpid(pid, &status, WNOHANG) == 0;) {
    if (Clock::now() > deadline) {
      kill(pid, SIGKILL);
      waitpid(pid, &status, 0);
      return -1;
    }
    std::this_thread::sleep_for(5ms);
  }
  if (exited) *exited = WIFEXITED(status);
  return exit_code_of(status);
}

// True once the child sleeps in open() of a FIFO (Linux: wchan wait_for_partner).
bool blocked_on_fifo(pid_t pid) {
  for (const auto deadline = Clock::now() + 10s; Clock::now() < deadline;) {
    if (read_file("/proc/" + std::to_string(pid) + "/wchan") == "wait_for_partner") return true;
    std::this_thread::sleep_for(10ms);
  }
  return false;
}

const std::string kBeforeTheRun =
    "dtofsim: interrupted before the simulation started; no outputs written\n";

// A FIFO nobody writes, as the scene or as a data file the scene names: open()
// blocks; the signal must still end the run at once, with its documented exit.
TEST(Signals, ASignalEndsARunBlockedOpeningAFifo) {
  const std::string root = temp_dir() + "/fifo";
  fs::create_directories(root);
  ASSERT_EQ(mkfifo((root + "/scene.toml").c_str(), 0600), 0);
  ASSERT_EQ(mkfifo((root + "/pulse.csv").c_str(), 0600), 0);
  const std::string scene =
      write_temp_file("fifo/pulse_scene.toml", "[emitter]\npulse = { file = \"pulse.csv\" }\n");
  struct Case {
    std::string scene;
    int signal;
  };
  for (const Case& c : {Case{root + "/scene.toml", SIGTERM}, Case{root + "/scene.toml", SIGINT},
                        Case{scene, SIGTERM}, Case{scene, SIGINT}}) {
    SCOPED_TRACE(c.scene + " " + strsignal(c.signal));
    const Process p = spawn({"run", c.scene, "--out", root + "/out"});
    ASSERT_TRUE(blocked_on_fifo(p.pid)) << "dtofsim did not reach open() of the FIFO";
    const auto sent = Clock::now();
    kill(p.pid, c.signal);
    const int code = wait_for(p.pid, 5s);
    EXPECT_LT(std::chrono::duration<double>(Clock::now() - sent).count(), 1.0);
    EXPECT_EQ(code, 128 + c.signal);
    EXPECT_EQ(read_file(p.err_path), kBeforeTheRun);
    EXPECT_FALSE(fs::exists(root + "/out"));
  }
}

// A signal in the first instant of the process: sent before dtofsim runs a
// single instruction of its own (held pending by the inherited mask), it must
// give the documented code and message; sent a few milliseconds after the
// spawn, the same once dtofsim's handler is in place (before that, the
// loader's default action kills it by the same signal: exit 128 + signal).
TEST(Signals, ASignalRightAfterTheStartGivesTheDocumentedExit) {
  const std::string root = temp_dir() + "/early";
  const std::vector<std::string> args{"run",         kTable1,      "--out",
                                      root + "/out", "--shot-log", root + "/log/shots.csv"};
  for (int sig : {SIGTERM, SIGINT}) {
    SCOPED_TRACE(strsignal(sig));
    const Process p = spawn(args, true);
    kill(p.pid, sig);
    EXPECT_EQ(wait_for(p.pid, 5s), 128 + sig);
    EXPECT_EQ(read_file(p.err_path), kBeforeTheRun);
    expect_nothing_written(root);
  }
  for (int ms : {2, 5, 10, 20, 50}) {
    SCOPED_TRACE(std::to_string(ms) + " ms");
    const Process p = spawn(args);
    std::this_thread::sleep_for(std::chrono::milliseconds(ms));
    kill(p.pid, SIGTERM);
    bool exited = false;
    EXPECT_EQ(wait_for(p.pid, 5s, &exited), 143);
    const std::string err = read_file(p.err_path);
    if (exited) {
      EXPECT_TRUE(err == kBeforeTheRun ||
                  err.find(" shots; no outputs written\n") != std::string::npos)
          << err;
    }
    expect_nothing_written(root);
  }
}

// True once `sig` is no longer pending for the process: its handler has run.
bool delivered(pid_t pid, int sig) {
  for (const auto deadline = Clock::now() + 5s; Clock::now() < deadline;) {
    std::istringstream status(read_file("/proc/" + std::to_string(pid) + "/status"));
    bool pending = false;
    for (std::string line; std::getline(status, line);)
      if (line.rfind("SigPnd:", 0) == 0 || line.rfind("ShdPnd:", 0) == 0)
        pending = pending || (std::stoull(line.substr(7), nullptr, 16) >> (sig - 1) & 1);
    if (!pending) return true;
    std::this_thread::sleep_for(100us);
  }
  return false;
}

// A second signal aborts at once while the first is still ending the run. The
// first one ends even a long pin-level shot within one check (65536 events,
// tens of ms), so the child is held stopped around each signal: the second is
// sent only once the first's handler has run, before the child can act on it.
TEST(Signals, SecondSigintAbortsAtOnceAndWritesNothing) {
  const std::string root = temp_dir() + "/int_twice";
  fs::create_directories(root);
  const std::vector<std::string> args = with(
      with({"run", kTable1, "--level", "pin"},
           set_args({"tdc.bits=20", "emitter.repetition_period=1 ms", "background.rate=1e10 Hz",
                     "acquisition.shots=1", "acquisition.measurements=1000"})),
      outputs_into(root));
  int aborted = 0;
  for (int attempt = 0; attempt < 3 && aborted == 0; ++attempt) {
    const Process p = spawn(args);
    std::this_thread::sleep_for(500ms);  // simulating: the handler is in place
    kill(p.pid, SIGSTOP);
    kill(p.pid, SIGINT);
    kill(p.pid, SIGCONT);
    ASSERT_TRUE(delivered(p.pid, SIGINT));
    kill(p.pid, SIGSTOP);
    kill(p.pid, SIGINT);
    kill(p.pid, SIGCONT);
    EXPECT_EQ(wait_for(p.pid, 10s), 130);
    const std::string err = read_file(p.err_path);
    // The rare attempt whose first signal had already ended the run: try again.
    if (err.find("dtofsim: aborted by a second signal; no outputs written") != std::string::npos)
      ++aborted;
    else EXPECT_NE(err.find("no outputs written"), std::string::npos) << err;
    expect_nothing_written(root);
  }
  EXPECT_EQ(aborted, 1) << "no attempt saw the second signal abort";
}

// A long shot does not delay a signal: the shot level looks between the slices
// of a shot (about 65536 detections per SPAD each), the pin level every 65536
// expected events. One shot of each takes seconds here.
TEST(Signals, ASignalEndsALongShotWithinASecond) {
  struct Case {
    const char* level;
    std::vector<std::string> sets;
  };
  for (const Case& c :
       {Case{"shot", {"tdc.lsb=1 us", "tdc.bits=18", "emitter.repetition_period=20 s"}},
        Case{"pin", {"pixel.dcr=7e10 Hz", "tdc.bits=16", "emitter.repetition_period=20 us"}}}) {
    for (int sig : {SIGINT, SIGTERM}) {
      SCOPED_TRACE(std::string(c.level) + " " + strsignal(sig));
      const std::string root = temp_dir() + "/long_shot";
      std::vector<std::string> args{"run", kTable1, "--level", c.level, "--out", root + "/out"};
      for (const std::string& x :
           with(c.sets, {"acquisition.shots=2", "acquisition.measurements=1"}))
        args.insert(args.end(), {"--set", x});
      // Inside the first shot (each takes seconds): on a loaded machine the
      // program may still be starting after 0.5 s; then wait longer.
      bool inside = false;
      for (auto wait = 500ms; wait <= 4000ms && !inside; wait *= 2) {
        const Process p = spawn(args);
        std::this_thread::sleep_for(wait);
        const auto sent = Clock::now();
        kill(p.pid, sig);
        EXPECT_EQ(wait_for(p.pid, 10s), 128 + sig);
        EXPECT_LT(std::chrono::duration<double>(Clock::now() - sent).count(), 1.0);
        const std::string err = read_file(p.err_path);
        expect_nothing_written(root);
        if (err.find("interrupted before the simulation started") != std::string::npos) continue;
        inside = true;
        EXPECT_NE(err.find("interrupted after 0 of 2 shots"), std::string::npos) << err;
      }
      EXPECT_TRUE(inside) << "the program had not started simulating after 4 s";
    }
  }
}

}  // namespace

// SIGINT/SIGTERM during `dtofsim run`: the run stops at the next shot, writes
// no output and no temporary file, says how far it got, and exits 128 + signal.
// Needs the Sequencer's stop flag (RunOptions::stop_flag) wired to the CLI.
#include <gtest/gtest.h>

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "cli.hpp"

extern char** environ;

namespace {

namespace fs = std::filesystem;
using namespace std::chrono_literals;

struct Interrupted {
  bool killed_early = false;  // died of the signal: its handler was not installed yet
  int exit_code = -1;
  std::string err;
};

// Starts a run far too long to finish, sends `sig` after `delay`, waits for the exit.
Interrupted interrupt_run(const std::string& dir, int sig, std::chrono::milliseconds delay) {
  const std::string err_path = dir + ".err";
  std::vector<std::string> args{DTOFSIM_EXE,
                                "run",
                                DTOFSIM_SOURCE_DIR "/stimuli/tontini2020_table1.toml",
                                "--set",
                                "acquisition.shots=100000000",
                                "--set",
                                "acquisition.measurements=1",
                                "--out",
                                dir,
                                "--vcd",
                                dir + "/pixel.vcd",
                                "--vcd-shots",
                                "2",
                                "--shot-log",
                                dir + "/shots.csv"};
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 1, "/dev/null", O_WRONLY, 0);
  posix_spawn_file_actions_addopen(&actions, 2, err_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC,
                                   0644);
  pid_t pid = 0;
  const int rc = posix_spawn(&pid, DTOFSIM_EXE, &actions, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  EXPECT_EQ(rc, 0);
  if (rc != 0) return {};

  std::this_thread::sleep_for(delay);
  kill(pid, sig);
  int status = 0;
  const auto deadline = std::chrono::steady_clock::now() + 30s;
  while (waitpid(pid, &status, WNOHANG) == 0) {
    if (std::chrono::steady_clock::now() > deadline) {
      kill(pid, SIGKILL);
      waitpid(pid, &status, 0);
      ADD_FAILURE() << "dtofsim did not stop within 30 s of the signal";
      return {};
    }
    std::this_thread::sleep_for(10ms);
  }
  Interrupted r;
  r.killed_early = WIFSIGNALED(status) && WTERMSIG(status) == sig;
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  std::ifstream in(err_path);
  std::ostringstream s;
  s << in.rdbuf();
  r.err = s.str();
  return r;
}

void check_interrupt(int sig, int expected_code, const std::string& tag) {
  // Start-up (scene, elaboration) takes well under 0.5 s, but a loaded machine or a
  // sanitizer build may be slower: a signal that beat the handler is retried later.
  for (auto delay : {500ms, 1500ms, 4000ms}) {
    const std::string dir = temp_dir() + "/" + tag + std::to_string(delay.count());
    const Interrupted r = interrupt_run(dir, sig, delay);
    if (r.killed_early) continue;
    EXPECT_EQ(r.exit_code, expected_code) << r.err;
    EXPECT_NE(r.err.find("dtofsim: interrupted after "), std::string::npos) << r.err;
    EXPECT_NE(r.err.find(" of 100000000 shots; no outputs written"), std::string::npos) << r.err;
    std::vector<std::string> left;
    if (fs::exists(dir))
      for (const auto& e : fs::directory_iterator(dir)) left.push_back(e.path().filename());
    EXPECT_TRUE(left.empty()) << "left behind: " << ::testing::PrintToString(left);
    return;
  }
  FAIL() << "every signal arrived before dtofsim installed its handler";
}

// A run that fails removes the temporary files an earlier, killed run left.
TEST(Signals, FailedRunRemovesStalePartials) {
  const std::string stale = write_temp_file("failed/histogram.csv.partial", "code,count\n");
  const CliResult r = run_cli({"run", DTOFSIM_SOURCE_DIR "/stimuli/tontini2020_table1.toml",
                               "--set", "acquisition.shots=1000000000000", "--set",
                               "acquisition.measurements=1", "--out", temp_dir() + "/failed"});
  EXPECT_EQ(r.exit_code, 2) << r.err;  // beyond SystemC's time range
  EXPECT_FALSE(fs::exists(stale));
}

TEST(Signals, SigintStopsTheRunAndWritesNothing) { check_interrupt(SIGINT, 130, "int"); }
TEST(Signals, SigtermStopsTheRunAndWritesNothing) { check_interrupt(SIGTERM, 143, "term"); }

}  // namespace

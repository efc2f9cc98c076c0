// Issue 9, outputs: an output only ever replaces a regular file or creates
// one (devices, FIFOs, sockets, symlinks and directories at an output path are
// refused with exit 2 and survive untouched); a run writes all of its outputs
// or none (unique temporaries, renamed when all are written, summary.json
// last), also when a write fails or a destination appears during the run;
// concurrent runs do not share temporaries; unwritable places are exit 2.
#include <gtest/gtest.h>

#include <sys/file.h>

#include <fcntl.h>
#include <signal.h>
#include <sys/file.h>
#include <sys/mount.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/sysmacros.h>
#include <sys/un.h>
#include <unistd.h>

#include <chrono>
#include <cstring>
#include <filesystem>
#include <map>
#include <string>
#include <thread>
#include <vector>

#include "cli.hpp"

namespace {

namespace fs = std::filesystem;
using namespace std::chrono_literals;

const std::string kTable1 = DTOFSIM_SOURCE_DIR "/stimuli/tontini2020_table1.toml";
const std::string kOnlyRegular = "; an output only replaces a regular file";

// Would run for minutes: a refusal must come before the first shot. (One
// measurement: 250 of them exceed SystemC's time range, a scene error that
// comes before the outputs are checked.)
std::vector<std::string> long_run(const std::vector<std::string>& extra) {
  std::vector<std::string> a{
      "run",    kTable1, "--set", "acquisition.shots=1e8", "--set", "acquisition.measurements=1",
      "--quiet"};
  a.insert(a.end(), extra.begin(), extra.end());
  return a;
}

// A directory entry as lstat sees it, and a symlink's target and contents.
struct Entry {
  mode_t mode = 0;
  dev_t rdev = 0;
  ino_t ino = 0;
  std::string link, contents;
  bool operator==(const Entry& o) const {
    return mode == o.mode && rdev == o.rdev && ino == o.ino && link == o.link &&
           contents == o.contents;
  }
};
Entry entry(const std::string& path) {
  struct stat st {};
  Entry e;
  if (::lstat(path.c_str(), &st) != 0) return e;
  e = {st.st_mode, st.st_rdev, st.st_ino, "", ""};
  if (S_ISLNK(st.st_mode)) {
    std::error_code ec;
    e.link = fs::read_symlink(path, ec).string();
    if (fs::is_regular_file(path, ec)) e.contents = read_file(path);
  }
  return e;
}

// Everything in a directory (recursively), with its contents if a regular file.
std::map<std::string, std::string> snapshot(const std::string& dir) {
  std::map<std::string, std::string> out;
  std::error_code ec;
  for (const auto& e : fs::recursive_directory_iterator(dir, ec))
    out[fs::relative(e.path(), dir).string()] =
        e.is_regular_file() && !e.is_symlink() ? read_file(e.path().string()) : "(not a file)";
  return out;
}

std::vector<std::string> temporaries_in(const std::string& dir) {
  std::vector<std::string> out;
  for (const auto& [name, unused] : snapshot(dir))
    if (fs::path(name).filename().string()[0] == '.') out.push_back(name);
  return out;
}

TEST(OutputPaths, DevicesFifosSocketsSymlinksAndDirectoriesAreRefusedAndSurvive) {
  const std::string d = temp_dir() + "/special";
  fs::create_directories(d + "/out");
  ASSERT_EQ(::mknod((d + "/null").c_str(), S_IFCHR | 0666, makedev(1, 3)), 0) << strerror(errno);
  ASSERT_EQ(::mknod((d + "/full.gtkw").c_str(), S_IFCHR | 0666, makedev(1, 7)), 0);
  ASSERT_EQ(::mkfifo((d + "/fifo").c_str(), 0600), 0);
  ASSERT_EQ(::mkfifo((d + "/out/histogram.csv").c_str(), 0600), 0);
  const std::string target = write_temp_file("special/target.txt", "keep me\n");
  fs::create_symlink(target, d + "/link");
  fs::create_symlink("/proc/self/fd/1", d + "/stdout");
  fs::create_directories(d + "/out2/summary.json");
  const int sock = ::socket(AF_UNIX, SOCK_STREAM, 0);
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  const std::string sock_path = d + "/sock";
  ASSERT_LT(sock_path.size(), sizeof addr.sun_path);
  std::strcpy(addr.sun_path, sock_path.c_str());
  ASSERT_EQ(::bind(sock, reinterpret_cast<sockaddr*>(&addr), sizeof addr), 0) << strerror(errno);

  const std::string fresh = d + "/fresh/a";  // must not be left behind
  struct Case {
    std::vector<std::string> args;
    std::string path, message;
  };
  const std::vector<Case> cases = {
      {{"--vcd", d + "/null"}, d + "/null", "--vcd '" + d + "/null': is a character device"},
      {{"--vcd", d + "/full.vcd"},
       d + "/full.gtkw",
       "--vcd '" + d + "/full.gtkw': is a character device"},
      {{"--shot-log", d + "/fifo"}, d + "/fifo", "--shot-log '" + d + "/fifo': is a FIFO"},
      {{"--shot-log", d + "/link"}, d + "/link", "--shot-log '" + d + "/link': is a symbolic link"},
      {{"--vcd", d + "/stdout"}, d + "/stdout", "--vcd '" + d + "/stdout': is a symbolic link"},
      {{"--shot-log", d + "/sock"}, d + "/sock", "--shot-log '" + d + "/sock': is a socket"},
      {{"--shot-log", d}, d, "--shot-log '" + d + "': is a directory"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(::testing::PrintToString(c.args));
    const Entry before = entry(c.path), target_before = entry(target);
    std::vector<std::string> args = c.args;
    args.insert(args.end(), {"--out", fresh});
    const CliResult r = run_cli(long_run(args));
    EXPECT_EQ(r.exit_code, 2);
    EXPECT_EQ(r.err, "dtofsim: error: " + c.message + kOnlyRegular + "\n");
    EXPECT_TRUE(entry(c.path) == before) << "the entry changed";
    EXPECT_EQ(read_file(target), "keep me\n");
    EXPECT_TRUE(entry(target) == target_before);
    EXPECT_FALSE(fs::exists(d + "/fresh")) << "an exit-2 error leaves no directory it created";
  }
  // In the --out directory: a FIFO as histogram.csv, a directory as summary.json.
  const CliResult h = run_cli(long_run({"--out", d + "/out"}));
  EXPECT_EQ(h.exit_code, 2);
  EXPECT_EQ(h.err,
            "dtofsim: error: --out '" + d + "/out/histogram.csv': is a FIFO" + kOnlyRegular + "\n");
  EXPECT_TRUE(fs::is_fifo(d + "/out/histogram.csv"));
  const CliResult s = run_cli(long_run({"--out", d + "/out2"}));
  EXPECT_EQ(s.exit_code, 2);
  EXPECT_EQ(s.err, "dtofsim: error: --out '" + d + "/out2/summary.json': is a directory" +
                       kOnlyRegular + "\n");
  EXPECT_EQ(snapshot(d + "/out2"),
            (std::map<std::string, std::string>{{"summary.json", "(not a file)"}}))
      << "nothing else was written";
  // Two outputs at one path.
  const CliResult same = run_cli(long_run({"--out", fresh, "--vcd", d + "/x.gtkw"}));
  EXPECT_EQ(same.exit_code, 2);
  EXPECT_EQ(same.err, "dtofsim: error: --vcd '" + d + "/x.gtkw': the same file as --vcd '" + d +
                          "/x.gtkw'\n");
  const CliResult same2 =
      run_cli(long_run({"--out", fresh, "--shot-log", fresh + "/summary.json"}));
  EXPECT_EQ(same2.exit_code, 2);
  EXPECT_EQ(same2.err, "dtofsim: error: --out '" + fresh +
                           "/summary.json': the same file as --shot-log '" + fresh +
                           "/summary.json'\n");
  EXPECT_FALSE(fs::exists(d + "/fresh"));
  ::close(sock);
}

// Issue 9 section 5: output paths where nothing can be written are exit 2,
// one line naming the option, the path and the reason, before the run.
TEST(OutputPaths, UnwritablePlacesAreBadInput) {
  struct Case {
    std::vector<std::string> args;
    std::string start;  // of the message
  };
  const std::vector<Case> cases = {
      {{"--out", "/dev/null"}, "--out '/dev/null': exists and is not a directory"},
      {{"--out", "/proc/self"}, "--out '/proc/self/histogram.csv': cannot write in '/proc/self': "},
      {{"--out", "/proc/x/y"}, "--out '/proc/x/y': cannot create directory '/proc/x/y': "},
      {{"--out", "/sys"}, "--out '/sys/histogram.csv': cannot write in '/sys': "},
      {{"--out", "/sys/kernel/x"},
       "--out '/sys/kernel/x': cannot create directory '/sys/kernel/x': "},
      {{"--out", temp_dir() + "/w", "--vcd", "/dev/null"},
       "--vcd '/dev/null': is a character device" + kOnlyRegular},
      {{"--out", temp_dir() + "/w", "--shot-log", "/proc/self/fd/1"},
       "--shot-log '/proc/self/fd/1': is a symbolic link" + kOnlyRegular},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(::testing::PrintToString(c.args));
    const CliResult r = run_cli(long_run(c.args));
    EXPECT_EQ(r.exit_code, 2);
    EXPECT_EQ(r.err.rfind("dtofsim: error: " + c.start, 0), 0u) << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
    EXPECT_FALSE(fs::exists(temp_dir() + "/w"));
  }
  EXPECT_TRUE(fs::is_character_file("/dev/null"));
  // A read-only mount (needs CAP_SYS_ADMIN, as CI's root has).
  const std::string ro = temp_dir() + "/ro";
  fs::create_directories(ro);
  if (::mount("none", ro.c_str(), "tmpfs", MS_RDONLY, "size=1m") != 0)
    GTEST_SKIP() << "cannot mount a read-only tmpfs here: " << strerror(errno);
  const CliResult r = run_cli(long_run({"--out", ro + "/o"}));
  const CliResult w = run_cli(long_run({"--out", ro}));
  ::umount(ro.c_str());
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(r.err, "dtofsim: error: --out '" + ro + "/o': cannot create directory '" + ro +
                       "/o': Read-only file system\n");
  EXPECT_EQ(w.exit_code, 2);
  EXPECT_EQ(w.err, "dtofsim: error: --out '" + ro + "/histogram.csv': cannot write in '" + ro +
                       "': Read-only file system\n");
}

std::vector<std::string> run_args(const std::string& dir, int seed, const std::string& log,
                                  int measurements = 30) {
  return {"run",        kTable1,
          "--set",      "acquisition.shots=2000",
          "--set",      "acquisition.measurements=" + std::to_string(measurements),
          "--set",      "acquisition.seed=" + std::to_string(seed),
          "--out",      dir,
          "--shot-log", log,
          "--quiet"};
}

// A write that fails (here: the file size limit, as a full disk would) leaves
// the earlier run's set in the folder whole and no temporary.
TEST(AllOrNone, AFailedWriteLeavesTheEarlierSetWhole) {
  const std::string dir = temp_dir() + "/aon_write";
  ASSERT_EQ(run_cli(run_args(dir, 1, dir + "/shots.csv")).exit_code, 0);
  const auto before = snapshot(dir);
  ASSERT_GT(before.at("shots.csv").size(), 1000000u);
  // 200 blocks (100 or 200 KiB): the summary, histogram and measurements fit,
  // the 60000-shot log does not. SIGXFSZ ignored: write() fails with EFBIG.
  std::vector<std::string> argv{"/bin/sh", "-c", "trap '' XFSZ; ulimit -f 200; exec \"$0\" \"$@\"",
                                DTOFSIM_EXE};
  for (const std::string& a : run_args(dir, 2, dir + "/shots.csv")) argv.push_back(a);
  const CliResult r = finish_process(start_process(argv));
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_NE(r.err.find("error writing the shot log"), std::string::npos) << r.err;
  EXPECT_EQ(snapshot(dir), before) << "the earlier set changed, or temporaries are left";
}

// A destination replaced by a FIFO while the run simulates is refused at
// rename time by the same rule: nothing is renamed, the FIFO survives. The run
// is interrupted once the FIFO is there: it commits what it has, as a whole
// run would.
TEST(AllOrNone, ADestinationThatAppearsDuringTheRunIsRefused) {
  const std::string dir = temp_dir() + "/aon_race";
  ASSERT_EQ(run_cli(run_args(dir, 1, dir + "/shots.csv")).exit_code, 0);
  fs::remove(dir + "/shots.csv");
  const auto before = snapshot(dir);
  const Process p = start_process({DTOFSIM_EXE, "run", kTable1, "--set", "acquisition.shots=1000",
                                   "--set", "acquisition.measurements=1000", "--set",
                                   "acquisition.seed=2", "--out", dir, "--progress"});
  ASSERT_TRUE(wait_for_text(p.err_path, "shots/s")) << read_file(p.err_path);
  fs::remove(dir + "/histogram.csv");
  ASSERT_EQ(::mkfifo((dir + "/histogram.csv").c_str(), 0600), 0);
  ::kill(p.pid, SIGINT);  // no need to simulate the rest: an interrupted run commits the same way
  const CliResult r = finish_process(p);
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_NE(
      r.err.find("dtofsim: error: --out '" + dir +
                 "/histogram.csv': is a FIFO (it appeared during the run)" + kOnlyRegular + "\n"),
      std::string::npos)
      << r.err;
  EXPECT_TRUE(fs::is_fifo(dir + "/histogram.csv"));
  auto after = snapshot(dir);
  EXPECT_EQ(after.at("histogram.csv"), "(not a file)");
  after.erase("histogram.csv");
  auto expected = before;
  expected.erase("histogram.csv");
  EXPECT_EQ(after, expected) << "the earlier summary.json and measurements.csv stay";
}

// Concurrent runs writing the same shot log and VCD: unique temporaries, so
// both succeed and the log is exactly one run's.
TEST(AllOrNone, ConcurrentRunsDoNotShareTemporaries) {
  const std::string root = temp_dir() + "/aon_concurrent";
  ASSERT_EQ(run_cli(run_args(root + "/a", 1, root + "/a/shots.csv", 10)).exit_code, 0);
  ASSERT_EQ(run_cli(run_args(root + "/b", 2, root + "/b/shots.csv", 10)).exit_code, 0);
  const std::string log_a = read_file(root + "/a/shots.csv"),
                    log_b = read_file(root + "/b/shots.csv");
  ASSERT_NE(log_a, log_b);
  for (int round = 0; round < 3; ++round) {
    SCOPED_TRACE(round);
    const std::string shared = root + "/shared" + std::to_string(round);
    std::vector<Process> runs;
    for (int seed : {1, 2}) {
      std::vector<std::string> argv{DTOFSIM_EXE};
      for (const std::string& a :
           run_args(shared + "/out" + std::to_string(seed), seed, shared + "/shots.csv", 10))
        argv.push_back(a);
      argv.insert(argv.end(), {"--vcd", shared + "/pixel.vcd"});
      runs.push_back(start_process(argv));
    }
    for (const Process& p : runs) {
      const CliResult r = finish_process(p);
      EXPECT_EQ(r.exit_code, 0) << r.err;
    }
    const std::string log = read_file(shared + "/shots.csv");
    EXPECT_TRUE(log == log_a || log == log_b)
        << "the log is neither run's (" << log.size() << " B)";
    EXPECT_TRUE(temporaries_in(shared).empty()) << ::testing::PrintToString(temporaries_in(shared));
  }
}

// Two runs into one directory must leave one run's whole set: each renames its
// set in under an exclusive flock() of the directory. Held here by the test for
// longer than a run waits (1 s), the lock makes the run fail at its commit with
// nothing renamed: the earlier set stays whole.
TEST(AllOrNone, ARunRenamesItsSetUnderTheDirectoryLock) {
  const std::string dir = temp_dir() + "/aon_lock";
  ASSERT_EQ(run_cli(run_args(dir, 1, dir + "/shots.csv")).exit_code, 0);
  const auto before = snapshot(dir);
  const int lock = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);  // not inherited
  ASSERT_GE(lock, 0);
  ASSERT_EQ(::flock(lock, LOCK_EX), 0);
  const CliResult r = run_cli(run_args(dir, 2, dir + "/shots.csv"));
  ::close(lock);
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_NE(r.err.find("stayed locked by another process for 1 s; nothing was renamed"),
            std::string::npos)
      << r.err;
  EXPECT_EQ(snapshot(dir), before) << "the earlier set changed";
  // Unlocked, the same run goes through.
  EXPECT_EQ(run_cli(run_args(dir, 2, dir + "/shots.csv")).exit_code, 0);
  EXPECT_NE(snapshot(dir).at("shots.csv"), before.at("shots.csv"));
}

// A run killed by SIGKILL leaves no temporary: they are unnamed (O_TMPFILE)
// until the commit names and renames them in one step.
TEST(AllOrNone, AKilledRunLeavesNoTemporary) {
  const std::string dir = temp_dir() + "/aon_kill";
  std::vector<std::string> argv{DTOFSIM_EXE};
  for (const std::string& a : run_args(dir, 1, dir + "/shots.csv")) argv.push_back(a);
  argv.insert(argv.end(),
              {"--vcd", dir + "/vcd/pixel.vcd", "--set", "acquisition.measurements=100000"});
  const Process p = start_process(argv);
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));  // simulating, temporaries open
  ::kill(p.pid, SIGKILL);
  EXPECT_EQ(finish_process(p).exit_code, 128 + SIGKILL);
  std::vector<std::string> files;  // the directories it made stay: a killed process cannot tidy
  for (const auto& [name, content] : snapshot(dir))
    if (content != "(not a file)") files.push_back(name);
  EXPECT_TRUE(files.empty()) << ::testing::PrintToString(files);
}

}  // namespace

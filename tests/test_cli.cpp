// The dtofsim command line through the executable: help, option errors,
// options without effect, output paths checked before the run, progress and
// --quiet, integral numbers for integer keys.
#include <gtest/gtest.h>
#include <signal.h>

#include <filesystem>
#include <string>
#include <vector>

#include "cli.hpp"

namespace {

namespace fs = std::filesystem;

const std::string kTable1 = DTOFSIM_SOURCE_DIR "/stimuli/tontini2020_table1.toml";

// A short run: one measurement of 200 shots.
std::vector<std::string> short_run(std::vector<std::string> extra) {
  std::vector<std::string> a{
      "run", kTable1, "--set", "acquisition.shots=200", "--set", "acquisition.measurements=1"};
  a.insert(a.end(), extra.begin(), extra.end());
  return a;
}

std::size_t count_lines(const std::string& s) {
  std::size_t n = 0;
  for (char c : s) n += c == '\n';
  return n;
}

// An option error: exit 2, one error line and one pointer line, no usage dump.
void expect_usage_error(const std::vector<std::string>& args, const std::string& message,
                        const std::string& pointer) {
  SCOPED_TRACE(::testing::PrintToString(args));
  const CliResult r = run_cli(args);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(r.err, "dtofsim: error: " + message + "\n" + pointer + "\n");
  EXPECT_TRUE(r.out.empty()) << r.out;
}

TEST(Cli, HelpOfEveryCommandExitsZero) {
  for (const std::vector<std::string>& args :
       std::vector<std::vector<std::string>>{{"--help"},
                                             {"-h"},
                                             {"help"},
                                             {"run", "--help"},
                                             {"run", "-h"},
                                             {"help", "run"},
                                             {"budget", "--help"},
                                             {"plot", "--help"},
                                             {"compare", "--help"},
                                             {"help", "compare"},
                                             {"keys", "--help"},
                                             {"help", "keys"}}) {
    SCOPED_TRACE(::testing::PrintToString(args));
    const CliResult r = run_cli(args);
    EXPECT_EQ(r.exit_code, 0) << r.err;
    EXPECT_TRUE(r.err.empty()) << r.err;
    // The command's own usage: `dtofsim run --help` and `dtofsim help run` alike.
    const bool top = args.size() == 1;
    const std::string command = top ? "" : args[0] == "help" ? args[1] : args[0];
    EXPECT_NE(r.out.find(top ? "Usage: dtofsim [OPTIONS]" : "Usage: dtofsim " + command + " "),
              std::string::npos)
        << r.out;
  }
  const CliResult run = run_cli({"help", "run"});
  for (const char* opt : {"--set", "--out", "--level", "--vcd", "--vcd-shots", "--shot-log",
                          "--target-rel-error", "--figure", "--progress", "--quiet"})
    EXPECT_NE(run.out.find(opt), std::string::npos) << opt;
  const CliResult v = run_cli({"--version"});
  EXPECT_EQ(v.exit_code, 0);
  EXPECT_EQ(v.out.rfind("dtofsim ", 0), 0u) << v.out;
}

TEST(Cli, OptionErrorsAreOneLineWithAPointerToHelp) {
  const std::string run_help = "run 'dtofsim run --help' for the options";
  const std::string top_help = "run 'dtofsim --help' for the commands";
  expect_usage_error({}, "no command given", top_help);
  expect_usage_error(
      {"simulate"},
      "unknown command 'simulate' (valid: budget, run, sweep, spads, elaborate, plot, "
      "compare, keys, help)",
      top_help);
  expect_usage_error({"help", "simulate"},
                     "help takes one command (valid: budget, run, sweep, spads, elaborate, plot, "
                     "compare, keys, help)",
                     top_help);
  expect_usage_error({"run"}, "SCENE is required", run_help);
  expect_usage_error(
      {"run", kTable1, "--figur", "x"},
      "unknown option '--figur' for 'run' (valid: --help, --set, --out, --level, "
      "--vcd, --vcd-shots, --shot-log, --batch, --target-rel-error, --figure, --jobs, --pixel, "
      "--progress, "
      "--quiet)",
      run_help);
  expect_usage_error({"run", kTable1, "--target-rel-error", "0.1", "--figure", "precison_m"},
                     "--figure: unknown figure 'precison_m' (valid: distance_m, precision_m, "
                     "accuracy_m, correct_fraction, correct_fraction_blind, detected_fraction)",
                     run_help);
  expect_usage_error({"run", kTable1, "--level", "gate"},
                     "--level: unknown level 'gate' (valid: shot, pin)", run_help);
  for (const char* batch : {"0", "-1", "7x", "99999999999999999999"})
    expect_usage_error({"run", kTable1, "--batch", batch},
                       std::string("--batch needs a whole number >= 1, got '") + batch + "'",
                       run_help);
  expect_usage_error({"run", kTable1, "--target-rel-error", "-1"},
                     "--target-rel-error needs a number > 0, got '-1'", run_help);
  expect_usage_error({"run", kTable1, "--vcd", "x.vcd", "--vcd-shots", "0"},
                     "--vcd-shots '0': 0 traces no shot (N alone means the first N shots); give N "
                     "(the first N shots) or shots and ranges like 0,17,250 or 10-20",
                     run_help);
  expect_usage_error({"run", kTable1, "--set"}, "--set: 1 required KEY=VALUE missing", run_help);
  expect_usage_error({"run", kTable1, "other.toml"}, "unexpected argument 'other.toml' for 'run'",
                     run_help);
  expect_usage_error({"budget", kTable1, "--out", "x"},
                     "unknown option '--out' for 'budget' (valid: --help, --set, --json)",
                     "run 'dtofsim budget --help' for the options");
  expect_usage_error({"plot"}, "DIR is required", "run 'dtofsim plot --help' for the options");
}

// What the user typed comes back escaped (control and bidi characters, invalid
// UTF-8) and cut, in our messages and in CLI11's, which embed arguments raw.
TEST(Cli, UsageErrorsEscapeWhatTheyEcho) {
  const std::string run_help = "run 'dtofsim run --help' for the options";
  expect_usage_error({"run", kTable1, "--level", "\x1b[2Jx"},
                     "--level: unknown level '\\x1b[2Jx' (valid: shot, pin)", run_help);
  expect_usage_error({"run", kTable1, "extra\a"}, "unexpected argument 'extra\\x07' for 'run'",
                     run_help);
  expect_usage_error({"run", kTable1, "--progress=\x1by"}, "Could not convert: --progress = \\x1by",
                     run_help);
  expect_usage_error({"run", kTable1, "--target-rel-error", "\xe2\x80\xae" + std::string(100, '1')},
                     "--target-rel-error needs a number > 0, got '\\u202e" + std::string(79, '1') +
                         "...' (103 bytes in all)",
                     run_help);
}

// Options that would change nothing are refused rather than ignored.
TEST(Cli, OptionsWithoutEffectAreRefused) {
  const std::string run_help = "run 'dtofsim run --help' for the options";
  expect_usage_error({"run", kTable1, "--vcd-shots", "3"}, "--vcd-shots requires --vcd", run_help);
  expect_usage_error({"run", kTable1, "--figure", "accuracy_m"},
                     "--figure requires --target-rel-error", run_help);
  expect_usage_error(
      {"run", kTable1, "--json"},
      "unknown option '--json' for 'run' (valid: --help, --set, --out, --level, "
      "--vcd, --vcd-shots, --shot-log, --batch, --target-rel-error, --figure, --jobs, --pixel, "
      "--progress, "
      "--quiet)",
      run_help);
  expect_usage_error({"run", kTable1, "--level", "pin", "--batch", "7"},
                     "--batch needs --level shot (the pin level runs one shot per laser pulse)",
                     run_help);
  expect_usage_error({"run", kTable1, "--progress", "--quiet"}, "--progress excludes --quiet",
                     run_help);
  expect_usage_error({"keys", "--set", "a=1"}, "unknown option '--set' for 'keys' (valid: --help)",
                     "run 'dtofsim keys --help' for the options");
}

// A bad output path fails before the simulation, naming the option, the path
// and the reason, and leaves nothing behind.
TEST(Cli, OutputPathsAreCheckedBeforeTheRun) {
  const std::string file = write_temp_file("paths/regular.txt", "x\n");
  const std::string root = temp_dir() + "/paths";
  // Would run for minutes: a refusal must come before the first shot. (One
  // measurement: 250 of them exceed SystemC's time range, a scene error that
  // comes before the outputs are checked.)
  const std::vector<std::string> long_run{
      "run", kTable1, "--set", "acquisition.shots=1e8", "--set", "acquisition.measurements=1"};
  struct Case {
    std::vector<std::string> args;
    std::string message;
  };
  const std::vector<Case> cases = {
      {{"--out", file}, "--out '" + file + "': exists and is not a directory"},
      {{"--out", ""}, "--out: empty path"},
      {{"--out="}, "--out: empty path"},
      {{"--out", file + "/sub"},
       "--out '" + file + "/sub': cannot create directory '" + file + "/sub': Not a directory"},
      {{"--out", root + "/o", "--vcd", file + "/sub/x.vcd"},
       "--vcd '" + file + "/sub/x.vcd': cannot create directory '" + file +
           "/sub': Not a directory"},
      {{"--out", root + "/o", "--vcd", ""}, "--vcd: empty path"},
      {{"--out", root + "/o", "--vcd", root},
       "--vcd '" + root + "': is a directory; an output only replaces a regular file"},
      {{"--out", root + "/o", "--shot-log", file + "/x.csv"},
       "--shot-log '" + file + "/x.csv': cannot create directory '" + file + "': Not a directory"},
      {{"--out", root + "/o", "--shot-log", "/proc/x.csv"},
       "--shot-log '/proc/x.csv': cannot write in '/proc': No such file or directory"},
      {{"--out", root + "/o", "--shot-log="}, "--shot-log: empty path"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(::testing::PrintToString(c.args));
    std::vector<std::string> args = long_run;
    args.insert(args.end(), c.args.begin(), c.args.end());
    const CliResult r = run_cli(args);
    EXPECT_EQ(r.exit_code, 2);
    EXPECT_EQ(r.err, "dtofsim: error: " + c.message + "\n");
    EXPECT_FALSE(fs::exists(root + "/o")) << "a refused run leaves no directory";
  }
}

TEST(Cli, ProgressAndQuiet) {
  // --progress writes plain lines when stderr is no terminal; a run shorter
  // than one refresh interval may print none, so this one runs until the
  // first line and is then interrupted (it still reads out what it has).
  const Process run = start_process({DTOFSIM_EXE, "run", kTable1, "--out", temp_dir() + "/progress",
                                     "--set", "acquisition.shots=1000", "--set",
                                     "acquisition.measurements=1000", "--progress"});
  ASSERT_TRUE(wait_for_text(run.err_path, "shots/s")) << read_file(run.err_path);
  ::kill(run.pid, SIGINT);
  const CliResult p = finish_process(run);
  ASSERT_EQ(p.exit_code, 130) << p.err;
  const auto first = p.err.find("dtofsim: ");
  ASSERT_NE(first, std::string::npos) << "no progress line: " << p.err;
  EXPECT_NE(p.err.find(" / 1000000 shots ("), std::string::npos) << p.err;
  EXPECT_NE(p.err.find(" shots/s, ETA "), std::string::npos) << p.err;
  EXPECT_EQ(p.err.find('\r'), std::string::npos) << "no terminal: plain lines";
  EXPECT_NE(p.out.find("readout over "), std::string::npos) << p.out;

  const CliResult q = run_cli(short_run({"--out", temp_dir() + "/quiet", "--quiet"}));
  EXPECT_EQ(q.exit_code, 0) << q.err;
  EXPECT_TRUE(q.out.empty()) << q.out;
  EXPECT_TRUE(q.err.empty()) << q.err;
  EXPECT_TRUE(fs::is_regular_file(temp_dir() + "/quiet/summary.json"));
  // Without --progress and without a terminal: no progress line.
  const CliResult n = run_cli(short_run({"--out", temp_dir() + "/plain"}));
  EXPECT_EQ(n.exit_code, 0) << n.err;
  EXPECT_TRUE(n.err.empty()) << n.err;
  EXPECT_GT(count_lines(n.out), 5u);
}

// acquisition.shots = 1e3 is the integer 1000, in --set and in a scene file.
TEST(Cli, IntegerKeysTakeAnIntegralNumberInAnyNotation) {
  const SceneRun a = run_scene(
      kTable1, "int_set", set_args({"acquisition.shots=1.5e2", "acquisition.measurements=2.0"}));
  EXPECT_EQ(a.summary["shots"], 300);
  EXPECT_EQ(a.summary["measurements"], 2);
  const std::string scene = write_temp_file(
      "int_file/scene.toml", "[acquisition]\nshots = 1e2\nmeasurements = 3.0\nseed = 4e0\n");
  const SceneRun b = run_scene(scene, "int_file_run", {});
  EXPECT_EQ(b.summary["shots"], 300);
  EXPECT_EQ(b.summary["seed"], 4);
  const CliResult bad =
      run_cli(short_run({"--set", "acquisition.shots=1.5", "--out", temp_dir() + "/int_bad"}));
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_EQ(bad.err,
            "dtofsim: error: --set: acquisition.shots: expected an integer, got a floating-point "
            "number 1.5\n");
}

}  // namespace

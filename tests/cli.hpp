// Test support: runs the dtofsim executable (and other programs) from tests,
// reads files, and provides per-process temp files.
#pragma once

#include <initializer_list>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <vector>

// Long runs of code the rest of the suite covers under AddressSanitizer skip
// themselves there (docs/robustness.md lists them); the Release suite runs them.
#if defined(__SANITIZE_ADDRESS__)
#define SKIP_UNDER_ASAN(why) \
  GTEST_SKIP() << why << " under AddressSanitizer; the Release suite runs this test"
#else
#define SKIP_UNDER_ASAN(why) static_cast<void>(0)
#endif

struct CliResult {
  int exit_code;  // 128 + signal number if the process was killed
  std::string out, err;
};

// Runs DTOFSIM_EXE with args (no shell, so no quoting issues); waits for it.
CliResult run_cli(const std::vector<std::string>& args);

// Any program, argv[0] found on PATH unless it holds a '/'; waits for it.
CliResult run_process(const std::vector<std::string>& argv);

// The same in two steps, for a program running while a test acts:
// start_process(argv) starts argv[0] with stdout and stderr to files, with
// SIGINT and SIGTERM blocked if `signals_blocked` (as a parent may leave them),
// else with an empty signal mask; finish_process waits for it.
struct Process {
  int pid = -1;
  std::string out_path, err_path;
};
Process start_process(const std::vector<std::string>& argv, bool signals_blocked = false);
CliResult finish_process(const Process& process);

// The exit code of a waitpid() status: 128 + signal number if killed.
int exit_code_of(int wait_status);

// Writes text to NAME (may contain '/') under a temp dir private to this
// process, removed at exit unless DTOFSIM_KEEP_TEMP is set; returns the path.
std::string write_temp_file(const std::string& name, const std::string& text);

// The temp dir of this process.
std::string temp_dir();

// `dtofsim run SCENE --out <temp>/TAG EXTRA...`, expecting success, and its
// summary.json (an empty object, with a test failure, if there is none).
struct SceneRun {
  std::string dir;
  nlohmann::json summary;
};
SceneRun run_scene(const std::string& scene, const std::string& tag,
                   const std::vector<std::string>& extra);

// {"k=v", ...} -> {"--set", "k=v", ...}
std::vector<std::string> set_args(std::initializer_list<std::string> overrides);

// The whole file, or "" if it cannot be read.
std::string read_file(const std::string& path);

// The cells of each line of a CSV file (split at every comma; no quoting).
std::vector<std::vector<std::string>> read_csv(const std::string& path);

// Waits until the file at `path` (a process's err_path, say) holds `text`, for
// at most 60 s; false if it never did.
bool wait_for_text(const std::string& path, const std::string& text);

// The marked tables of a docs/*.md file: a table whose first header cell is
// KIND ("summary.json key", "sweep.csv column", ...) lists in its first
// column, in backticks, names of that kind. Returns those names.
std::set<std::string> documented(const std::string& doc, const std::string& kind);

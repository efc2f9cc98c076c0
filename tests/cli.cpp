#include "cli.hpp"

#include <gtest/gtest.h>

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>
#include <cerrno>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <stdexcept>
#include <thread>

extern char** environ;

namespace fs = std::filesystem;

std::string temp_dir() {
  static const std::string dir = [] {
    const char* base = std::getenv("TMPDIR");
    std::string tmpl = std::string(base && *base ? base : "/tmp") + "/dtofsim_test_XXXXXX";
    if (!mkdtemp(tmpl.data()))
      throw std::runtime_error("mkdtemp: " + std::string(std::strerror(errno)));
    static std::string removed = tmpl;  // atexit takes no arguments
    if (!std::getenv("DTOFSIM_KEEP_TEMP"))
      std::atexit([] {
        std::error_code ec;
        fs::remove_all(removed, ec);
      });
    return tmpl;
  }();
  return dir;
}

std::string write_temp_file(const std::string& name, const std::string& text) {
  const fs::path p = fs::path(temp_dir()) / name;
  fs::create_directories(p.parent_path());
  std::ofstream(p, std::ios::binary) << text;
  return p.string();
}

Process start_process(const std::vector<std::string>& args, bool signals_blocked) {
  static int calls = 0;
  const std::string stem = temp_dir() + "/cli" + std::to_string(++calls);
  Process p{-1, stem + ".out", stem + ".err"};
  // stdout and stderr go to files: no pipes to drain concurrently.
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 1, p.out_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC,
                                   0644);
  posix_spawn_file_actions_addopen(&actions, 2, p.err_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC,
                                   0644);
  posix_spawnattr_t attr;
  posix_spawnattr_init(&attr);
  sigset_t mask;
  sigemptyset(&mask);
  if (signals_blocked) {
    sigaddset(&mask, SIGINT);
    sigaddset(&mask, SIGTERM);
  }
  posix_spawnattr_setsigmask(&attr, &mask);
  posix_spawnattr_setflags(&attr, POSIX_SPAWN_SETSIGMASK);
  std::vector<std::string> argv_s = args;
  std::vector<char*> argv;
  for (std::string& a : argv_s) argv.push_back(a.data());
  argv.push_back(nullptr);
  pid_t pid = 0;
  const int rc = posix_spawnp(&pid, argv[0], &actions, &attr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  posix_spawnattr_destroy(&attr);
  if (rc != 0)
    throw std::runtime_error("cannot run " + args[0] + ": " + std::string(std::strerror(rc)));
  p.pid = pid;
  return p;
}

int exit_code_of(int status) {
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

CliResult finish_process(const Process& p) {
  int status = 0;
  while (waitpid(p.pid, &status, 0) < 0)
    if (errno != EINTR) throw std::runtime_error("waitpid: " + std::string(std::strerror(errno)));
  return {exit_code_of(status), read_file(p.out_path), read_file(p.err_path)};
}

CliResult run_process(const std::vector<std::string>& argv) {
  return finish_process(start_process(argv));
}

CliResult run_cli(const std::vector<std::string>& args) {
  std::vector<std::string> argv{DTOFSIM_EXE};
  argv.insert(argv.end(), args.begin(), args.end());
  return run_process(argv);
}

std::vector<std::string> set_args(std::initializer_list<std::string> overrides) {
  std::vector<std::string> out;
  for (const auto& x : overrides) {
    out.push_back("--set");
    out.push_back(x);
  }
  return out;
}

std::string read_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::vector<std::vector<std::string>> read_csv(const std::string& path) {
  std::istringstream in(read_file(path));
  std::vector<std::vector<std::string>> rows;
  for (std::string line; std::getline(in, line);) {
    std::vector<std::string> cells;
    std::stringstream ss(line);
    for (std::string cell; std::getline(ss, cell, ',');) cells.push_back(cell);
    rows.push_back(cells);
  }
  return rows;
}

bool wait_for_text(const std::string& path, const std::string& text) {
  for (const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
       std::chrono::steady_clock::now() < deadline;
       std::this_thread::sleep_for(std::chrono::milliseconds(20)))
    if (read_file(path).find(text) != std::string::npos) return true;
  return false;
}

SceneRun run_scene(const std::string& scene, const std::string& tag,
                   const std::vector<std::string>& extra) {
  const std::string dir = temp_dir() + "/" + tag;
  std::vector<std::string> args{"run", scene, "--out", dir};
  args.insert(args.end(), extra.begin(), extra.end());
  const CliResult r = run_cli(args);
  EXPECT_EQ(r.exit_code, 0) << r.err;
  const std::string text = read_file(dir + "/summary.json");
  if (text.empty()) {
    ADD_FAILURE() << "no " << dir << "/summary.json";
    return {dir, nlohmann::json::object()};
  }
  return {dir, nlohmann::json::parse(text)};
}

std::set<std::string> documented(const std::string& doc, const std::string& kind) {
  std::set<std::string> names;
  std::istringstream in(read_file(doc));
  bool inside = false;
  for (std::string line; std::getline(in, line);) {
    if (line.rfind("| " + kind + " |", 0) == 0) {
      inside = true;
      std::getline(in, line);  // | --- |
      continue;
    }
    if (line.empty() || line[0] != '|') inside = false;
    const auto close = line.find('`', 3);
    if (inside && line.rfind("| `", 0) == 0 && close != std::string::npos)
      names.insert(line.substr(3, close - 3));
  }
  return names;
}

#include "cli.hpp"

#include <fmt/format.h>

#include <signal.h>
#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <csignal>
#include <cmath>
#include <cstring>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <optional>
#include <stdexcept>
#include <string>
#include <systemc>
#include <vector>

#include "gtkw.hpp"
#include "report.hpp"

extern char** environ;

namespace dtof::tb {

namespace {

constexpr const char* kUsage =
    "usage: dtofsim budget SCENE [--set KEY=VALUE]... [--json]\n"
    "       dtofsim run SCENE [--set KEY=VALUE]... [--out DIR] [--level shot|pin]\n"
    "                   [--vcd FILE] [--vcd-shots SHOTS] [--shot-log FILE]\n"
    "                   [--target-rel-error X [--figure NAME]]\n"
    "       dtofsim plot DIR\n"
    "       dtofsim keys        every scene key: what it takes, its default\n"
    "       dtofsim --help | --version\n"
    "\n"
    "  budget   optical power budget of one pixel (seed Eq. 1-10)\n"
    "  run      Monte Carlo of the pixel; writes DIR/summary.json, DIR/histogram.csv\n"
    "           and DIR/measurements.csv\n"
    "  plot     render DIR/histogram.png, DIR/measurements.png (and convergence.png)\n"
    "           from a run's outputs (python3 + matplotlib: Debian python3-matplotlib)\n"
    "  --set    override a scene key, e.g. --set target.distance=\"1.0 m\"\n"
    "  --out    output directory (default: out)\n"
    "  --level  shot (default: one transaction per shot, fast) or pin (sc_signal\n"
    "           ports, one activation per edge); both give identical TDC codes\n"
    "  --vcd    write a VCD of the shots --vcd-shots picks: N (the first N, default 1)\n"
    "           or a list of shots and ranges, e.g. 0,17,250 or 10-20\n"
    "  --shot-log  write FILE (CSV): every shot's TDC result\n"
    "  --target-rel-error  add measurements (up to acquisition.measurements) until the\n"
    "           relative standard error of --figure (default precision_m; also\n"
    "           distance_m, accuracy_m, correct_fraction, correct_fraction_blind,\n"
    "           detected_fraction) is at most X for every estimator\n";

struct UsageError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

struct Args {
  std::string command, scene;
  std::vector<scene::Override> overrides;
  bool json = false;
  std::string out_dir = "out";
  RunOptions run;
};

Args parse_args(int argc, char** argv) {
  Args a;
  std::vector<std::string> v(argv + 1, argv + argc);
  if (v.empty()) throw UsageError("no command given");
  a.command = v[0];
  if (a.command != "budget" && a.command != "run")
    throw UsageError(fmt::format("unknown command '{}'", a.command));
  auto value = [&](std::size_t& i) -> const std::string& {
    if (i + 1 >= v.size()) throw UsageError(fmt::format("{} needs a value", v[i]));
    return v[++i];
  };
  for (std::size_t i = 1; i < v.size(); ++i) {
    const std::string& x = v[i];
    if (x == "--set") {
      a.overrides.push_back(scene::parse_override(value(i)));
    } else if (x.rfind("--set=", 0) == 0) {
      a.overrides.push_back(scene::parse_override(x.substr(6)));
    } else if (x == "--json" && a.command == "budget") {
      a.json = true;
    } else if (x == "--out" && a.command == "run") {
      a.out_dir = value(i);
    } else if (x == "--level" && a.command == "run") {
      const std::string& level = value(i);
      if (level != "shot" && level != "pin")
        throw UsageError(fmt::format("--level must be 'shot' or 'pin', got '{}'", level));
      a.run.level = level == "pin" ? Level::pin : Level::shot;
    } else if (x == "--target-rel-error" && a.command == "run") {
      const std::string& t = value(i);
      char* end = nullptr;
      const double x_rel = std::strtod(t.c_str(), &end);
      if (end == t.c_str() || *end || !(x_rel > 0) || !std::isfinite(x_rel))
        throw UsageError(fmt::format("--target-rel-error needs a number > 0, got '{}'", t));
      a.run.convergence.rel_error = x_rel;
    } else if (x == "--figure" && a.command == "run") {
      const std::string& f = value(i);
      bool known = false;
      for (const auto& [name, unused] : figure_names()) known |= name == f;
      if (!known) throw UsageError(fmt::format("unknown --figure '{}'", f));
      a.run.convergence.figure = f;
    } else if (x == "--shot-log" && a.command == "run") {
      a.run.shot_log_path = value(i);
    } else if (x == "--vcd" && a.command == "run") {
      a.run.vcd_path = value(i);
    } else if (x == "--vcd-shots" && a.command == "run") {
      const std::string& n = value(i);
      try {
        a.run.vcd_shots = pixel::parse_shot_selection(n);
      } catch (const std::invalid_argument& e) {
        throw UsageError(fmt::format("--vcd-shots '{}': {}; give N (the first N shots) or shots "
                                     "and ranges like 0,17,250 or 10-20",
                                     n, e.what()));
      }
    } else if (!x.empty() && x[0] == '-') {
      throw UsageError(fmt::format("unknown option '{}' for '{}'", x, a.command));
    } else if (a.scene.empty()) {
      a.scene = x;
    } else {
      throw UsageError(fmt::format("unexpected argument '{}'", x));
    }
  }
  if (a.scene.empty()) throw UsageError("no scene file given");
  return a;
}

int budget(const Args& a) {
  const scene::Scene s = scene::load_scene(a.scene, a.overrides);
  const phys::Budget b = phys::compute_budget(s);
  if (a.json)
    std::fputs((budget_json(b).dump(2) + "\n").c_str(), stdout);
  else
    std::fputs(budget_text(b).c_str(), stdout);
  return 0;
}

// SIGINT/SIGTERM during `run`: the handler only records the signal; the
// Sequencer checks it once per shot and ends the simulation, and run() then
// writes nothing. The handler resets itself, so a second signal kills at once.
volatile std::sig_atomic_t g_signal = 0;

extern "C" void on_signal(int sig) { g_signal = sig; }

struct SignalGuard {
  struct sigaction old_int {}, old_term {};
  SignalGuard() {
    g_signal = 0;
    struct sigaction sa {};
    sa.sa_handler = on_signal;
    sa.sa_flags = SA_RESTART | SA_RESETHAND;  // no EINTR in our I/O
    sigemptyset(&sa.sa_mask);
    sigaction(SIGINT, &sa, &old_int);
    sigaction(SIGTERM, &sa, &old_term);
  }
  ~SignalGuard() {
    sigaction(SIGINT, &old_int, nullptr);
    sigaction(SIGTERM, &old_term, nullptr);
  }
};

// Holds SIGINT/SIGTERM back while the outputs are written, so that a run
// leaves either all of them or none; a held signal then finds the run done.
struct SignalBlock {
  sigset_t old{};
  SignalBlock() {
    sigset_t set;
    sigemptyset(&set);
    sigaddset(&set, SIGINT);
    sigaddset(&set, SIGTERM);
    sigprocmask(SIG_BLOCK, &set, &old);
  }
  ~SignalBlock() { sigprocmask(SIG_SETMASK, &old, nullptr); }
};

// The temporary files a run may leave when it stops early or fails: every
// "*.partial" of the output directory (write_file_atomic's, whatever the
// output), and those of the VCD, its .gtkw and the shot log, wherever they are.
void remove_partials(const Args& a, const std::string& dir) {
  std::vector<std::string> paths;
  std::error_code ec;
  for (const auto& e : std::filesystem::directory_iterator(dir, ec))
    if (e.path().extension() == ".partial") paths.push_back(e.path().string());
  if (!a.run.vcd_path.empty()) {
    paths.push_back(a.run.vcd_path + ".partial.vcd");  // SystemC appends ".vcd"
    paths.push_back(std::filesystem::path(a.run.vcd_path).replace_extension(".gtkw").string() +
                    ".partial");
  }
  if (!a.run.shot_log_path.empty()) paths.push_back(a.run.shot_log_path + ".partial");
  for (const std::string& p : paths) std::filesystem::remove(p, ec);  // best effort
}

int simulate_and_write(const Args& a);

// On any error, no temporary file stays behind.
int run(const Args& a) {
  try {
    return simulate_and_write(a);
  } catch (...) {
    remove_partials(a, a.out_dir + "/");
    throw;
  }
}

int simulate_and_write(const Args& a) {
  const SignalGuard signals;
  RunOptions opt = a.run;
  opt.stop_flag = &g_signal;
  const scene::Scene s = scene::load_scene(a.scene, a.overrides);
  const std::uint64_t shots = s.acquisition.shots * s.acquisition.measurements;
  if (!a.run.vcd_path.empty() && a.run.vcd_shots.listed && a.run.vcd_shots.last() >= shots)
    throw UsageError(fmt::format("--vcd-shots picks shot {}, but the run has shots 0 to {}",
                                 a.run.vcd_shots.last(), shots - 1));
  std::filesystem::create_directories(a.out_dir);
  if (!a.run.vcd_path.empty()) {
    const auto parent = std::filesystem::path(a.run.vcd_path).parent_path();
    if (!parent.empty()) std::filesystem::create_directories(parent);
  }
  const RunResult r = run_pixel(s, opt);
  const std::string dir = a.out_dir + "/";
  const SignalBlock hold;
  if (r.interrupted || g_signal) {
    remove_partials(a, dir);
    const std::uint64_t planned = s.acquisition.shots * s.acquisition.measurements;
    std::fprintf(stderr, "dtofsim: interrupted after %llu of %llu shots; no outputs written\n",
                 static_cast<unsigned long long>(r.shots),
                 static_cast<unsigned long long>(planned));
    return 128 + (g_signal ? static_cast<int>(g_signal) : SIGINT);
  }
  if (!a.run.vcd_path.empty()) {
    const std::filesystem::path vcd(a.run.vcd_path);
    GtkwLayout g{vcd.filename().string(), s.pixel.spads, s.coincidence.photons > 1,
                 r.wave_stride_s, s.emitter.repetition_period_s, r.traced_shots};
    write_file_atomic(std::filesystem::path(vcd).replace_extension(".gtkw").string(), gtkw_text(g));
  }
  write_file_atomic(dir + "histogram.csv", histogram_csv(r));
  write_file_atomic(dir + "measurements.csv", r.measurements_csv);
  if (a.run.convergence.rel_error > 0) write_file_atomic(dir + "convergence.csv", r.convergence_csv);
  // Outputs of an earlier run in DIR that this one does not rewrite would
  // contradict its summary: remove them.
  std::error_code ignored;
  if (!(a.run.convergence.rel_error > 0)) std::filesystem::remove(dir + "convergence.csv", ignored);
  for (const char* png : {"histogram.png", "measurements.png", "convergence.png"})
    std::filesystem::remove(dir + png, ignored);
  write_file_atomic(dir + "summary.json", summary_json(s, r).dump(2) + "\n");
  std::fputs(summary_text(s, r).c_str(), stdout);
  std::fputs(fmt::format("wrote {}summary.json, {}histogram.csv{}\n", dir, dir,
                         a.run.vcd_path.empty() ? "" : ", " + a.run.vcd_path + " (+ .gtkw)")
                 .c_str(),
             stdout);
  return 0;
}

// `dtofsim plot DIR`: runs scripts/plot.py of the source tree with a python3
// that has matplotlib. No shell: the arguments go to posix_spawnp as they are.
// Exit status of the child process (127: could not be started).
int spawn_wait(const std::vector<std::string>& args, bool quiet) {
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  if (quiet) {
    posix_spawn_file_actions_addopen(&actions, 1, "/dev/null", O_WRONLY, 0);
    posix_spawn_file_actions_addopen(&actions, 2, "/dev/null", O_WRONLY, 0);
  }
  std::vector<std::string> v = args;
  std::vector<char*> argv;
  for (std::string& x : v) argv.push_back(x.data());
  argv.push_back(nullptr);
  pid_t pid = 0;
  const int rc = posix_spawnp(&pid, argv[0], &actions, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  if (rc != 0) return 127;
  int status = 0;
  while (waitpid(pid, &status, 0) < 0)
    if (errno != EINTR) throw std::runtime_error(fmt::format("waitpid: {}", std::strerror(errno)));
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

int plot(int argc, char** argv) {
  if (argc != 3 || argv[2][0] == '-')
    throw UsageError("usage: dtofsim plot DIR (the --out DIR of a run)");
  const std::string dir = argv[2];
  std::string missing;
  for (const char* f : {"summary.json", "histogram.csv", "measurements.csv"})
    if (!std::filesystem::is_regular_file(std::filesystem::path(dir) / f))
      missing += std::string(missing.empty() ? "" : ", ") + f;
  if (!missing.empty()) {
    std::fprintf(stderr, "dtofsim: error: %s lacks %s; write them with `dtofsim run SCENE --out %s`\n",
                 dir.c_str(), missing.c_str(), dir.c_str());
    return 2;
  }
  const std::string script = DTOFSIM_SOURCE_DIR "/scripts/plot.py";
  if (!std::filesystem::is_regular_file(script))
    throw std::runtime_error("the plot script " + script + " is missing");
  // The first python3 that imports matplotlib: $DTOFSIM_PYTHON if set, else the
  // one on PATH, else Debian's (a PATH python3 of its own, e.g. pyenv, does
  // not see python3-matplotlib).
  std::vector<std::string> candidates;
  if (const char* p = std::getenv("DTOFSIM_PYTHON"); p && *p)
    candidates.push_back(p);
  else
    candidates = {"python3", "/usr/bin/python3"};
  bool any_python = false;
  for (const std::string& py : candidates) {
    const int rc = spawn_wait({py, "-c", "import matplotlib, numpy"}, true);
    if (rc == 127) continue;
    any_python = true;
    if (rc == 0) return spawn_wait({py, script, dir}, false);
  }
  if (!any_python)
    std::fprintf(stderr, "dtofsim: error: plot needs python3 (tried %s); install the Debian package "
                         "python3-matplotlib (apt-get install python3-matplotlib)\n",
                 candidates.size() == 1 ? candidates[0].c_str() : "python3, /usr/bin/python3");
  else
    std::fprintf(stderr, "dtofsim: error: plot needs matplotlib, which python3 cannot import; install "
                         "the Debian package python3-matplotlib (apt-get install python3-matplotlib)\n");
  return 2;
}

}  // namespace

int run_cli(int argc, char** argv) {
  try {
    if (argc >= 2 && (std::string(argv[1]) == "--help" || std::string(argv[1]) == "-h")) {
      std::fputs(kUsage, stdout);
      return 0;
    }
    if (argc == 2 && std::string(argv[1]) == "keys") {
      for (const auto& k : scene::describe_schema())
        std::fputs(fmt::format("{:<28} {}; default {}\n", k.name, k.takes, k.default_value).c_str(),
                   stdout);
      return 0;
    }
    if (argc >= 2 && std::string(argv[1]) == "--version") {
      std::fputs("dtofsim " DTOFSIM_VERSION "\n", stdout);
      return 0;
    }
    if (argc >= 2 && std::string(argv[1]) == "plot") return plot(argc, argv);
    const Args a = parse_args(argc, argv);
    return a.command == "budget" ? budget(a) : run(a);
  } catch (const UsageError& e) {
    std::fprintf(stderr, "dtofsim: error: %s\n%s", e.what(), kUsage);
    return 2;
  } catch (const scene::SceneError& e) {
    std::fprintf(stderr, "dtofsim: error: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "dtofsim: internal error: %s\n", e.what());
    return 1;
  }
}

}  // namespace dtof::tb

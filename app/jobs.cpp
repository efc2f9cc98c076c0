#include "jobs.hpp"

#include <fmt/format.h>

#include <fcntl.h>
#include <poll.h>
#include <sched.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <functional>
#include <map>
#include <optional>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "pixel.hpp"

namespace dtof::tb {

namespace {

using Clock = std::chrono::steady_clock;
using pixel::ShotTotals;
using readout::TimeSums;

// ---------------------------------------------------------------- messages

// Parent and workers are one program: values travel as their raw bytes.
struct Writer {
  std::string bytes;
  template <class T>
  void put(const T& v) {
    static_assert(std::is_trivially_copyable_v<T>);
    bytes.append(reinterpret_cast<const char*>(&v), sizeof v);
  }
  void put_text(const std::string& s) {
    put<std::uint64_t>(s.size());
    bytes += s;
  }
};

class Reader {
 public:
  explicit Reader(const std::string& b) : p_(b.data()), end_(b.data() + b.size()) {}
  template <class T>
  T get() {
    T v;
    take(&v, sizeof v);
    return v;
  }
  std::string text() {
    const auto n = get<std::uint64_t>();
    need(n);
    std::string s(p_, n);
    p_ += n;
    return s;
  }
  bool done() const { return p_ == end_; }

 private:
  void need(std::uint64_t n) const {
    if (static_cast<std::uint64_t>(end_ - p_) < n)
      throw std::runtime_error("run -j: a worker sent a truncated message");
  }
  void take(void* to, std::size_t n) {
    need(n);
    std::memcpy(to, p_, n);
    p_ += n;
  }
  const char* p_;
  const char* end_;
};

void write_all(int fd, const char* data, std::size_t n) {
  while (n > 0) {
    const ssize_t w = ::write(fd, data, n);
    if (w < 0 && errno == EINTR) continue;
    if (w < 0)
      throw std::runtime_error(fmt::format("run -j: pipe write: {}", std::strerror(errno)));
    data += w;
    n -= static_cast<std::size_t>(w);
  }
}

// False at the end of the stream, also in the middle of a message (the writer
// died: its exit status says why).
bool read_all(int fd, char* data, std::size_t n) {
  std::size_t got = 0;
  while (got < n) {
    const ssize_t r = ::read(fd, data + got, n - got);
    if (r < 0 && errno == EINTR) continue;
    if (r < 0) throw std::runtime_error(fmt::format("run -j: pipe read: {}", std::strerror(errno)));
    if (r == 0) return false;
    got += static_cast<std::size_t>(r);
  }
  return true;
}

// Worker -> parent: a unit's result, an error, the traced shots at the end.
enum Tag : std::uint64_t { kResult, kError, kTraced };

void send(int fd, Tag tag, const std::string& payload) {
  const std::uint64_t header[2] = {tag, payload.size()};
  write_all(fd, reinterpret_cast<const char*>(header), sizeof header);
  write_all(fd, payload.data(), payload.size());
}

// False at the end of the stream, the message whole or not (the worker died).
bool receive(int fd, Tag& tag, std::string& payload) {
  std::uint64_t header[2];
  if (!read_all(fd, reinterpret_cast<char*>(header), sizeof header)) return false;
  tag = static_cast<Tag>(header[0]);
  payload.resize(header[1]);
  return read_all(fd, payload.data(), payload.size());
}

// ---------------------------------------------------------------- worker processes

struct Unit {
  std::uint64_t first = 0, end = 0;  // shots [first, end)
};

// Parent -> worker: the next unit; the end of the stream means no more.
bool next_unit(int fd, Unit& u) { return read_all(fd, reinterpret_cast<char*>(&u), sizeof u); }

struct Worker {
  pid_t pid = -1;
  int to = -1, from = -1;  // the parent's ends of its two pipes
  bool busy = false;
  Unit unit;
  std::uint64_t size = 16;  // shots of its next unit
  Clock::time_point since;
};

// Forks a worker that runs body(units in, messages out) and exits; an
// exception goes to the parent as an error message. The worker dies with the
// parent (a second signal, a crash) and sits in its own process group, so a
// terminal's Ctrl-C reaches the parent only: the parent stops the workers.
Worker spawn(const std::function<void(int, int)>& body, const std::vector<Worker>& others) {
  int down[2], up[2];
  if (::pipe(down) != 0 || ::pipe(up) != 0)
    throw std::runtime_error(fmt::format("run -j: pipe: {}", std::strerror(errno)));
  std::fflush(nullptr);  // nothing buffered is written twice
  const pid_t parent = ::getpid();
  const pid_t pid = ::fork();
  if (pid < 0) throw std::runtime_error(fmt::format("run -j: fork: {}", std::strerror(errno)));
  if (pid == 0) {
    ::prctl(PR_SET_PDEATHSIG, SIGKILL);
    if (::getppid() != parent) ::_exit(1);
    ::setpgid(0, 0);
    for (int sig : {SIGINT, SIGTERM, SIGPIPE}) ::signal(sig, SIG_DFL);
    ::close(down[1]);
    ::close(up[0]);
    for (const Worker& w : others) {
      ::close(w.to);
      ::close(w.from);
    }
    const int null = ::open("/dev/null", O_WRONLY);  // stdout is the parent's
    if (null >= 0) ::dup2(null, STDOUT_FILENO);
    int rc = 0;
    try {
      body(down[0], up[1]);
    } catch (const std::exception& e) {
      rc = 1;
      try {
        send(up[1], kError, e.what());
      } catch (...) {
      }
    } catch (...) {
      rc = 1;
    }
    ::_exit(rc);  // nothing of the parent's (outputs, atexit) runs here
  }
  ::close(down[0]);
  ::close(up[1]);
  Worker w;
  w.pid = pid;
  w.to = down[1];
  w.from = up[0];
  return w;
}

std::string exit_text(int status) {
  if (WIFSIGNALED(status))
    return fmt::format("was killed by signal {} ({})", WTERMSIG(status),
                       strsignal(WTERMSIG(status)));
  return fmt::format("exited with status {}", WEXITSTATUS(status));
}

int reap(pid_t pid) {
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  return status;
}

// The workers of one run; whatever ends it, none is left running or unreaped.
struct Pool {
  std::vector<Worker> workers;
  Pool() = default;
  Pool(const Pool&) = delete;
  Pool& operator=(const Pool&) = delete;
  ~Pool() {
    for (Worker& w : workers) stop(w);
  }
  static void stop(Worker& w) {
    for (int* fd : {&w.to, &w.from})
      if (*fd >= 0) ::close(std::exchange(*fd, -1));
    if (w.pid < 0) return;
    ::kill(w.pid, SIGKILL);
    reap(std::exchange(w.pid, -1));
  }
};

// A worker's pipe to a dead worker must fail with EPIPE, not kill the parent.
struct IgnoreSigpipe {
  struct sigaction old {};
  IgnoreSigpipe() {
    struct sigaction ign {};
    ign.sa_handler = SIG_IGN;
    ::sigaction(SIGPIPE, &ign, &old);
  }
  ~IgnoreSigpipe() { ::sigaction(SIGPIPE, &old, nullptr); }
  IgnoreSigpipe(const IgnoreSigpipe&) = delete;
  IgnoreSigpipe& operator=(const IgnoreSigpipe&) = delete;
};

// ---------------------------------------------------------------- the pixel's results

// What a unit's shots of one measurement add up to: the unit's result is its
// segments in shot order. Sparse (the shots' codes and times, not a histogram),
// so a 24-bit TDC costs a unit its shots, not its 2^24 codes.
struct Segment {
  std::uint64_t first = 0, shots = 0, examined = 0;  // examined: the SPADs' work
  ShotTotals totals;
  std::vector<std::int64_t> codes;  // of the shots that gave one, in shot order
  std::vector<double> times;        // their measured times (with the mean-timestamp estimator)
  std::string log;                  // shot log rows
  explicit Segment(int spads) : totals(spads) {}
};

void put(Writer& w, const pixel::CountStat& c) { w.put(c); }

void put(Writer& w, const ShotTotals& t) {
  for (const auto* c : {&t.photons, &t.or_pulses, &t.or_merged, &t.or_suppressed, &t.or_lost,
                        &t.triggers, &t.stopped})
    put(w, *c);
  for (const auto& c : t.detections) put(w, c);
  w.put(t.overflows);
  w.put(t.underflows);
}

ShotTotals get_totals(Reader& r, int spads) {
  ShotTotals t(spads);
  for (auto* c : {&t.photons, &t.or_pulses, &t.or_merged, &t.or_suppressed, &t.or_lost, &t.triggers,
                  &t.stopped})
    *c = r.get<pixel::CountStat>();
  for (auto& c : t.detections) c = r.get<pixel::CountStat>();
  t.overflows = r.get<std::uint64_t>();
  t.underflows = r.get<std::uint64_t>();
  return t;
}

void put(Writer& w, const Segment& s) {
  w.put(s.first);
  w.put(s.shots);
  w.put(s.examined);
  put(w, s.totals);
  w.put<std::uint64_t>(s.codes.size());
  for (std::int64_t c : s.codes) w.put(c);
  w.put<std::uint64_t>(s.times.size());
  for (double t : s.times) w.put(t);
  w.put_text(s.log);
}

// A worker: one elaboration, the shots of every unit it is given, each
// unit's segments sent back when its last shot is done.
void pixel_worker(const scene::Scene& s, RunOptions o, bool keep_times, int in, int out) {
  const std::uint64_t spm = s.acquisition.shots;
  const bool log = !o.shot_log_path.empty();
  o.shot_log_path.clear();
  const Segment empty(s.pixel.spads);
  Segment seg = empty;
  Writer unit;
  bool open = false;
  std::uint64_t examined_before = 0;  // the SPADs' work before this segment's shots
  const auto close_segment = [&] {
    if (seg.shots > 0) put(unit, seg);
    seg = empty;
  };
  o.shot_ranges = [&](std::uint64_t& first, std::uint64_t& end) {
    if (open) {
      close_segment();
      send(out, kResult, unit.bytes);
      unit.bytes.clear();
    }
    Unit u;
    open = next_unit(in, u);
    if (open) first = u.first, end = u.end;
  };
  o.on_shot = [&](const pixel::ShotDone& d, std::uint64_t examined) {
    if (seg.shots > 0 && d.shot->index / spm != seg.first / spm) close_segment();
    if (seg.shots++ == 0) seg.first = d.shot->index;
    const pixel::ShotCounts& c = *d.counts;
    seg.totals.add(c);
    if (c.tdc.kind == pixel::TdcSample::Kind::code) {
      seg.codes.push_back(c.tdc.code);
      if (keep_times) seg.times.push_back(c.tdc.measured_s);
    }
    seg.examined += examined - examined_before;
    examined_before = examined;
    if (log) seg.log += shot_log_row(d);
  };
  run_pixel(s, o);
}

// The VCD's worker: it runs the traced shots it is given (acknowledging each
// unit) and sends the traced shots and the stride at the end.
void trace_worker(const scene::Scene& s, RunOptions o, int in, int out) {
  o.shot_log_path.clear();
  bool open = false;
  o.shot_ranges = [&](std::uint64_t& first, std::uint64_t& end) {
    if (open) send(out, kResult, "");
    Unit u;
    open = next_unit(in, u);
    if (open) first = u.first, end = u.end;
  };
  o.on_shot = [](const pixel::ShotDone&, std::uint64_t) {};
  const RunResult r = run_pixel(s, o);
  Writer w;
  w.put(r.wave_stride_s);
  w.put<std::uint64_t>(r.traced_shots.size());
  for (std::uint64_t shot : r.traced_shots) w.put(shot);
  send(out, kTraced, w.bytes);
}

// The measurement the parent is filling: dense, as the histogrammer holds it.
struct Filling {
  std::uint64_t examined = 0;
  ShotTotals totals;
  std::vector<std::uint64_t> counts;  // per TDC code
  TimeSums times;                     // empty without the mean-timestamp estimator
  Filling(int spads, std::size_t codes, bool keep_times, double lsb_s, double shift_s)
      : totals(spads), counts(codes, 0), times(keep_times ? codes : 0, lsb_s, shift_s) {}
};

// The parent's side: segments in shot order into the run's figures.
class Merger {
 public:
  Merger(const scene::Scene& s, const Filling& empty, ReadoutRunner& readout,
         std::optional<ShotLogFile>& log, Clock::time_point start)
      : spm_(s.acquisition.shots), spads_(s.pixel.spads), totals_(empty.totals), filling_(empty),
        histogram_(empty.counts), readout_(readout), log_(log), start_(start) {}

  // Merges a unit's segments (its first shot is merged()); stops at a
  // reached convergence target.
  void unit(const std::string& bytes) {
    Reader r(bytes);
    while (!r.done() && !readout_.converged()) segment(r);
  }
  std::uint64_t merged() const { return merged_; }
  // Of the completed measurements, and of all merged shots.
  const ShotTotals& totals() const { return totals_; }
  const std::vector<std::uint64_t>& histogram() const { return histogram_; }
  std::uint64_t examined() const { return examined_ + filling_.examined; }

 private:
  void segment(Reader& r) {
    Filling& f = filling_;
    const auto first = r.get<std::uint64_t>();
    const auto shots = r.get<std::uint64_t>();
    if (first != merged_) throw std::runtime_error("run -j: a segment out of order");
    f.examined += r.get<std::uint64_t>();
    f.totals.add(get_totals(r, spads_));
    for (auto n = r.get<std::uint64_t>(); n > 0; --n)
      ++f.counts.at(static_cast<std::size_t>(r.get<std::int64_t>()));
    for (auto n = r.get<std::uint64_t>(); n > 0; --n) f.times.add(r.get<double>());
    merged_ += shots;
    const bool complete = merged_ % spm_ == 0;
    if (log_) log_->append(r.text(), complete);
    else r.text();
    if (!complete) return;
    const std::uint64_t m = merged_ / spm_ - 1;
    const double elapsed = std::chrono::duration<double>(Clock::now() - start_).count();
    readout_.add({m, spm_, &f.counts, &f.times}, merged_, elapsed);
    totals_.add(f.totals);
    for (std::size_t i = 0; i < histogram_.size(); ++i) histogram_[i] += f.counts[i];
    examined_ += f.examined;
    f.examined = 0;
    f.totals = ShotTotals(spads_);
    std::fill(f.counts.begin(), f.counts.end(), 0);
    f.times.clear();
  }

  std::uint64_t spm_;
  int spads_;
  ShotTotals totals_;
  Filling filling_;  // the measurement being filled
  std::vector<std::uint64_t> histogram_;
  std::uint64_t examined_ = 0, merged_ = 0;
  ReadoutRunner& readout_;
  std::optional<ShotLogFile>& log_;
  Clock::time_point start_;
};

// A unit takes about this long: long against a pipe round trip, short
// against the run (a slow worker holds the merge up by at most that much).
constexpr double kUnitSeconds = 0.05;
constexpr std::uint64_t kMaxUnitShots = 65536;
constexpr std::uint64_t kMaxUnitMeasurements = 1024;  // segments: about 0.5 kB each
constexpr std::size_t kUnitsPerWorker = 4;            // in flight or waiting to be merged

void resize(Worker& w) {
  const std::uint64_t n = w.unit.end - w.unit.first;
  const double took = std::chrono::duration<double>(Clock::now() - w.since).count();
  double next = took > 0 ? static_cast<double>(n) * kUnitSeconds / took : 2.0 * n;
  next = std::min(next, 2.0 * static_cast<double>(n));
  w.size = std::clamp<std::uint64_t>(static_cast<std::uint64_t>(next), 1, kMaxUnitShots);
}

// False: the worker is gone (its pipe is closed).
bool assign(Worker& w, const Unit& u) {
  const ssize_t n = ::write(w.to, &u, sizeof u);  // never blocks: one unit at a time
  if (n != static_cast<ssize_t>(sizeof u)) return false;
  w.unit = u;
  w.busy = true;
  w.since = Clock::now();
  return true;
}

// The traced shots of `selection` in [from, to), as ranges.
std::optional<Unit> traced_range(const pixel::ShotSelection& selection, std::uint64_t from,
                                 std::uint64_t to) {
  for (const auto& [a, b] : selection.ranges) {
    const std::uint64_t first = std::max(a, from), end = std::min(b + 1, to);
    if (first < end) return Unit{first, end};
  }
  return std::nullopt;
}

}  // namespace

int available_cores() {
  cpu_set_t set;
  CPU_ZERO(&set);
  if (::sched_getaffinity(0, sizeof set, &set) != 0) return 1;
  return std::max(1, CPU_COUNT(&set));
}

RunResult run_jobs(const scene::Scene& s, const RunOptions& opt, int jobs) {
  const auto start = Clock::now();
  RunResult r = begin_run(s, opt);  // the checks and the static warnings, once
  const PixelConfigs cfg(s, r.budget);
  ReadoutRunner readout = make_readout(s, opt);
  const std::uint64_t planned = s.acquisition.shots * s.acquisition.measurements;
  const Filling empty(cfg.spads, static_cast<std::size_t>(cfg.tdc.codes()), readout.needs_times(),
                      cfg.tdc.lsb_s, cfg.histogram_shift_s());
  std::optional<ShotLogFile> log;
  if (!opt.shot_log_path.empty()) log.emplace(opt.shot_log_path);
  Merger merger(s, empty, readout, log, start);

  // The workers write nothing but the VCD, check nothing, report nothing.
  RunOptions w = opt;
  w.vcd_path.clear();
  w.readout_files = {};
  w.stop_flag = nullptr;
  w.progress = nullptr;
  w.print_warnings = false;
  const IgnoreSigpipe sigpipe;
  Pool pool;
  for (int i = 0; i < jobs; ++i)
    pool.workers.push_back(
        spawn([&](int in, int out) { pixel_worker(s, w, readout.needs_times(), in, out); },
              pool.workers));
  std::optional<std::size_t> tracer;  // its index in pool.workers
  if (!opt.vcd_path.empty()) {
    RunOptions t = w;
    t.vcd_path = opt.vcd_path;
    pool.workers.push_back(
        spawn([&](int in, int out) { trace_worker(s, t, in, out); }, pool.workers));
    tracer = pool.workers.size() - 1;
  }

  const auto interrupted = [&] { return opt.stop_flag && *opt.stop_flag; };
  const auto failed = [&](std::size_t i, const std::string& why) {
    return std::runtime_error(fmt::format("run -j: worker {} of {} {}; no outputs written", i + 1,
                                          pool.workers.size(), why));
  };
  // Reads worker i's message: an ordinary worker's unit result goes to
  // `ready`, the tracer's last one to r; a dead worker or an error throws.
  std::map<std::uint64_t, std::string> ready;  // by first shot
  const auto gone = [&](std::size_t i) {
    Worker& wk = pool.workers[i];
    const int status = reap(std::exchange(wk.pid, -1));
    return failed(i, exit_text(status));
  };
  const auto give = [&](std::size_t i, const Unit& u) {
    if (!assign(pool.workers[i], u)) throw gone(i);
  };
  const auto take = [&](std::size_t i, Tag expected) {
    Worker& wk = pool.workers[i];
    Tag tag{};
    std::string payload;
    if (!receive(wk.from, tag, payload)) throw gone(i);
    if (tag == kError) throw failed(i, "failed: " + payload);
    if (tag != expected || (tag == kResult && !wk.busy))
      throw failed(i, "sent an unexpected message");
    if (tag == kTraced) {
      Reader rd(payload);
      r.wave_stride_s = rd.get<double>();
      r.traced_shots.resize(rd.get<std::uint64_t>());
      for (auto& shot : r.traced_shots) shot = rd.get<std::uint64_t>();
      return;
    }
    wk.busy = false;
    if (tracer && i == *tracer) return;
    resize(wk);
    ready.emplace(wk.unit.first, std::move(payload));
  };

  std::uint64_t next = 0, traced_to = 0;  // the next shot to hand out, to trace
  auto last_progress = start;
  std::vector<pollfd> fds;
  std::vector<std::size_t> of;  // fds[k] is worker of[k]'s
  while (merger.merged() < planned && !readout.converged() && !interrupted()) {
    std::size_t waiting = ready.size();
    for (const Worker& wk : pool.workers) waiting += wk.busy;
    for (std::size_t i = 0; i < static_cast<std::size_t>(jobs); ++i) {
      Worker& wk = pool.workers[i];
      if (wk.busy || next >= planned || waiting >= kUnitsPerWorker * jobs) continue;
      const std::uint64_t left = planned - next;
      const std::uint64_t n = std::min({wk.size, left, std::max<std::uint64_t>(1, left / jobs),
                                        kMaxUnitMeasurements * s.acquisition.shots});
      give(i, {next, next + n});
      next += n;
      ++waiting;
    }
    if (tracer && !pool.workers[*tracer].busy)
      if (auto u = traced_range(opt.vcd_shots, traced_to, merger.merged())) {
        give(*tracer, *u);
        traced_to = u->end;
      }
    if (opt.progress && std::chrono::duration<double>(Clock::now() - last_progress).count() >=
                            opt.progress_interval_s) {
      last_progress = Clock::now();
      opt.progress(merger.merged(), planned,
                   std::chrono::duration<double>(last_progress - start).count());
    }
    fds.clear();
    of.clear();
    for (std::size_t i = 0; i < pool.workers.size(); ++i)  // an idle one may die too
      if (pool.workers[i].pid > 0) {
        fds.push_back({pool.workers[i].from, POLLIN, 0});
        of.push_back(i);
      }
    if (::poll(fds.data(), fds.size(), 100) < 0) {
      if (errno == EINTR) continue;  // a signal: look at the flag
      throw std::runtime_error(fmt::format("run -j: poll: {}", std::strerror(errno)));
    }
    for (std::size_t k = 0; k < fds.size(); ++k)
      if (fds[k].revents) take(of[k], kResult);
    while (!ready.empty() && ready.begin()->first == merger.merged() && !readout.converged()) {
      merger.unit(ready.begin()->second);
      ready.erase(ready.begin());
    }
  }
  for (std::size_t i = 0; i < static_cast<std::size_t>(jobs); ++i) Pool::stop(pool.workers[i]);

  // The rest of the traced shots up to the last merged one, then the VCD.
  if (tracer) {
    Worker& t = pool.workers[*tracer];
    for (;;) {
      if (t.busy) take(*tracer, kResult);
      const auto u = traced_range(opt.vcd_shots, traced_to, merger.merged());
      if (!u) break;
      give(*tracer, *u);
      traced_to = u->end;
    }
    ::close(std::exchange(t.to, -1));  // no more: the worker writes the VCD and exits
    take(*tracer, kTraced);
    const int status = reap(std::exchange(t.pid, -1));
    Pool::stop(t);
    if (status != 0) throw failed(*tracer, exit_text(status));
  }

  r.shots_run = merger.merged();
  r.shots_planned = planned;
  r.interrupted = interrupted() && r.shots_run < planned;
  if (log) log->close(r.interrupted);
  r.spad_events_examined = merger.examined();
  finish_run(s, merger.totals(), merger.histogram(), readout, r);
  r.runtime_s = std::chrono::duration<double>(Clock::now() - start).count();
  return r;
}

}  // namespace dtof::tb

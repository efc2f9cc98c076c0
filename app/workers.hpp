// Worker processes for `run -j` and `sweep`: forked children (one SystemC
// kernel each, as SystemC elaborates once per process), a pipe each way,
// framed messages, tasks handed out one at a time, and every worker killed
// and reaped whatever ends the pool. The transport lives here only, so that
// another one (MPI ranks) can replace it; what a task and a result mean is
// the caller's.
#pragma once

#include <signal.h>
#include <sys/types.h>

#include <chrono>
#include <cstdint>
#include <cstring>
#include <functional>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <vector>

namespace dtof::tb {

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
      throw std::runtime_error("a worker sent a truncated message");
  }
  void take(void* to, std::size_t n) {
    need(n);
    std::memcpy(to, p_, n);
    p_ += n;
  }
  const char* p_;
  const char* end_;
};

// What a message is. `error` carries a worker's exception text (the pool
// reports it as the worker's failure); the others are the caller's.
enum class Tag : std::uint64_t { task, result, error, traced, bad_input };

// A worker's ends of its pipes.
struct Channel {
  int in = -1, out = -1;
  // The next task; false when the parent has no more.
  bool next(std::string& task) const;
  void send(Tag tag, const std::string& payload) const;
};

class Pool {
 public:
  // describe(worker, why) is the text of a failure ("exited with status 1",
  // "failed: WHAT", ...): the caller names the worker and what is lost.
  explicit Pool(std::function<std::string(std::size_t, const std::string&)> describe);
  Pool(const Pool&) = delete;
  Pool& operator=(const Pool&) = delete;
  ~Pool();

  // Forks a worker that runs body(channel) and exits (0, or 1 after sending
  // an exception as an error message); returns its index. The worker dies
  // with the parent and sits in its own process group, so a terminal's Ctrl-C
  // reaches the parent only: the parent stops the workers. Its stdout is
  // /dev/null (the parent's is the user's).
  std::size_t spawn(const std::function<void(const Channel&)>& body);
  std::size_t size() const { return workers_.size(); }
  bool running(std::size_t i) const { return workers_[i].pid > 0; }
  // Given a task whose result has not come back.
  bool busy(std::size_t i) const { return workers_[i].busy; }
  // When worker i was given its current task.
  std::chrono::steady_clock::time_point since(std::size_t i) const { return workers_[i].since; }
  std::size_t running_count() const;

  // Hands worker i a task (small: it never blocks); a dead worker throws.
  void give(std::size_t i, const std::string& task);
  // No more tasks for worker i: its Channel::next returns false.
  void end_tasks(std::size_t i);

  struct Message {
    std::size_t worker;
    Tag tag;
    std::string payload;
  };
  // The messages of the running workers within timeout_ms (none on a
  // signal: the caller looks at its flag). A result frees its worker for the
  // next task. A worker that died, sent an error, or a result without a task
  // throws std::runtime_error(describe(...)).
  std::vector<Message> wait(int timeout_ms);
  // Waits for worker i to end; throws describe(...) unless it exited with 0.
  void join(std::size_t i);
  // Kills and reaps worker i (nothing if it has ended).
  void stop(std::size_t i);

 private:
  struct Worker {
    pid_t pid = -1;
    int to = -1, from = -1;  // the parent's ends of its two pipes
    bool busy = false;
    std::chrono::steady_clock::time_point since;
  };
  [[noreturn]] void gone(std::size_t i);
  std::vector<Worker> workers_;
  std::function<std::string(std::size_t, const std::string&)> describe_;
  struct sigaction old_sigpipe_ {};  // restored when the pool is gone
};

// Tasks run by other processes (the MPI ranks of app/mpi.hpp), as the lead
// (rank 0) sees them: a rank asks for a task per free local worker, the lead
// answers with one or none, and the rank sends back each task's result with
// the task. What the bytes mean is the caller's (a sweep's point, a frame's
// block of pixels).
class RemoteTasks {
 public:
  struct Event {
    enum Kind { ready, result, failed, bad_input, gone } kind;  // gone: the rank asks no more
    int rank = 0;
    std::string task, bytes;  // result: the task and its result; failed, bad_input: the text
  };
  virtual ~RemoteTasks() = default;
  virtual int ranks() const = 0;
  // The events so far, without waiting.
  virtual std::vector<Event> poll() = 0;
  virtual void give(int rank, const std::string& task) = 0;
  virtual void refuse(int rank) = 0;  // no more tasks
};

// Tasks run in this process's workers: how a rank >= 1 runs what the lead
// gives it (and a frame's lead its own share).
class LocalTasks {
 public:
  struct Done {
    std::string task, result;
  };
  virtual ~LocalTasks() = default;
  virtual std::size_t capacity() const = 0;  // tasks at a time
  // Tasks to hold beyond capacity, so that a worker that frees up starts its
  // next one without waiting for the lead's answer (short tasks).
  virtual std::size_t ahead() const { return 0; }
  virtual std::size_t running() const = 0;
  virtual void start(const std::string& task) = 0;
  // The tasks done within timeout_ms. A failed worker throws std::runtime_error
  // naming its task, a task's scene refused throws BadInput.
  virtual std::vector<Done> wait(int timeout_ms) = 0;
};

}  // namespace dtof::tb

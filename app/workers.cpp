#include "workers.hpp"

#include <fmt/format.h>

#include <fcntl.h>
#include <poll.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <utility>

namespace dtof::tb {

namespace {

void write_all(int fd, const char* data, std::size_t n) {
  while (n > 0) {
    const ssize_t w = ::write(fd, data, n);
    if (w < 0 && errno == EINTR) continue;
    if (w < 0) throw std::runtime_error(fmt::format("pipe write: {}", std::strerror(errno)));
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
    if (r < 0) throw std::runtime_error(fmt::format("pipe read: {}", std::strerror(errno)));
    if (r == 0) return false;
    got += static_cast<std::size_t>(r);
  }
  return true;
}

std::string frame(Tag tag, const std::string& payload) {
  const std::uint64_t header[2] = {static_cast<std::uint64_t>(tag), payload.size()};
  return std::string(reinterpret_cast<const char*>(header), sizeof header) + payload;
}

// False at the end of the stream, the message whole or not (the writer died).
bool receive(int fd, Tag& tag, std::string& payload) {
  std::uint64_t header[2];
  if (!read_all(fd, reinterpret_cast<char*>(header), sizeof header)) return false;
  tag = static_cast<Tag>(header[0]);
  payload.resize(header[1]);
  return read_all(fd, payload.data(), payload.size());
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

void close_fd(int& fd) {
  if (fd >= 0) ::close(std::exchange(fd, -1));
}

}  // namespace

bool Channel::next(std::string& task) const {
  Tag tag{};
  return receive(in, tag, task);
}

void Channel::send(Tag tag, const std::string& payload) const {
  const std::string f = frame(tag, payload);
  write_all(out, f.data(), f.size());
}

Pool::Pool(std::function<std::string(std::size_t, const std::string&)> describe)
    : describe_(std::move(describe)) {
  // A write to a dead worker's pipe must fail with EPIPE, not kill the parent.
  struct sigaction ign {};
  ign.sa_handler = SIG_IGN;
  ::sigaction(SIGPIPE, &ign, &old_sigpipe_);
}

Pool::~Pool() {
  for (std::size_t i = 0; i < workers_.size(); ++i) stop(i);
  ::sigaction(SIGPIPE, &old_sigpipe_, nullptr);
}

std::size_t Pool::spawn(const std::function<void(const Channel&)>& body) {
  int down[2], up[2];
  if (::pipe(down) != 0 || ::pipe(up) != 0)
    throw std::runtime_error(fmt::format("pipe: {}", std::strerror(errno)));
  std::fflush(nullptr);  // nothing buffered is written twice
  const pid_t parent = ::getpid();
  const pid_t pid = ::fork();
  if (pid < 0) throw std::runtime_error(fmt::format("fork: {}", std::strerror(errno)));
  if (pid == 0) {
    ::prctl(PR_SET_PDEATHSIG, SIGKILL);
    if (::getppid() != parent) ::_exit(1);
    ::setpgid(0, 0);
    for (int sig : {SIGINT, SIGTERM, SIGPIPE}) ::signal(sig, SIG_DFL);
    ::close(down[1]);
    ::close(up[0]);
    for (Worker& w : workers_) {
      close_fd(w.to);
      close_fd(w.from);
    }
    const int null = ::open("/dev/null", O_WRONLY);
    if (null >= 0) ::dup2(null, STDOUT_FILENO);
    const Channel channel{down[0], up[1]};
    int rc = 0;
    try {
      body(channel);
    } catch (const std::exception& e) {
      rc = 1;
      try {
        channel.send(Tag::error, e.what());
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
  workers_.push_back(w);
  return workers_.size() - 1;
}

std::size_t Pool::running_count() const {
  std::size_t n = 0;
  for (const Worker& w : workers_) n += w.pid > 0;
  return n;
}

void Pool::gone(std::size_t i) {
  const int status = reap(std::exchange(workers_[i].pid, -1));
  stop(i);
  throw std::runtime_error(describe_(i, exit_text(status)));
}

void Pool::give(std::size_t i, const std::string& task) {
  Worker& w = workers_[i];
  const std::string f = frame(Tag::task, task);
  // One task at a time, far below the pipe's capacity: this never blocks.
  const ssize_t n = ::write(w.to, f.data(), f.size());
  if (n != static_cast<ssize_t>(f.size())) gone(i);
  w.busy = true;
  w.since = std::chrono::steady_clock::now();
}

void Pool::end_tasks(std::size_t i) { close_fd(workers_[i].to); }

std::vector<Pool::Message> Pool::wait(int timeout_ms) {
  std::vector<pollfd> fds;
  std::vector<std::size_t> of;                       // fds[k] is worker of[k]'s
  for (std::size_t i = 0; i < workers_.size(); ++i)  // an idle one may die too
    if (workers_[i].pid > 0) {
      fds.push_back({workers_[i].from, POLLIN, 0});
      of.push_back(i);
    }
  std::vector<Message> out;
  if (::poll(fds.data(), fds.size(), timeout_ms) < 0) {
    if (errno == EINTR) return out;  // a signal: the caller looks at its flag
    throw std::runtime_error(fmt::format("poll: {}", std::strerror(errno)));
  }
  for (std::size_t k = 0; k < fds.size(); ++k) {
    if (!fds[k].revents) continue;
    const std::size_t i = of[k];
    Message m{i, Tag::result, {}};
    if (!receive(workers_[i].from, m.tag, m.payload)) gone(i);
    if (m.tag == Tag::error) {
      stop(i);
      throw std::runtime_error(describe_(i, "failed: " + m.payload));
    }
    if (m.tag == Tag::result && !workers_[i].busy) {
      stop(i);
      throw std::runtime_error(describe_(i, "sent an unexpected message"));
    }
    if (m.tag == Tag::result) workers_[i].busy = false;
    out.push_back(std::move(m));
  }
  return out;
}

void Pool::join(std::size_t i) {
  Worker& w = workers_[i];
  close_fd(w.to);
  close_fd(w.from);
  const int status = reap(std::exchange(w.pid, -1));
  if (status != 0) throw std::runtime_error(describe_(i, exit_text(status)));
}

void Pool::stop(std::size_t i) {
  Worker& w = workers_[i];
  close_fd(w.to);
  close_fd(w.from);
  if (w.pid < 0) return;
  ::kill(w.pid, SIGKILL);
  reap(std::exchange(w.pid, -1));
}

}  // namespace dtof::tb

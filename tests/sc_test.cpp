#include "sc_test.hpp"

#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <exception>
#include <stdexcept>
#include <string>

// libsystemc wants an sc_main to link; gtest_main is the program's main.
int sc_main(int, char*[]) { return 0; }

namespace sc_test {

Record simulate(const std::function<void(Record&)>& elaborate) {
  int fds[2];
  if (pipe(fds) != 0) {
    ADD_FAILURE() << "pipe failed";
    return {};
  }
  std::fflush(nullptr);  // nothing buffered is written twice
  const pid_t pid = fork();
  if (pid == 0) {
    close(fds[0]);
    int code = 0;
    try {
      Record record;
      elaborate(record);
      sc_core::sc_start();
      const char* p = reinterpret_cast<const char*>(record.data());
      for (std::size_t left = record.size() * sizeof(double); left > 0;) {
        const ssize_t n = write(fds[1], p, left);
        if (n <= 0) throw std::runtime_error("write to the parent failed");
        p += n;
        left -= static_cast<std::size_t>(n);
      }
    } catch (const std::exception& e) {
      std::fprintf(stderr, "simulation failed: %s\n", e.what());
      code = 1;
    }
    _exit(code);
  }
  close(fds[1]);
  if (pid < 0) {
    close(fds[0]);
    ADD_FAILURE() << "fork failed";
    return {};
  }
  std::string bytes;
  char buf[65536];
  for (ssize_t n; (n = read(fds[0], buf, sizeof buf)) != 0;)
    if (n > 0) bytes.append(buf, static_cast<std::size_t>(n));
    else if (errno != EINTR) break;
  close(fds[0]);
  int status = 0;
  while (waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << "the simulation's child failed";
  Record record(bytes.size() / sizeof(double));
  std::memcpy(record.data(), bytes.data(), record.size() * sizeof(double));
  return record;
}

}  // namespace sc_test

#include "output_set.hpp"

#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <fmt/format.h>
#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <thread>

namespace dtof::tb {

namespace fs = std::filesystem;

SignalBlock::SignalBlock() {
  sigset_t set;
  sigemptyset(&set);
  sigaddset(&set, SIGINT);
  sigaddset(&set, SIGTERM);
  sigprocmask(SIG_BLOCK, &set, &old);
}
SignalBlock::~SignalBlock() { sigprocmask(SIG_SETMASK, &old, nullptr); }

namespace {

const char* kind_of(mode_t m) {
  if (S_ISDIR(m)) return "a directory";
  if (S_ISCHR(m)) return "a character device";
  if (S_ISBLK(m)) return "a block device";
  if (S_ISFIFO(m)) return "a FIFO";
  if (S_ISSOCK(m)) return "a socket";
  if (S_ISLNK(m)) return "a symbolic link";
  return "not a regular file";
}

// The one rule for a destination: absent, or a regular file (never followed
// through a symlink: rename would replace the link, or a device, itself).
void check_destination(const std::string& option, const std::string& path, const char* when) {
  struct stat st {};
  if (::lstat(path.c_str(), &st) != 0 || S_ISREG(st.st_mode)) return;
  throw OutputPathError(fmt::format("{} '{}': is {}{}; an output only replaces a regular file",
                                    option, path, kind_of(st.st_mode), when));
}

std::string errno_text() { return std::strerror(errno); }

mode_t file_mode() {  // what a plain open(O_CREAT, 0666) would give
  const mode_t mask = ::umask(0);
  ::umask(mask);
  return 0666 & ~mask;
}

}  // namespace

void OutputSet::directory(const char* option, const std::string& dir) {
  std::error_code ec;
  if (fs::exists(dir, ec) && !fs::is_directory(dir, ec))
    throw OutputPathError(fmt::format("{} '{}': exists and is not a directory", option, dir));
  make_dirs(option, dir, dir);
}

void OutputSet::make_dirs(const char* option, const std::string& path, const std::string& dir) {
  std::vector<std::string> missing;  // deepest first
  std::error_code ec;
  for (fs::path d = dir; !d.empty() && !fs::exists(d, ec); d = d.parent_path()) {
    missing.push_back(d.string());
    if (d == d.parent_path()) break;
  }
  {
    const SignalBlock hold;  // deeper than any directory recorded before
    left_.dirs.insert(left_.dirs.begin(), missing.begin(), missing.end());
  }
  fs::create_directories(dir, ec);
  if (ec)
    throw OutputPathError(
        fmt::format("{} '{}': cannot create directory '{}': {}", option, path, dir, ec.message()));
}

namespace {

// An unnamed file in `dir`, reachable by the path /proc/self/fd/N; -1 where
// the file system (or a missing /proc) does not allow it.
int unnamed_temporary(const std::string& dir, mode_t mode) {
  const int fd = ::open(dir.c_str(), O_TMPFILE | O_RDWR | O_CLOEXEC, mode);
  if (fd < 0) return -1;
  if (::access(fmt::format("/proc/self/fd/{}", fd).c_str(), W_OK) != 0) {
    ::close(fd);
    return -1;
  }
  return fd;
}

// Gives the unnamed temporary `fd` a fresh name ".NAME.XXXXXX" in `dir`.
std::string link_unnamed(int fd, const fs::path& path) {
  const fs::path dir = path.parent_path().empty() ? "." : path.parent_path();
  static unsigned counter = 0;
  for (int attempt = 0;; ++attempt) {
    std::string name =
        (dir /
         fmt::format(".{}.{:06x}", path.filename().string(),
                     (static_cast<unsigned>(::getpid()) * 2654435761u + ++counter) & 0xffffff))
            .string();
    if (::linkat(AT_FDCWD, fmt::format("/proc/self/fd/{}", fd).c_str(), AT_FDCWD, name.c_str(),
                 AT_SYMLINK_FOLLOW) == 0)
      return name;
    if (errno != EEXIST || attempt > 100) return {};
  }
}

}  // namespace

const std::string& OutputSet::add(const char* option, const std::string& path) {
  check_destination(option, path, "");
  const fs::path p(path);
  const std::string dir = p.parent_path().empty() ? "." : p.parent_path().string();
  make_dirs(option, path, dir);
  for (const Output& o : outputs_)
    if (fs::equivalent(
            fs::path(o.path).parent_path().empty() ? "." : fs::path(o.path).parent_path(), dir) &&
        fs::path(o.path).filename() == p.filename())
      throw OutputPathError(
          fmt::format("{} '{}': the same file as {} '{}'", option, path, o.option, o.path));
  static const mode_t mode = file_mode();
  const SignalBlock hold;  // created and recorded as one step
  Output o{option, path, {}, unnamed_temporary(dir, mode), true};
  if (o.fd >= 0) {
    o.temporary = fmt::format("/proc/self/fd/{}", o.fd);
  } else {
    o.unnamed = false;
    o.temporary = (fs::path(dir) / ("." + p.filename().string() + ".XXXXXX")).string();
    o.fd = ::mkstemp(o.temporary.data());
    if (o.fd < 0)
      throw OutputPathError(
          fmt::format("{} '{}': cannot write in '{}': {}", option, path, dir, errno_text()));
    ::fchmod(o.fd, mode);
    left_.files.push_back(o.temporary);
  }
  outputs_.push_back(o);
  return outputs_.back().temporary;
}

OutputSet::Output& OutputSet::find(const std::string& path) {
  for (Output& o : outputs_)
    if (o.path == path) return o;
  throw std::logic_error("not an output of this run: " + path);
}

void OutputSet::write(const std::string& path, const std::string& content) {
  const Output& o = find(path);
  bool ok = ::ftruncate(o.fd, 0) == 0;
  for (std::size_t done = 0; ok && done < content.size();) {
    const ssize_t n =
        ::pwrite(o.fd, content.data() + done, content.size() - done, static_cast<off_t>(done));
    if (n < 0 && errno == EINTR) continue;
    ok = n > 0;
    if (ok) done += static_cast<std::size_t>(n);
  }
  if (!ok)
    throw OutputPathError(fmt::format("{} '{}': cannot write: {}", o.option, o.path, errno_text()));
}

namespace {

// Exclusive flock()s on the outputs' directories, taken in one order (so two
// sets never wait on each other) and released at the end of the scope. Another
// run holds one for its renames only (milliseconds): after 1 s of waiting the
// holder is not a run of ours, and the commit fails rather than hang with the
// signals held.
struct DirectoryLocks {
  struct Dir {
    std::string path, option, output;
  };
  explicit DirectoryLocks(std::vector<Dir> dirs) {
    for (Dir& d : dirs) {
      std::error_code ec;
      const fs::path c = fs::weakly_canonical(d.path, ec);
      if (!ec) d.path = c.string();
    }
    std::sort(dirs.begin(), dirs.end(), [](const Dir& a, const Dir& b) { return a.path < b.path; });
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(1);
    for (std::size_t i = 0; i < dirs.size(); ++i) {
      if (i > 0 && dirs[i].path == dirs[i - 1].path) continue;
      const int fd = ::open(dirs[i].path.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
      if (fd < 0) continue;  // the rename below reports the problem
      fds.push_back(fd);
      while (::flock(fd, LOCK_EX | LOCK_NB) != 0) {
        if (errno != EWOULDBLOCK && errno != EINTR)
          break;  // no locks here (some network file systems)
        if (std::chrono::steady_clock::now() > deadline) {
          release();
          throw OutputPathError(
              fmt::format("{} '{}': its directory '{}' stayed locked by another process for 1 s; "
                          "nothing was renamed",
                          dirs[i].option, dirs[i].output, dirs[i].path));
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(5));
      }
    }
  }
  ~DirectoryLocks() { release(); }
  void release() {
    for (int fd : fds) {
      ::fsync(fd);  // the renames themselves, durably
      ::close(fd);  // and unlocked
    }
    fds.clear();
  }
  std::vector<int> fds;
};

}  // namespace

void OutputSet::commit() {
  const SignalBlock hold;  // all renamed, or (a signal held meanwhile) none
  for (const Output& o : outputs_)
    if (::fsync(o.fd) != 0)
      throw OutputPathError(
          fmt::format("{} '{}': cannot write: {}", o.option, o.path, errno_text()));
  std::vector<DirectoryLocks::Dir> dirs;
  for (const Output& o : outputs_) {
    const fs::path parent = fs::path(o.path).parent_path();
    dirs.push_back({parent.empty() ? "." : parent.string(), o.option, o.path});
  }
  DirectoryLocks locks(dirs);
  for (const Output& o : outputs_)
    check_destination(o.option, o.path, " (it appeared during the run)");
  for (Output& o : outputs_) {
    if (!o.unnamed) continue;
    o.temporary = link_unnamed(o.fd, o.path);
    if (o.temporary.empty())
      throw OutputPathError(
          fmt::format("{} '{}': cannot name the temporary: {}", o.option, o.path, errno_text()));
    o.unnamed = false;
    left_.files.push_back(o.temporary);  // a failure below removes it
  }
  for (const std::string& f : obsolete_) ::unlink(f.c_str());  // unlink: never a directory
  for (const Output& o : outputs_)
    if (::rename(o.temporary.c_str(), o.path.c_str()) != 0) {
      const std::string reason = errno_text();
      // Some are in: the earlier set loses its marker (the last output) rather
      // than look complete with files of two runs.
      ::unlink(outputs_.back().path.c_str());
      throw OutputPathError(fmt::format("{} '{}': cannot rename '{}' into place: {}", o.option,
                                        o.path, o.temporary, reason));
    }
  for (const Output& o : outputs_) ::close(o.fd);
  outputs_.clear();
  left_ = {};  // nothing of ours to remove any more: the directories hold the outputs
}

void OutputSet::discard() noexcept {
  const SignalBlock hold;
  for (const Output& o : outputs_) ::close(o.fd);
  for (const std::string& f : left_.files) ::unlink(f.c_str());
  for (const std::string& d : left_.dirs) ::rmdir(d.c_str());  // only if empty
  outputs_.clear();
  left_ = {};
}

}  // namespace dtof::tb

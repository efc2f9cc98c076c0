#include "output_set.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fmt/format.h>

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
    throw OutputPathError(fmt::format("{} '{}': cannot create directory '{}': {}", option, path,
                                      dir, ec.message()));
}

const std::string& OutputSet::add(const char* option, const std::string& path) {
  check_destination(option, path, "");
  const fs::path p(path);
  const std::string dir = p.parent_path().empty() ? "." : p.parent_path().string();
  make_dirs(option, path, dir);
  for (const Output& o : outputs_)
    if (fs::equivalent(fs::path(o.path).parent_path().empty() ? "." : fs::path(o.path).parent_path(),
                       dir) &&
        fs::path(o.path).filename() == p.filename())
      throw OutputPathError(
          fmt::format("{} '{}': the same file as {} '{}'", option, path, o.option, o.path));
  std::string temporary = (fs::path(dir) / ("." + p.filename().string() + ".XXXXXX")).string();
  const SignalBlock hold;  // created and recorded as one step
  const int fd = ::mkstemp(temporary.data());
  if (fd < 0)
    throw OutputPathError(
        fmt::format("{} '{}': cannot write in '{}': {}", option, path, dir, errno_text()));
  static const mode_t mode = file_mode();
  ::fchmod(fd, mode);
  ::close(fd);
  left_.files.push_back(temporary);
  outputs_.push_back({option, path, temporary});
  return outputs_.back().temporary;
}

OutputSet::Output& OutputSet::find(const std::string& path) {
  for (Output& o : outputs_)
    if (o.path == path) return o;
  throw std::logic_error("not an output of this run: " + path);
}

void OutputSet::write(const std::string& path, const std::string& content) {
  const Output& o = find(path);
  const int fd = ::open(o.temporary.c_str(), O_WRONLY | O_TRUNC | O_NOFOLLOW | O_CLOEXEC);
  bool ok = fd >= 0;
  for (std::size_t done = 0; ok && done < content.size();) {
    const ssize_t n = ::write(fd, content.data() + done, content.size() - done);
    if (n < 0 && errno == EINTR) continue;
    ok = n > 0;
    if (ok) done += static_cast<std::size_t>(n);
  }
  const std::string reason = ok ? "" : errno_text();
  if (fd >= 0) ::close(fd);
  if (!ok)
    throw OutputPathError(fmt::format("{} '{}': cannot write: {}", o.option, o.path, reason));
}

void OutputSet::commit() {
  const SignalBlock hold;  // all renamed, or (a signal held meanwhile) none
  for (const Output& o : outputs_) {
    const int fd = ::open(o.temporary.c_str(), O_RDONLY | O_NOFOLLOW | O_CLOEXEC);
    if (fd < 0 || ::fsync(fd) != 0) {
      const std::string reason = errno_text();
      if (fd >= 0) ::close(fd);
      throw OutputPathError(fmt::format("{} '{}': cannot write: {}", o.option, o.path, reason));
    }
    ::close(fd);
  }
  for (const Output& o : outputs_) check_destination(o.option, o.path, " (it appeared during the run)");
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
  for (const Output& o : outputs_) {  // the renames themselves, durably
    const fs::path parent = fs::path(o.path).parent_path();
    const int fd = ::open(parent.empty() ? "." : parent.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
    if (fd < 0) continue;
    ::fsync(fd);
    ::close(fd);
  }
  outputs_.clear();
  left_ = {};  // nothing of ours to remove any more: the directories hold the outputs
}

void OutputSet::discard() noexcept {
  const SignalBlock hold;
  for (const std::string& f : left_.files) ::unlink(f.c_str());
  for (const std::string& d : left_.dirs) ::rmdir(d.c_str());  // only if empty
  outputs_.clear();
  left_ = {};
}

}  // namespace dtof::tb

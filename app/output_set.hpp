// The files a run writes, all or none. Every output gets a temporary before
// the simulation starts: an unnamed file in its directory (O_TMPFILE, written
// through /proc/self/fd/N), so that even a killed run leaves nothing behind;
// where the file system lacks O_TMPFILE, a unique ".NAME.XXXXXX" next to it.
// commit() fsyncs them all and only then names and renames them into place,
// summary.json (added last) last, holding a lock on each directory so that
// concurrent runs into one directory leave one run's whole set. An output only
// ever replaces a regular file or creates a new one: a directory, device, FIFO,
// socket or symlink at its path is refused, before the run and again at rename time.
#pragma once

#include <signal.h>

#include <stdexcept>
#include <string>
#include <vector>

#include "physics/bad_input.hpp"

namespace dtof::tb {

// A bad or unwritable output path; the message names the option, the path and
// the reason (exit 2).
struct OutputPathError : BadInput {
  using BadInput::BadInput;
};

// Holds SIGINT/SIGTERM back for its lifetime.
struct SignalBlock {
  sigset_t old{};
  SignalBlock();
  ~SignalBlock();
  SignalBlock(const SignalBlock&) = delete;
  SignalBlock& operator=(const SignalBlock&) = delete;
};

// What a signal handler removes to leave nothing behind. Changed only while
// SIGINT/SIGTERM are blocked, so a handler reads it whole (unlink and rmdir
// are async-signal-safe).
struct Leftovers {
  std::vector<std::string> files, dirs;  // dirs deepest first
};

class OutputSet {
 public:
  OutputSet() = default;
  OutputSet(const OutputSet&) = delete;
  OutputSet& operator=(const OutputSet&) = delete;
  ~OutputSet() { discard(); }
  // (Leftovers are the named temporaries only: an unnamed one goes with the process.)

  // The output directory of `option`: created if missing.
  void directory(const char* option, const std::string& dir);
  // An output file: checks its path, creates its directory and an empty unique
  // temporary; returns the temporary's path (where the run writes it).
  const std::string& add(const char* option, const std::string& path);
  // Writes the whole content of an added output into its temporary.
  void write(const std::string& path, const std::string& content);
  // A file of an earlier run that this one's set would contradict: removed at commit.
  void obsolete(const std::string& path) { obsolete_.push_back(path); }
  // fsyncs every temporary, re-checks every destination, renames them in
  // (the last added last) and removes the obsolete files.
  void commit();
  // Removes the temporaries and the directories this set created (if empty).
  void discard() noexcept;
  const Leftovers& leftovers() const { return left_; }

 private:
  struct Output {
    std::string option, path, temporary;  // temporary: where the run writes it
    int fd = -1;                          // the temporary, open until commit or discard
    bool unnamed = false;                 // O_TMPFILE: named only at commit
  };
  Output& find(const std::string& path);
  void make_dirs(const char* option, const std::string& path, const std::string& dir);
  std::vector<Output> outputs_;
  std::vector<std::string> obsolete_;
  Leftovers left_;
};

}  // namespace dtof::tb

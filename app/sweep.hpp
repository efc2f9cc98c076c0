// `dtofsim sweep`: a grid of scene overrides, each point a whole `dtofsim
// run` in its own forked worker (SystemC elaborates once per process), N at
// a time, its outputs in DIR/points/NNNN/; then DIR/sweep.csv, one row per
// point in grid order, built from the points' summary.json files, so a
// resumed sweep writes the same CSV as an uninterrupted one (docs/sweeps.md).
#pragma once

#include <csignal>
#include <functional>
#include <string>
#include <vector>

#include "physics/bad_input.hpp"

namespace dtof::tb {

// A bad --sweep, a point the scene refuses, a --resume of another sweep (exit 2).
struct SweepError : BadInput {
  using BadInput::BadInput;
};

// One --sweep: a key and its values, as --set takes them ("0.3 m", "2").
struct Axis {
  std::string key, spec;
  std::vector<std::string> values;
  bool log = false;  // a log range
};

// KEY=START:STOP:N[:lin|:log][ UNIT] (N values, endpoints included) or
// KEY=A,B,C (each value as --set takes it); throws SweepError naming the spec.
Axis parse_axis(const std::string& spec);

// The points in grid order, the first axis slowest: each point's value index per axis.
std::vector<std::vector<std::size_t>> grid(const std::vector<Axis>& axes);

// What a point's worker runs: `dtofsim run` with these --set's into out_dir
// (argv is that command, for the point's provenance); returns its exit code.
struct PointRun {
  std::vector<std::string> sets;
  std::string out_dir;
  std::vector<std::string> argv;
};

struct Channel;

// Points run by other processes (the MPI ranks of app/mpi.hpp): they ask for
// points, the sweep answers with the next one or none, and they send back the
// point's output files, which the sweep writes as its own workers' would be.
class RemotePoints {
 public:
  struct File {
    std::string name, bytes;
  };
  struct Event {
    enum Kind { ready, result, failed, bad_input, gone } kind;  // gone: the rank asks no more
    int rank = 0;
    std::size_t point = 0;    // result
    std::vector<File> files;  // result
    std::string why;          // failed, bad_input: the rank's text, naming the point
  };
  virtual ~RemotePoints() = default;
  virtual int ranks() const = 0;
  // The events so far, without waiting.
  virtual std::vector<Event> poll() = 0;
  virtual void give(int rank, std::size_t point, const std::string& label, const PointRun& run) = 0;
  virtual void refuse(int rank) = 0;  // no more points
};

struct SweepOptions {
  std::string scene, out_dir, level;
  std::vector<std::string> sets, specs, plots, argv;
  int jobs = 1;
  bool resume = false, progress = false, quiet = false;
  std::function<int(const PointRun&)> run_point;  // in a forked worker
  std::function<int(const std::string&)> plot;    // `dtofsim plot DIR`
  std::function<void()> started;                  // the points are about to run
  volatile std::sig_atomic_t* stop_flag = nullptr;
  RemotePoints* remote = nullptr;  // none: a local sweep
};

// A point's forked worker: waits for its task, runs the point at -j 1, and
// sends a result, or the scene's refusal as bad input.
void point_worker(const SweepOptions& o, const PointRun& run, const Channel& c);

// The figures `dtofsim plot` draws without --plot.
const std::vector<std::string>& default_plots();

// Runs the sweep; returns the exit code (128 + signal when interrupted).
int sweep(const SweepOptions& options);

}  // namespace dtof::tb

// `dtofsim sweep`: a grid of scene overrides, each point a whole `dtofsim
// run` in its own forked worker (SystemC elaborates once per process), N at
// a time, its outputs in DIR/points/NNNN/; then DIR/sweep.csv, one row per
// point in grid order, built from the points' summary.json files, so a
// resumed sweep writes the same CSV as an uninterrupted one (docs/sweeps.md).
#pragma once

#include <csignal>
#include <functional>
#include <memory>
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

class RemoteTasks;
class LocalTasks;

struct SweepOptions {
  std::string scene, out_dir, level;
  std::vector<std::string> sets, specs, plots, argv;
  int jobs = 1;
  bool resume = false, progress = false, quiet = false;
  std::function<int(const PointRun&)> run_point;  // in a forked worker
  std::function<int(const std::string&)> plot;    // `dtofsim plot DIR`
  std::function<void()> started;                  // the points are about to run
  volatile std::sig_atomic_t* stop_flag = nullptr;
  RemoteTasks* remote = nullptr;  // the other MPI ranks; none: a local sweep
};

// An MPI rank's side of the sweep (app/mpi.hpp): it runs the points the lead
// gives it, each in its own -j 1 worker, into a temporary directory of this
// node (removed with the returned object), and returns their files' bytes.
std::unique_ptr<LocalTasks> point_tasks(const SweepOptions& options, int rank);

// The figures `dtofsim plot` draws without --plot.
const std::vector<std::string>& default_plots();

// Runs the sweep; returns the exit code (128 + signal when interrupted).
int sweep(const SweepOptions& options);

}  // namespace dtof::tb

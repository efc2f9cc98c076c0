// `dtofsim run -j N`: the shots of a run split over N worker processes, each
// with its own SystemC kernel (one elaboration per worker, fed range after
// range of shots), merged in shot order by the parent, so that every output
// is the same for every N (the random streams are keyed by shot).
//
// The split is generic: a unit of work is a contiguous range of shots, handed
// out dynamically (its size follows the worker's measured speed), and its
// result comes back over a pipe as bytes that the parent merges in unit
// order, holding at most a few units per worker (memory bounded whatever the
// shots). The pixel's merge: the per-shot statistics and histograms are exact
// integer sums (pixel/stats.hpp, readout::TimeSums), and the readout
// (estimators, convergence target, measurements.csv) runs in the parent on
// the measurements in order. The VCD's shots run in one more worker, once
// they are merged (so a convergence target cuts them where -j 1 does).
// The processes and pipes are app/workers.hpp's.
#pragma once

#include "pixel_tb.hpp"

namespace dtof::tb {

// Every core this process may run on (sched_getaffinity).
int available_cores();

// As run_pixel, with `jobs` >= 2 workers. A failed worker (an error, killed,
// out of memory) throws std::runtime_error naming it; the workers are gone
// (killed and reaped) when this returns or throws.
RunResult run_jobs(const scene::Scene& scene, const RunOptions& options, int jobs);

}  // namespace dtof::tb

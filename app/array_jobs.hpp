// `dtofsim run ARRAY_SCENE -j N` (issue 12): the frame's pixels in blocks over
// N worker processes (app/workers.hpp), each elaborating ONE ArrayTestbench and
// running the blocks it is handed, as they free up. Each pixel's PixelResult
// (the whole RunResult) comes back as bytes; the parent puts the pixels in
// index order. -j 1 runs the same blocks in this process through the same
// bytes, so every N gives the same outputs (a pixel's random streams are keyed
// by its index, not by who runs it). Under mpirun the other ranks take
// blocks too, as their workers free up.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "array.hpp"

namespace dtof::tb {

class RemoteTasks;
class LocalTasks;

// The frame with `jobs` >= 1 (1: in this process). options: stop_flag ends it
// (interrupted, the workers killed and reaped), progress gets pixel-shots at
// most every progress_interval_s, print_warnings as ArrayTestbench. A failed
// worker (an error, killed, out of memory) throws std::runtime_error naming it
// and its pixels; the workers are gone when this returns or throws.
// remote: the other MPI ranks (app/mpi.hpp), which run blocks too; the
// frame waits until each has said it wants no more. A failed rank throws
// std::runtime_error naming it and its worker's pixels.
ArrayResult run_array(const scene::Scene& scene, const RunOptions& options, int jobs,
                      RemoteTasks* remote = nullptr);

// An MPI rank's side of the frame: `jobs` forked workers, each elaborated
// once, running the blocks the lead hands out.
std::unique_ptr<LocalTasks> block_tasks(const scene::Scene& scene, const RunOptions& options,
                                        int jobs);

// The transport of pixel results, field by field (every field of RunResult).
std::string pixels_to_bytes(const std::vector<PixelResult>& pixels);
std::vector<PixelResult> pixels_from_bytes(const std::string& bytes);

}  // namespace dtof::tb

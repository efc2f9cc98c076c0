// `dtofsim run ARRAY_SCENE -j N` (issue 12): the frame's pixels in blocks over
// N worker processes (app/workers.hpp), each elaborating ONE ArrayTestbench and
// running the blocks it is handed, as they free up. Each pixel's PixelResult
// (the whole RunResult) comes back as bytes; the parent puts the pixels in
// index order. -j 1 runs the same blocks in this process through the same
// bytes, so every N gives the same outputs (a pixel's random streams are keyed
// by its index, not by who runs it).
#pragma once

#include <string>
#include <vector>

#include "array.hpp"

namespace dtof::tb {

// The frame with `jobs` >= 1 (1: in this process). options: stop_flag ends it
// (interrupted, the workers killed and reaped), progress gets pixel-shots at
// most every progress_interval_s, print_warnings as ArrayTestbench. A failed
// worker (an error, killed, out of memory) throws std::runtime_error naming it
// and its pixels; the workers are gone when this returns or throws.
ArrayResult run_array(const scene::Scene& scene, const RunOptions& options, int jobs);

// The transport of pixel results, field by field (every field of RunResult).
std::string pixels_to_bytes(const std::vector<PixelResult>& pixels);
std::vector<PixelResult> pixels_from_bytes(const std::string& bytes);

}  // namespace dtof::tb

// The altimeter mode of a flash imager (array.mode = altimeter; [13]:
// Perenzoni et al., JSSC 2017): every pixel runs as in the imaging mode, with
// its own SPADs, TDC and streams, and the histograms of all pixels, measurement
// by measurement, are summed into one channel that the same estimators read
// out (docs/arrays.md).
#pragma once

#include "array.hpp"

namespace dtof::tb {

struct ChannelResult {
  scene::Scene scene;  // the channel's: the centre pixel's, target.distance the pixels' mean range
  RunResult run;       // as a single run has it, over the summed histograms
  std::uint64_t pixels = 0;
};

// Every pixel of the array in this process, then their channel (result.channel).
ArrayResult run_altimeter(const scene::Scene& array_scene, const RunOptions& options);

}  // namespace dtof::tb

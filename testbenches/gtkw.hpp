// GTKWave save file for a pixel VCD: the signals grouped by stage, zoomed on
// the observation window. Written next to every VCD, so it always matches the
// SPAD count and the blocks the scene elaborated.
#pragma once

#include <string>

namespace dtof::tb {

struct GtkwLayout {
  std::string dumpfile;  // the VCD, relative to the save file
  int spads = 1;
  bool coincidence = false;
  double window_s = 64e-9;
};

std::string gtkw_text(const GtkwLayout& layout);

}  // namespace dtof::tb

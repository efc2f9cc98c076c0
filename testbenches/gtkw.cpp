#include "gtkw.hpp"

#include <cmath>
#include <fmt/format.h>

namespace dtof::tb {

namespace {

std::string group(const std::string& name, const std::string& body) {
  return "@800200\n-" + name + "\n" + body + "@1000200\n-" + name + "\n";
}

}  // namespace

std::string gtkw_text(const GtkwLayout& g) {
  // GTKWave's zoom is a power of two; -16.6 shows about 400 ps across the
  // default window (measured on GTKWave 3.3.118), so fit the window plus 25 %.
  const double zoom = -16.6 - std::log2(1.25 * g.window_s / 400e-12);
  std::string s = fmt::format(
      "[*] dtofsim pixel waveforms: gtkwave {0} <this file>\n"
      "[dumpfile] \"{0}\"\n[timestart] 0\n*{1:.6f} 0",
      g.dumpfile, zoom);
  for (int i = 0; i < 26; ++i) s += " -1";
  s += "\n[size] 1400 800\n[pos] -1 -1\n[treeopen] SystemC.\n[treeopen] SystemC.pixel.\n"
       "[sst_width] 240\n[signals_width] 260\n[sst_expanded] 1\n[sst_vpaned_height] 200\n";
  const std::string p = "SystemC.pixel.";
  s += group("Laser and TDC", "@28\n" + p + "laser\n" + p + "tdc.start\n" + p + "tdc.stop\n@24\n" +
                                  p + "tdc.code[31:0]\n");
  std::string photons = "@28\n", spads = "@28\n";
  for (int i = 0; i < g.spads; ++i) {
    photons += fmt::format("{}photons.photon_{}\n", p, i);
    spads += fmt::format("{}spads.spad_{}\n", p, i);
  }
  s += group("Photons (avalanche-capable, per SPAD)", photons);
  s += group("SPAD outputs (high while dead)", spads);
  s += group("OR-tree output", "@28\n" + p + "or_tree.out\n");
  if (g.coincidence)
    s += group("Coincidence", "@24\n" + p + "coincidence.count[31:0]\n@28\n" + p +
                                  "coincidence.trigger\n");
  return s + "[pattern_trace] 1\n[pattern_trace] 0\n";
}

}  // namespace dtof::tb

// The scoreboard testbench: the shot-level and the pin-level pixel side by
// side in one simulation. One sequencer drives both (the shot level through
// its `out` port, the pin level through its laser line and shot_if), so both
// draw the same random streams; each level has its own recorder, and the
// Scoreboard compares what the two recorders report for every shot.
#pragma once

#include <cstdint>
#include <deque>
#include <memory>
#include <string>
#include <systemc>
#include <utility>

#include "pixel.hpp"

namespace dtof::tb {

// One compared shot: `mismatch` names the first field that differs (empty: none).
struct ShotVerdict {
  std::uint64_t shot = 0;
  bool code = false;  // the shot level stopped its TDC in range
  std::string mismatch;
};

// Compares every shot's TDC result (kind, code, trigger and measured time, to
// the last bit) and the counts both levels report identically by design:
// photons, detections per SPAD, the OR-tree's inputs, pulses, merged and
// suppressed inputs, and the triggers. (The SPADs' events examined are work,
// not results: they differ by design and are not compared.)
class Scoreboard : public sc_core::sc_module {
 public:
  sc_core::sc_export<pixel::sink_if<pixel::ShotDone>> shot_level{"shot_level"},
      pin_level{"pin_level"};
  pixel::observer_port<ShotVerdict> verdicts{"verdicts"};  // one per compared shot
  explicit Scoreboard(sc_core::sc_module_name name);

  std::uint64_t compared() const { return compared_; }
  // "shot 17: tdc.code 45 at shot level, 46 at pin level"; empty if none.
  const std::string& first_mismatch() const { return first_mismatch_; }

 private:
  struct Side : pixel::sink_if<pixel::ShotDone> {
    Scoreboard* board = nullptr;
    std::deque<std::pair<std::uint64_t, pixel::ShotCounts>>
        pending;  // copies: the recorder reuses its counts
    void put(const pixel::ShotDone& in) override;
  };
  void compare();
  Side shot_, pin_;
  std::uint64_t compared_ = 0;
  std::string first_mismatch_;
};

// The field where two shots' results first differ, with both values; empty if equal.
std::string shot_difference(const pixel::ShotCounts& shot_level,
                            const pixel::ShotCounts& pin_level);

// Elaborates the scoreboard testbench: the stimulus (sequencer) and the
// shot-level pixel from `shot_level`, the pin-level pixel from `pin_level`
// (the same configuration, unless a test wants a difference to be caught).
// Run it with sc_start.
struct ScoreboardBench {
  ScoreboardBench(PixelConfigs shot_level, PixelConfigs pin_level);
  PixelConfigs shot_config, pin_config;  // the blocks keep references into them
  pixel::Sequencer sequencer;
  pixel::ShotRecorder shot_recorder, pin_recorder;
  ShotLevelPixel shot_pixel;
  PinLevelPixel pin_pixel;
  Scoreboard scoreboard;
};

}  // namespace dtof::tb

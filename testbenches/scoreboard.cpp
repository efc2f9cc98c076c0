#include "scoreboard.hpp"

#include <fmt/format.h>

namespace dtof::tb {

using namespace dtof::pixel;

namespace {

const char* kind_name(TdcSample::Kind k) {
  static const char* names[] = {"no_stop", "code", "overflow", "underflow"};
  return names[static_cast<int>(k)];
}

}  // namespace

std::string shot_difference(const ShotCounts& a, const ShotCounts& b) {
  const auto differs = [](const std::string& field, auto x, auto y) {
    return fmt::format("{} {} at shot level, {} at pin level", field, x, y);
  };
  if (a.tdc.kind != b.tdc.kind)
    return differs("tdc.kind", kind_name(a.tdc.kind), kind_name(b.tdc.kind));
  if (a.tdc.code != b.tdc.code) return differs("tdc.code", a.tdc.code, b.tdc.code);
  if (a.tdc.kind != TdcSample::Kind::no_stop) {
    if (a.tdc.trigger_s != b.tdc.trigger_s)
      return differs("tdc.trigger_s", fmt::format("{:.17g}", a.tdc.trigger_s),
                     fmt::format("{:.17g}", b.tdc.trigger_s));
    if (a.tdc.measured_s != b.tdc.measured_s)
      return differs("tdc.measured_s", fmt::format("{:.17g}", a.tdc.measured_s),
                     fmt::format("{:.17g}", b.tdc.measured_s));
  }
  if (a.photons != b.photons) return differs("photons", a.photons, b.photons);
  if (a.detections.size() != b.detections.size())
    return differs("spads", a.detections.size(), b.detections.size());
  for (std::size_t i = 0; i < a.detections.size(); ++i)
    if (a.detections[i] != b.detections[i])
      return differs(fmt::format("detections[{}]", i), a.detections[i], b.detections[i]);
  const OrTreeCounts &x = a.or_tree, &y = b.or_tree;
  if (x.inputs != y.inputs) return differs("or_tree.inputs", x.inputs, y.inputs);
  if (x.pulses != y.pulses) return differs("or_tree.pulses", x.pulses, y.pulses);
  if (x.merged != y.merged) return differs("or_tree.merged", x.merged, y.merged);
  if (x.suppressed != y.suppressed)
    return differs("or_tree.suppressed", x.suppressed, y.suppressed);
  if (a.triggers != b.triggers) return differs("triggers", a.triggers, b.triggers);
  return {};
}

Scoreboard::Scoreboard(sc_core::sc_module_name name) : sc_module(name) {
  shot_.board = pin_.board = this;
  shot_level(shot_);
  pin_level(pin_);
}

void Scoreboard::Side::put(const ShotDone& in) {
  pending.emplace_back(in.shot->index, *in.counts);
  board->compare();
}

// Both recorders end a shot when the sequencer does, in either order.
void Scoreboard::compare() {
  while (!shot_.pending.empty() && !pin_.pending.empty()) {
    const auto& [shot, a] = shot_.pending.front();
    const auto& [pin_shot, b] = pin_.pending.front();
    ShotVerdict v;
    v.shot = shot;
    v.code = a.tdc.kind == TdcSample::Kind::code;
    v.mismatch = shot == pin_shot
                     ? shot_difference(a, b)
                     : fmt::format("shot number {} at shot level, {} at pin level", shot, pin_shot);
    if (!v.mismatch.empty() && first_mismatch_.empty())
      first_mismatch_ = fmt::format("shot {}: {}", shot, v.mismatch);
    ++compared_;
    shot_.pending.pop_front();
    pin_.pending.pop_front();
    put_all(verdicts, v);
  }
}

ScoreboardBench::ScoreboardBench(PixelConfigs shot_level, PixelConfigs pin_level)
    : shot_config(std::move(shot_level)), pin_config(std::move(pin_level)),
      sequencer("sequencer", shot_config.sequencer),
      shot_recorder("shot_recorder", shot_config.spads),
      pin_recorder("pin_recorder", pin_config.spads),
      shot_pixel("shot_pixel", shot_config, sequencer, shot_recorder),
      pin_pixel("pin_pixel", pin_config, sequencer, pin_recorder), scoreboard("scoreboard") {
  sequencer.done(shot_recorder);
  sequencer.done(pin_recorder);
  shot_recorder.out(scoreboard.shot_level);
  pin_recorder.out(scoreboard.pin_level);
}

}  // namespace dtof::tb

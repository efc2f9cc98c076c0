#include "array.hpp"

#include <chrono>
#include <stdexcept>
#include <systemc>

#include "pixel.hpp"

namespace dtof::tb {

using namespace dtof::pixel;

namespace {

// The readout of the pixel being run; retargeted with it.
class PixelFeed : public sink_if<MeasurementDone> {
 public:
  void put(const MeasurementDone& m) override {
    readout->add(m, (m.index + 1) * m.shots, 0.0);
    if (also) also(m);
  }
  ReadoutRunner* readout = nullptr;
  std::function<void(const MeasurementDone&)> also;
};

}  // namespace

struct ArrayTestbench::Bench {
  Bench(const scene::Scene& s, const RunOptions& o)
      : array(s), opt(o), first(scene::pixel_scene(s, 0, 0)),
        cfg(first, scene::power_budget(first)), sequencer("sequencer", sequencer_config(cfg)),
        recorder("recorder", cfg.spads),
        histogrammer("histogrammer", {cfg.spads, cfg.tdc.codes(), s.acquisition.shots,
                                      make_readout(first, opt).needs_times(), cfg.tdc.lsb_s,
                                      cfg.histogram_shift_s()}),
        pixel("pixel", cfg, sequencer, recorder) {
    sequencer.done(recorder);
    recorder.out(histogrammer);
    histogrammer.measurements(feed);
    // The sequencer's first activation (t = 0) finds it unarmed and waits for restart().
    sc_core::sc_start(sc_core::SC_ZERO_TIME);
  }

  SequencerConfig sequencer_config(const PixelConfigs& c) {
    SequencerConfig q = c.sequencer;
    q.batch = kDefaultBatch;
    q.should_stop = [this] { return !armed || (opt.stop_flag && *opt.stop_flag); };
    return q;
  }

  const scene::Scene& array;
  RunOptions opt;
  scene::Scene first;
  PixelConfigs cfg;
  bool armed = false;
  Sequencer sequencer;
  ShotRecorder recorder;
  HistogrammerModule histogrammer;
  PixelFeed feed;
  ShotLevelPixel pixel;
};

ArrayTestbench::ArrayTestbench(const scene::Scene& s, const RunOptions& o) {
  if (o.level != Level::shot)
    throw scene::SceneError(s.source, 0, "--level",
                            "an array runs at shot level only; trace one of its pixels at pin "
                            "level with --pixel R,C --level pin");
  bench_ = std::make_unique<Bench>(s, o);
}

ArrayTestbench::~ArrayTestbench() = default;

PixelResult ArrayTestbench::run(std::uint64_t index) {
  Bench& b = *bench_;
  const auto start = std::chrono::steady_clock::now();
  const auto columns = static_cast<std::uint64_t>(b.array.array.columns);
  const scene::Scene s = scene::pixel_scene(b.array, static_cast<int>(index / columns),
                                            static_cast<int>(index % columns));
  RunOptions opt;
  opt.print_warnings = b.opt.print_warnings;
  RunResult r = begin_run(s, opt);
  const PixelConfigs cfg(s, r.budget);
  ReadoutRunner readout = make_readout(s, opt);
  b.pixel.configure(cfg);
  b.histogrammer.reset();
  b.feed.readout = &readout;
  b.feed.also = on_measurement;
  b.armed = true;
  b.sequencer.restart(cfg.sequencer.run_key);
  sc_core::sc_start();
  b.armed = false;

  const std::uint64_t planned = s.acquisition.shots * s.acquisition.measurements;
  r.shots_run = b.sequencer.shots_done();
  r.shots_planned = planned;
  r.interrupted = r.shots_run < planned;
  r.spad_events_examined = b.pixel.events_examined();
  finish_run(s, b.histogrammer.stats(), b.histogrammer.total(), readout, r);
  b.feed.readout = nullptr;
  r.runtime_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return {s.array_pixel, std::move(r)};
}

std::vector<PixelResult> run_pixels(ArrayTestbench& bench, std::uint64_t first, std::uint64_t end) {
  std::vector<PixelResult> out;
  for (std::uint64_t i = first; i < end; ++i) {
    out.push_back(bench.run(i));
    if (out.back().run.interrupted) break;
  }
  return out;
}

}  // namespace dtof::tb

#include "pixel.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "physics/constants.hpp"
#include "pixel/timegrid.hpp"

namespace dtof::tb {

using namespace dtof::pixel;

PixelConfigs::PixelConfigs(const scene::Scene& s, const phys::Budget& b)
    : envelope(s.emitter.pulse), tdc{s.tdc.lsb_s,
                                     s.tdc.bits,
                                     s.tdc.jitter_fwhm_s / phys::kFwhmPerSigma,
                                     {},
                                     s.tdc.quantization,
                                     s.array_pixel.tdc_skew_s} {
  spads = s.pixel.spads;
  window_s = tdc.range_s();
  tdc.mode = s.tdc.mode;
  if (tdc.mode == TdcMode::multi)
    tdc.max_events =
        s.tdc.max_events ? s.tdc.max_events : std::numeric_limits<std::uint64_t>::max();
  tdc.dead_time_s = s.tdc.dead_time_s;
  if (!s.tdc.gate_s.empty()) tdc.gate_start_s = s.tdc.gate_s[0], tdc.gate_stop_s = s.tdc.gate_s[1];
  if (!s.tdc.dnl_lsb.empty()) tdc.edges_lsb = edges_from_dnl(s.tdc.dnl_lsb);
  else if (!s.tdc.inl_lsb.empty()) tdc.edges_lsb = edges_from_inl(s.tdc.inl_lsb);
  else if (s.tdc.dnl_even_odd != 0)
    tdc.edges_lsb = edges_from_even_odd(tdc.codes(), s.tdc.dnl_even_odd);

  source.background_rate_hz = b.background_detection_rate_hz / spads;
  source.echo.detections_per_pulse = b.signal_detections_per_pulse / spads;
  source.echo.delay_s = b.tof_s;
  source.echo.per_bin_s = s.emitter.sampling_bin_s;
  const double echo_in_window = envelope.cdf(window_s - b.tof_s) - envelope.cdf(-b.tof_s);
  mean_impinging =
      b.background_photon_rate_hz * window_s + b.signal_photons_per_pulse * echo_in_window;

  spad.dead_time_s = s.pixel.dead_time_s;
  spad.quenching = s.pixel.quenching;
  spad.dcr_hz = s.pixel.dcr_hz;
  spad.stationary_rate_hz = b.spad_event_rate_hz();
  spad.start_state = s.pixel.start_state;

  or_tree.pulse_width_s = s.or_tree.pulse_width_s;
  or_tree.min_pulse_s = s.or_tree.min_pulse_s;
  or_tree.min_gap_s = s.or_tree.min_gap_s;
  or_tree.skew_s = s.or_tree.skew_s;

  coincidence.photons = s.coincidence.photons;
  coincidence.window_s = s.coincidence.window_s;
  coincidence.timestamp = s.coincidence.timestamp;

  sequencer.repetition_period_s = s.emitter.repetition_period_s;
  sequencer.laser_width_s = std::max(1e-12, phys::kFwhmPerSigma * envelope.sigma_s());
  sequencer.shots_per_measurement = s.acquisition.shots;
  sequencer.measurements = s.acquisition.measurements;
  sequencer.spads = spads;
  sequencer.run_key.seed = s.acquisition.seed;
  sequencer.run_key.pixel = s.array_pixel.index;  // an array's pixel: its own streams
}

std::pair<double, std::string> PixelConfigs::settling() const {
  double skew = 0;
  for (double x : or_tree.skew_s) skew = std::max(skew, x);
  const std::pair<double, std::string> causes[] = {
      {skew + or_tree.pulse_width_s + or_tree.latency_s(),
       "the OR-tree: or_tree.pulse_width, or_tree.skew and its latency"},
      {spad.dead_time_s, "pixel.dead_time"},
      {sequencer.laser_width_s, "the laser pulse, emitter.pulse: 2.355 x its standard deviation"}};
  return *std::max_element(std::begin(causes), std::end(causes),
                           [](const auto& a, const auto& b) { return a.first < b.first; });
}

// An active SPAD with a dead time looks at its detections only, a paralysed
// passive one stops at once, otherwise every event is a step (merged on the
// 1 fs grid); docs/stress.md.
double spad_work_per_shot(const PixelConfigs& c) {
  const double w = c.window_s, lambda = c.spad.stationary_rate_hz, tau = c.spad.dead_time_s;
  double work = std::min(c.raw_events_per_spad(), w / kGridS);
  const bool paralysed = lambda * tau > std::log(1e30) + std::log1p(lambda * w) + 1;
  if (c.spad.quenching == Quenching::active && tau > 0) work = std::min(work, w / tau + 1);
  else if (c.spad.quenching == Quenching::passive && paralysed) work = std::min(work, 2.0);
  return work;
}

namespace {

// Time slices of a shot at shot level, so that a slice holds about this many
// detections per SPAD at most (exactly at most one more for an active SPAD with
// a dead time: a slice of length L holds <= L / tau + 1).
constexpr double kDetectionsPerSlice = 65536;
std::uint64_t shot_slices(const PixelConfigs& c) {
  return static_cast<std::uint64_t>(
      std::max(1.0, std::ceil(spad_work_per_shot(c) / kDetectionsPerSlice)));
}

}  // namespace

ShotLevelPixel::ShotLevelPixel(sc_core::sc_module_name name, const PixelConfigs& c, Sequencer& seq,
                               ShotRecorder& rec)
    : sc_module(name), source("photon_source", c.envelope, c.source, c.spads, c.mean_impinging,
                              c.window_s, shot_slices(c)),
      spad("spad", static_cast<std::size_t>(c.spads),
           [&](const char* n, std::size_t) { return new SpadModule(n, c.spad, c.window_s); }),
      or_tree("or_tree", c.or_tree, c.spads), tdc("tdc", c.tdc) {
  seq.out(source);
  source.counted(rec);
  for (int i = 0; i < c.spads; ++i) {
    source.out[i](spad[i]);
    spad[i].out(or_tree);
    spad[i].counted(rec);
  }
  or_tree.counted(rec);
  if (c.has_coincidence()) {
    coincidence = std::make_unique<CoincidenceModule>("coincidence", c.coincidence);
    coincidence->keep_counts(false);  // attach_tracer turns them on
    or_tree.out(*coincidence);
    coincidence->out(tdc);
    coincidence->counted(rec);
  } else {
    or_tree.out(tdc);
    tdc.counted(rec);
  }
  tdc.out(rec);
}

void ShotLevelPixel::attach_tracer(const WaveConfig& w, ShotRecorder& rec) {
  tracer = std::make_unique<Tracer>("tracer", w);
  rec.out(*tracer);
  for (int i = 0; i < w.spads; ++i) spad[i].out(*tracer);
  or_tree.out(*tracer);
  if (coincidence) {
    coincidence->keep_counts(true);
    coincidence->out(*tracer);
  }
}

void ShotLevelPixel::configure(const PixelConfigs& c) {
  source.configure(c.source, c.mean_impinging, shot_slices(c));
  for (auto& m : spad) m.configure(c.spad);
  tdc.configure(c.tdc);  // its skew
}

std::uint64_t ShotLevelPixel::events_examined() const {
  std::uint64_t n = 0;
  for (const auto& m : spad) n += m.events_examined();
  return n;
}

PinLevelPixel::PinLevelPixel(sc_core::sc_module_name name, const PixelConfigs& c, Sequencer& seq,
                             ShotRecorder& rec)
    : sc_module(name), photon_line("photon_line", static_cast<std::size_t>(c.spads)),
      spad_out("spad_out", static_cast<std::size_t>(c.spads)),
      source("photon_source", c.envelope, c.source, c.spads, c.mean_impinging, c.window_s),
      spad("spad", static_cast<std::size_t>(c.spads),
           [&](const char* n, std::size_t i) {
             return new PinSpad(n, static_cast<int>(i), c.spad, c.window_s);
           }),
      or_tree("or_tree", c.or_tree, c.spads), tdc("tdc", c.tdc) {
  source.laser(seq.laser);
  source.shot(seq);
  source.counted(rec);
  for (std::size_t i = 0; i < spad.size(); ++i) {
    source.photon[i](photon_line[i]);
    spad[i].laser(seq.laser);
    spad[i].shot(seq);
    spad[i].photon(photon_line[i]);
    spad[i].out(spad_out[i]);
    spad[i].counted(rec);
    or_tree.in[i](spad_out[i]);
  }
  or_tree.laser(seq.laser);
  or_tree.out(or_out);
  or_tree.counted(rec);
  tdc.laser(seq.laser);
  tdc.shot(seq);
  tdc.code(code);
  tdc.out(rec);
  if (c.has_coincidence()) {
    coincidence_lines = std::make_unique<CoincidenceLines>();
    coincidence = std::make_unique<PinCoincidence>("coincidence", c.coincidence);
    coincidence->laser(seq.laser);
    coincidence->counted(rec);
    coincidence->in(or_out);
    coincidence->trigger(coincidence_lines->trigger);
    coincidence->stamp(coincidence_lines->stamp);
    coincidence->count(coincidence_lines->count);
    tdc.stop(coincidence_lines->trigger);
    tdc.stamp(coincidence_lines->stamp);
  } else {
    tdc.stop(or_out);
    tdc.counted(rec);
  }
}

void PinLevelPixel::attach_tracer(const WaveConfig& w, Sequencer& seq, ShotRecorder& rec) {
  const WaveLayout l(w.spads, w.coincidence);
  PinProbes p;
  p.laser = &seq.laser;
  p.lines.assign(l.signals().size(), nullptr);
  for (std::size_t i = 0; i < spad.size(); ++i) {
    p.photon.push_back(&photon_line[i]);
    p.lines[static_cast<std::size_t>(l.spad(static_cast<int>(i)))] = &spad_out[i];
  }
  p.lines[WaveLayout::or_out] = &or_out;
  if (coincidence_lines) {
    p.lines[WaveLayout::trigger] = &coincidence_lines->trigger;
    p.lines[WaveLayout::count] = &coincidence_lines->count;
  }
  tracer = std::make_unique<PinTracer>("tracer", w, p);
  tracer->shot(seq);
  rec.out(*tracer);
}

std::uint64_t PinLevelPixel::events_examined() const {
  std::uint64_t n = 0;
  for (const auto& m : spad) n += m.events_examined();
  return n;
}

}  // namespace dtof::tb

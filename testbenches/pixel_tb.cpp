#include "pixel_tb.hpp"

#include <chrono>
#include <cmath>
#include <filesystem>
#include <memory>
#include <systemc>

#include "physics/constants.hpp"
#include "physics/envelope.hpp"
#include "pixel/modules.hpp"
#include "pixel/trace.hpp"

namespace dtof::tb {

using namespace dtof::pixel;

namespace {

// SystemC time is 64 bits of the 1 fs resolution.
constexpr double kMaxSimulatedSeconds = 18000.0;

Estimate rate_of(const CountStat& per_shot, double window_s) {
  return {per_shot.mean() / window_s, per_shot.stderr_mean() / window_s};
}

}  // namespace

RunResult run_pixel(const scene::Scene& s, const RunOptions& opt) {
  const auto wall_start = std::chrono::steady_clock::now();
  RunResult r;
  r.budget = phys::compute_budget(s);
  const phys::Budget& b = r.budget;
  const int spads = s.pixel.spads;
  const TdcConfig tdc_cfg{s.tdc.lsb_s, s.tdc.bits, s.tdc.jitter_fwhm_s / phys::kFwhmPerSigma};
  r.window_s = tdc_cfg.range_s();
  r.shots = s.acquisition.shots * s.acquisition.measurements;
  if (static_cast<double>(r.shots) * s.emitter.repetition_period_s > kMaxSimulatedSeconds)
    throw scene::SceneError(s.source, 0, "acquisition.shots",
                            "shots x measurements x emitter.repetition_period exceeds the "
                            "simulated-time range of SystemC at 1 fs (18000 s)");

  const phys::Envelope envelope(s.emitter.pulse);
  PhotonSourceConfig per_spad;
  per_spad.background_rate_hz = b.background_detection_rate_hz / spads;
  per_spad.echo.detections_per_pulse = b.signal_detections_per_pulse / spads;
  per_spad.echo.delay_s = b.tof_s;
  const double echo_in_window = envelope.cdf(r.window_s - b.tof_s) - envelope.cdf(-b.tof_s);
  const double mean_impinging =
      b.background_photon_rate_hz * r.window_s + b.signal_photons_per_pulse * echo_in_window;
  SpadConfig spad_cfg;
  spad_cfg.dead_time_s = s.pixel.dead_time_s;
  spad_cfg.quenching = s.pixel.quenching;
  spad_cfg.dcr_hz = s.pixel.dcr_hz;
  spad_cfg.stationary_rate_hz = b.spad_event_rate_hz();

  SequencerConfig seq_cfg;
  seq_cfg.repetition_period_s = s.emitter.repetition_period_s;
  seq_cfg.shots_per_measurement = s.acquisition.shots;
  seq_cfg.measurements = s.acquisition.measurements;
  seq_cfg.run_key.seed = s.acquisition.seed;

  Sequencer sequencer("sequencer", seq_cfg);
  PhotonSourceModule source("photon_source", envelope, per_spad, spads, mean_impinging);
  sc_core::sc_vector<SpadModule> spad("spad", static_cast<std::size_t>(spads),
                                      [&](const char* name, std::size_t) {
                                        return new SpadModule(name, spad_cfg, r.window_s);
                                      });
  CombinerModule combiner("combiner", spads);
  TdcModule tdc("tdc", tdc_cfg);
  HistogrammerModule histogrammer("histogrammer", tdc_cfg.codes());

  sequencer.out(source);
  for (int i = 0; i < spads; ++i) {
    source.out[i](spad[i]);
    spad[i].out(combiner);
  }
  combiner.out(tdc);
  tdc.out(histogrammer);

  std::unique_ptr<Tracer> tracer;
  const std::string vcd_tmp = opt.vcd_path + ".partial";
  if (!opt.vcd_path.empty()) {
    TracerConfig tc;
    tc.vcd_path = vcd_tmp;  // SystemC appends ".vcd"
    tc.shots = opt.vcd_shots;
    tc.spads = spads;
    tc.laser_width_s = std::max(1e-12, phys::kFwhmPerSigma * envelope.sigma_s());
    tc.spad_pulse_s = std::max(1e-12, s.pixel.dead_time_s);
    tc.tdc_pulse_s = s.tdc.lsb_s;
    tracer = std::make_unique<Tracer>("tracer", tc, r.window_s);
    sequencer.out(*tracer);
    for (int i = 0; i < spads; ++i) {
      source.out[i](*tracer);
      spad[i].out(*tracer);
    }
    combiner.out(*tracer);
    tdc.out(*tracer);
  }

  sc_core::sc_start();
  tracer.reset();  // closes the VCD
  if (!opt.vcd_path.empty()) std::filesystem::rename(vcd_tmp + ".vcd", opt.vcd_path);

  r.detected_fraction = {tdc.stopped.mean(), tdc.stopped.stderr_mean()};
  r.photon_rate_hz = rate_of(source.photons, r.window_s);
  double det_mean = 0, det_var = 0;  // SPADs are independent: variances add
  std::uint64_t detections = 0;
  for (const auto& m : spad) {
    det_mean += m.detections.mean();
    det_var += m.detections.stderr_mean() * m.detections.stderr_mean();
    detections += static_cast<std::uint64_t>(m.detections.sum);
  }
  r.spad_detection_rate_hz = {det_mean / r.window_s, std::sqrt(det_var) / r.window_s};
  r.trigger_rate_hz = rate_of(combiner.triggers, r.window_s);
  r.tdc_overflows = tdc.overflows;
  r.tdc_underflows = tdc.underflows;
  r.histogram = histogrammer.total();
  for (auto c : r.histogram) r.tdc_codes += c;
  const auto stops = static_cast<std::uint64_t>(tdc.stopped.sum);
  r.no_stop = r.shots - stops;
  r.events = detections + static_cast<std::uint64_t>(combiner.triggers.sum) + stops;
  r.runtime_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start).count();
  return r;
}

}  // namespace dtof::tb

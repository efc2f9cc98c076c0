#include "pixel/trace.hpp"

#include <fmt/format.h>

namespace dtof::pixel {

Tracer::Tracer(sc_core::sc_module_name name, TracerConfig config, double window_s)
    : sc_module(name), cfg_(std::move(config)), window_s_(window_s),
      photon_("photon", static_cast<std::size_t>(cfg_.spads)),
      spad_("spad", static_cast<std::size_t>(cfg_.spads)) {
  SC_HAS_PROCESS(Tracer);
  SC_METHOD(replay);
  sensitive << wake_;
  dont_initialize();
  file_ = sc_core::sc_create_vcd_trace_file(cfg_.vcd_path.c_str());
  file_->set_time_unit(1, sc_core::SC_FS);  // the kernel resolution: edges stay exact
  sc_core::sc_trace(file_, laser_, "pixel.laser");
  sc_core::sc_trace(file_, tdc_start_, "pixel.tdc.start");
  sc_core::sc_trace(file_, tdc_stop_, "pixel.tdc.stop");
  sc_core::sc_trace(file_, tdc_code_, "pixel.tdc.code");
  sc_core::sc_trace(file_, or_out_, "pixel.or_tree.out");
  if (cfg_.coincidence) {
    sc_core::sc_trace(file_, count_, "pixel.coincidence.count");
    sc_core::sc_trace(file_, trigger_, "pixel.coincidence.trigger");
  }
  for (int i = 0; i < cfg_.spads; ++i) {
    sc_core::sc_trace(file_, photon_[i], fmt::format("pixel.photons.photon_{}", i));
    sc_core::sc_trace(file_, spad_[i], fmt::format("pixel.spads.spad_{}", i));
  }
}

Tracer::~Tracer() {
  if (file_) sc_core::sc_close_vcd_trace_file(file_);
}

void Tracer::schedule(double t_in_shot, int signal, int value) {
  const sc_core::sc_time at = shot_start_ + sc_core::sc_time(t_in_shot, sc_core::SC_SEC);
  queue_.push(Change{at, order_++, signal, value});
  wake_.notify(at - sc_core::sc_time_stamp());  // an earlier pending wake-up wins
}

void Tracer::pulse(double t, double width, int signal) {
  schedule(t, signal, 1);
  schedule(t + width, signal, 0);
}

void Tracer::put(const ShotInfo& shot) {
  if (!traced(&shot)) return;
  shot_start_ = sc_core::sc_time_stamp();
  pulse(0.0, cfg_.laser_width_s, kLaser);
  pulse(0.0, cfg_.tdc_pulse_s, kTdcStart);
}

void Tracer::put(const SpadPhotons& in) {
  if (!traced(in.shot)) return;
  // Photons are drawn as 1 ps strobes; every photon of the window is shown,
  // including those the SPAD never looked at (the stream is random access).
  for (double t : in.photons->all_before(window_s_)) pulse(t, 1e-12, kFirstPhoton + in.spad);
}

void Tracer::put(const SpadPulses& in) {
  if (!traced(in.shot)) return;
  const int sig = kFirstPhoton + cfg_.spads + in.spad;
  for (double t : *in.times) pulse(t, cfg_.spad_pulse_s, sig);
}

void Tracer::put(const OrOutput& in) {
  if (!traced(in.shot)) return;
  for (const Edge& e : *in.edges) schedule(e.t, kOrOut, e.rising);
}

void Tracer::put(const CoincidenceOutput& in) {
  if (!traced(in.shot)) return;
  schedule(0.0, kCount, 0);
  for (const auto& [t, n] : *in.counts) schedule(t, kCount, n);
  for (const Trigger& tr : *in.triggers) pulse(tr.at, 1e-12, kTrigger);
}

void Tracer::put(const TdcOutput& in) {
  if (!traced(in.shot) || in.sample.kind == TdcSample::Kind::no_stop) return;
  const double t = in.sample.trigger_s;
  pulse(t, cfg_.tdc_pulse_s, kTdcStop);
  if (in.sample.kind == TdcSample::Kind::code) schedule(t, kTdcCode, static_cast<int>(in.sample.code));
}

void Tracer::write(int signal, int value) {
  switch (signal) {
    case kLaser: laser_.write(value); break;
    case kTdcStart: tdc_start_.write(value); break;
    case kTdcStop: tdc_stop_.write(value); break;
    case kOrOut: or_out_.write(value); break;
    case kTrigger: trigger_.write(value); break;
    case kTdcCode: tdc_code_.write(value); break;
    case kCount: count_.write(value); break;
    default: {
      const int i = signal - kFirstPhoton;
      (i < cfg_.spads ? photon_[i] : spad_[i - cfg_.spads]).write(value);
    }
  }
}

void Tracer::replay() {
  const sc_core::sc_time now = sc_core::sc_time_stamp();
  while (!queue_.empty() && queue_.top().at <= now) {
    write(queue_.top().signal, queue_.top().value);
    queue_.pop();
  }
  if (!queue_.empty()) wake_.notify(queue_.top().at - now);
}

}  // namespace dtof::pixel

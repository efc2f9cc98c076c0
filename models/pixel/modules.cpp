#include "pixel/modules.hpp"

#include <algorithm>

namespace dtof::pixel {

Sequencer::Sequencer(sc_core::sc_module_name name, SequencerConfig config)
    : sc_module(name), cfg_(config) {
  SC_HAS_PROCESS(Sequencer);
  SC_METHOD(fire);  // first activation at t = 0, then one timed wake-up per shot
}

void Sequencer::fire() {
  const std::uint64_t total = cfg_.shots_per_measurement * cfg_.measurements;
  if (next_ >= total) return;
  shot_.index = next_;
  shot_.measurement = next_ / cfg_.shots_per_measurement;
  shot_.key = cfg_.run_key;
  shot_.key.shot = next_;
  ++next_;
  put_all(out, shot_);
  if (next_ < total) next_trigger(sc_core::sc_time(cfg_.repetition_period_s, sc_core::SC_SEC));
}

PhotonSourceModule::PhotonSourceModule(sc_core::sc_module_name name,
                                       const phys::Envelope& envelope,
                                       PhotonSourceConfig per_spad, int spads,
                                       double mean_impinging_per_shot)
    : sc_module(name), out("out", static_cast<std::size_t>(spads)),
      streams_(static_cast<std::size_t>(spads), PhotonStream(envelope, per_spad)),
      mean_impinging_(mean_impinging_per_shot) {}

void PhotonSourceModule::put(const ShotInfo& shot) {
  rng::StreamKey k = shot.key;
  k.purpose = rng::Purpose::photon_count;
  photons.add(static_cast<double>(rng::Rng(k.hash()).poisson(mean_impinging_)));
  for (int i = 0; i < static_cast<int>(streams_.size()); ++i) {
    k = shot.key;
    k.spad = static_cast<std::uint64_t>(i);
    streams_[i].reset(k);
    put_all(out[i], SpadPhotons{&shot, i, &streams_[i]});
  }
}

SpadModule::SpadModule(sc_core::sc_module_name name, SpadConfig config, double window_s)
    : sc_module(name), kernel_(config), window_s_(window_s) {}

void SpadModule::put(const SpadPhotons& in) {
  rng::StreamKey k = in.shot->key;
  k.spad = static_cast<std::uint64_t>(in.spad);
  kernel_.start_window(k);
  times_.clear();
  kernel_.run_window(*in.photons, window_s_, times_);
  detections.add(static_cast<double>(times_.size()));
  put_all(out, SpadPulses{in.shot, in.spad, &times_});
}

CombinerModule::CombinerModule(sc_core::sc_module_name name, int inputs)
    : sc_module(name), inputs_(inputs) {}

void CombinerModule::put(const SpadPulses& in) {
  if (received_ == 0) merged_.clear();
  const std::size_t mid = merged_.size();
  merged_.insert(merged_.end(), in.times->begin(), in.times->end());
  std::inplace_merge(merged_.begin(), merged_.begin() + static_cast<std::ptrdiff_t>(mid),
                     merged_.end());
  if (++received_ < inputs_) return;
  received_ = 0;
  triggers.add(static_cast<double>(merged_.size()));
  put_all(out, PixelPulses{in.shot, &merged_});
}

TdcModule::TdcModule(sc_core::sc_module_name name, TdcConfig config)
    : sc_module(name), kernel_(config) {}

void TdcModule::put(const PixelPulses& in) {
  const double stop = in.times->empty() ? kNever : in.times->front();
  const TdcSample s = kernel_.convert(stop, in.shot->key);
  stopped.add(s.kind == TdcSample::Kind::no_stop ? 0.0 : 1.0);
  overflows += s.kind == TdcSample::Kind::overflow;
  underflows += s.kind == TdcSample::Kind::underflow;
  put_all(out, TdcOutput{in.shot, s});
}

HistogrammerModule::HistogrammerModule(sc_core::sc_module_name name, std::int64_t codes)
    : sc_module(name), total_(static_cast<std::size_t>(codes), 0) {}

void HistogrammerModule::put(const TdcOutput& in) {
  if (in.sample.kind == TdcSample::Kind::code) ++total_[static_cast<std::size_t>(in.sample.code)];
}

}  // namespace dtof::pixel

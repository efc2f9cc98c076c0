// Shot-level SystemC modules of one pixel. A shot is one transaction: the
// sequencer fires it at the laser repetition time, and each block passes its
// result downstream by an interface method call on a multi-port. Every sink
// bound to a port receives the result, so an observer (the tracer) is just one
// more sink. The behaviour lives in the kernels (spad.hpp, tdc.hpp, ...).
#pragma once

#include <systemc>
#include <vector>

#include "physics/envelope.hpp"
#include "pixel/photon_source.hpp"
#include "pixel/spad.hpp"
#include "pixel/stats.hpp"
#include "pixel/tdc.hpp"

namespace dtof::pixel {

struct ShotInfo {
  std::uint64_t index = 0;        // global shot number in the run
  std::uint64_t measurement = 0;  // which histogram it belongs to
  rng::StreamKey key;             // seed, pixel and shot filled in
};

struct SpadPhotons {
  const ShotInfo* shot;
  int spad;
  PhotonStream* photons;
};

struct SpadPulses {
  const ShotInfo* shot;
  int spad;
  const std::vector<double>* times;  // detections in the window, ascending
};

struct PixelPulses {
  const ShotInfo* shot;
  const std::vector<double>* times;  // pulses presented to the TDC, ascending
};

struct TdcOutput {
  const ShotInfo* shot;
  TdcSample sample;
};

template <class T>
struct sink_if : virtual sc_core::sc_interface {
  virtual void put(const T& transaction) = 0;
};

template <class T>
using out_port = sc_core::sc_port<sink_if<T>, 0, sc_core::SC_ONE_OR_MORE_BOUND>;

template <class T>
void put_all(out_port<T>& port, const T& transaction) {
  for (int i = 0; i < port.size(); ++i) port[i]->put(transaction);
}

struct SequencerConfig {
  double repetition_period_s = 10e-6;
  std::uint64_t shots_per_measurement = 1, measurements = 1;
  rng::StreamKey run_key;  // seed and pixel
};

class Sequencer : public sc_core::sc_module {
 public:
  out_port<ShotInfo> out{"out"};
  Sequencer(sc_core::sc_module_name name, SequencerConfig config);

 private:
  void fire();
  SequencerConfig cfg_;
  std::uint64_t next_ = 0;
  ShotInfo shot_;
};

class PhotonSourceModule : public sc_core::sc_module, public sink_if<ShotInfo> {
 public:
  sc_core::sc_vector<out_port<SpadPhotons>> out;  // one per SPAD
  // One stream per SPAD; mean_impinging_per_shot counts every photon on the
  // pixel in the window (detectable or not) for the photon-rate statistic.
  PhotonSourceModule(sc_core::sc_module_name name, const phys::Envelope& envelope,
                     PhotonSourceConfig per_spad, int spads, double mean_impinging_per_shot);
  void put(const ShotInfo& shot) override;
  CountStat photons;  // impinging on the pixel per shot

 private:
  std::vector<PhotonStream> streams_;
  double mean_impinging_;
};

class SpadModule : public sc_core::sc_module, public sink_if<SpadPhotons> {
 public:
  out_port<SpadPulses> out{"out"};
  SpadModule(sc_core::sc_module_name name, SpadConfig config, double window_s);
  void put(const SpadPhotons& in) override;
  CountStat detections;

 private:
  SpadKernel kernel_;
  double window_s_;
  std::vector<double> times_;
};

// First-pulse combiner: the OR of the SPAD outputs as a list of edges. Stands in
// for the OR-tree until the bandwidth-limited one lands.
class CombinerModule : public sc_core::sc_module, public sink_if<SpadPulses> {
 public:
  out_port<PixelPulses> out{"out"};
  CombinerModule(sc_core::sc_module_name name, int inputs);
  void put(const SpadPulses& in) override;
  CountStat triggers;

 private:
  int inputs_, received_ = 0;
  std::vector<double> merged_;
};

class TdcModule : public sc_core::sc_module, public sink_if<PixelPulses> {
 public:
  out_port<TdcOutput> out{"out"};
  TdcModule(sc_core::sc_module_name name, TdcConfig config);
  void put(const PixelPulses& in) override;
  const TdcKernel& kernel() const { return kernel_; }
  CountStat stopped;  // 1 if the shot had a trigger in the window
  std::uint64_t overflows = 0, underflows = 0;

 private:
  TdcKernel kernel_;
};

class HistogrammerModule : public sc_core::sc_module, public sink_if<TdcOutput> {
 public:
  HistogrammerModule(sc_core::sc_module_name name, std::int64_t codes);
  void put(const TdcOutput& in) override;
  const std::vector<std::uint64_t>& total() const { return total_; }

 private:
  std::vector<std::uint64_t> total_;  // summed over all measurements
};

}  // namespace dtof::pixel

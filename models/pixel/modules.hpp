// Shot-level SystemC modules of one pixel. A shot is one transaction: the
// sequencer fires it at the laser repetition time, and each block passes its
// result downstream by an interface method call on a multi-port. Every sink
// bound to a port receives the result, so an observer (the tracer) is just one
// more sink. The behaviour lives in the kernels (spad.hpp, or_tree.hpp, ...),
// which the pin-level modules (pin.hpp) drive edge by edge instead.
#pragma once

#include <csignal>
#include <functional>
#include <systemc>
#include <vector>

#include "physics/envelope.hpp"
#include "pixel/coincidence.hpp"
#include "pixel/or_tree.hpp"
#include "pixel/photon_source.hpp"
#include "pixel/spad.hpp"
#include "pixel/stats.hpp"
#include "pixel/tdc.hpp"
#include "readout/estimators.hpp"

namespace dtof::pixel {

// What each block counted in one shot; filled as the shot runs, committed to
// the histogrammer when the next shot starts (both levels alike).
struct ShotCounts {
  std::uint64_t photons = 0;               // impinging on the pixel
  std::vector<std::uint64_t> detections;   // per SPAD
  OrTreeCounts or_tree;
  std::uint64_t triggers = 0;              // pulses offered to the TDC as stops
  TdcSample tdc;
};

struct ShotInfo {
  std::uint64_t index = 0;        // global shot number in the run
  std::uint64_t measurement = 0;  // which histogram it belongs to
  rng::StreamKey key;             // seed, pixel and shot filled in
  ShotCounts* counts = nullptr;
  // Shot level: the window runs through the chain in consecutive time slices so
  // that no block holds more than one slice's detections; a transaction covers
  // the slice ending at slice_to (the window end for the last one).
  double slice_to = 0;
  bool first_slice = true, last_slice = true;
};

struct SpadPhotons {
  const ShotInfo* shot;
  int spad;
  PhotonStream* photons;
};

struct SpadPulses {
  const ShotInfo* shot;
  int spad;
  const std::vector<double>* times;  // detections in the slice, ascending
};

struct OrOutput {
  const ShotInfo* shot;
  const std::vector<Edge>* edges;  // OR-tree output decided in the slice, in time order
};

struct Trigger {
  double at;     // when the coincidence is recognised (its last edge)
  double stamp;  // the time it stamps (first or last edge)
};

struct CoincidenceOutput {
  const ShotInfo* shot;
  const std::vector<Trigger>* triggers;
  const std::vector<std::pair<double, int>>* counts;  // (time, rolling count) at each change
};

struct TdcOutput {
  const ShotInfo* shot;
  TdcSample sample;
};

struct ShotDone {
  const ShotInfo* shot;
  const ShotCounts* counts;
};

template <class T>
struct sink_if : virtual sc_core::sc_interface {
  virtual void put(const T& transaction) = 0;
};

template <class T, sc_core::sc_port_policy P = sc_core::SC_ONE_OR_MORE_BOUND>
using out_port = sc_core::sc_port<sink_if<T>, 0, P>;

template <class T, sc_core::sc_port_policy P>
void put_all(out_port<T, P>& port, const T& transaction) {
  for (int i = 0; i < port.size(); ++i) port[i]->put(transaction);
}

// Impinging photon count of one shot (exact Poisson total; see photon_source.hpp).
std::uint64_t impinging_photons(const ShotInfo& shot, double mean);

struct SequencerConfig {
  double repetition_period_s = 10e-6;
  double laser_width_s = 250e-12;  // drawn width of the laser strobe (pin level)
  std::uint64_t shots_per_measurement = 1, measurements = 1;
  int spads = 1;
  rng::StreamKey run_key;  // seed and pixel
  std::function<bool()> should_stop;  // asked before each shot: end the run early
};

// Fires the shots: at each one it commits the previous shot's counts (`done`),
// then offers the new shot to `out` (shot level) and raises `laser` (pin level).
class Sequencer : public sc_core::sc_module {
 public:
  out_port<ShotInfo, sc_core::SC_ZERO_OR_MORE_BOUND> out{"out"};
  out_port<ShotDone> done{"done"};
  sc_core::sc_signal<bool, sc_core::SC_MANY_WRITERS> laser{"laser"};  // fire() raises, laser_off() drops
  Sequencer(sc_core::sc_module_name name, SequencerConfig config);
  const ShotInfo& current() const { return shot_; }
  std::uint64_t shots_done() const { return committed_; }

 private:
  void fire();
  void laser_off() { laser.write(false); }
  SequencerConfig cfg_;
  std::uint64_t next_ = 0, committed_ = 0;
  ShotInfo shot_;
  ShotCounts counts_;
  sc_core::sc_event laser_off_;
};

class PhotonSourceModule : public sc_core::sc_module, public sink_if<ShotInfo> {
 public:
  sc_core::sc_vector<out_port<SpadPhotons>> out;  // one per SPAD
  // One stream per SPAD; mean_impinging_per_shot counts every photon on the
  // pixel in the window (detectable or not) for the photon-rate statistic.
  PhotonSourceModule(sc_core::sc_module_name name, const phys::Envelope& envelope,
                     PhotonSourceConfig per_spad, int spads, double mean_impinging_per_shot,
                     double window_s, std::uint64_t slices = 1);
  void put(const ShotInfo& shot) override;
  // Asked between slices: true abandons the shot and stops the simulation (a
  // signal must not wait for a long shot). The shot is never committed.
  void abandon_when(std::function<bool()> abandon) { abandon_ = std::move(abandon); }

 private:
  std::vector<PhotonStream> streams_;
  double mean_impinging_, window_s_;
  std::uint64_t slices_;
  std::function<bool()> abandon_;
};

class SpadModule : public sc_core::sc_module, public sink_if<SpadPhotons> {
 public:
  out_port<SpadPulses> out{"out"};
  SpadModule(sc_core::sc_module_name name, SpadConfig config, double window_s);
  void put(const SpadPhotons& in) override;
  std::uint64_t events_examined() const { return kernel_.events_examined(); }

 private:
  SpadKernel kernel_;
  double window_s_;
  std::vector<double> times_;
};

class OrTreeModule : public sc_core::sc_module, public sink_if<SpadPulses> {
 public:
  out_port<OrOutput> out{"out"};
  OrTreeModule(sc_core::sc_module_name name, OrTreeConfig config, int inputs);
  void put(const SpadPulses& in) override;

 private:
  OrTreeKernel kernel_;
  int inputs_, received_ = 0;
  std::vector<double> starts_;  // of this slice, and those of the last one not yet due
  std::vector<Edge> edges_;
};

class CoincidenceModule : public sc_core::sc_module, public sink_if<OrOutput> {
 public:
  out_port<CoincidenceOutput> out{"out"};
  CoincidenceModule(sc_core::sc_module_name name, CoincidenceConfig config);
  void put(const OrOutput& in) override;

 private:
  CoincidenceKernel kernel_;
  std::vector<Trigger> triggers_;
  std::vector<std::pair<double, int>> counts_;
};

// Stops on the first trigger of the shot: the first OR-tree rising edge when
// there is no coincidence block, else the first coincidence.
class TdcModule : public sc_core::sc_module,
                  public sink_if<OrOutput>,
                  public sink_if<CoincidenceOutput> {
 public:
  out_port<TdcOutput, sc_core::SC_ZERO_OR_MORE_BOUND> out{"out"};
  TdcModule(sc_core::sc_module_name name, TdcConfig config);
  void put(const OrOutput& in) override;
  void put(const CoincidenceOutput& in) override;

 private:
  void stop(const ShotInfo& shot, double stamp);
  TdcKernel kernel_;
  std::uint64_t rises_ = 0;  // over the slices so far
  double first_ = kNever;     // the first stop candidate so far
};

// One finished measurement: its own histogram and its measured times summed
// per bin (for the mean-timestamp estimator; empty without keep_times).
struct MeasurementDone {
  std::uint64_t index = 0, shots = 0;
  const std::vector<std::uint64_t>* counts;
  const readout::TimeSums* times;
};

// The per-shot statistics of a run, stage by stage.
struct ShotTotals {
  CountStat photons, or_pulses, or_merged, or_suppressed, or_lost, triggers, stopped;
  std::vector<CountStat> detections;  // per SPAD
  std::uint64_t overflows = 0, underflows = 0;
};

// Per-shot statistics, the TDC histogram of the run, and one histogram per
// measurement handed to `measurement_done` (the readout) when it is complete.
class HistogrammerModule : public sc_core::sc_module, public sink_if<ShotDone> {
 public:
  HistogrammerModule(sc_core::sc_module_name name, int spads, std::int64_t codes,
                     std::uint64_t shots_per_measurement);
  void put(const ShotDone& in) override;
  std::function<void(const MeasurementDone&)> measurement_done;
  // Sum each measurement's measured times per bin for the mean-timestamp
  // estimator (16 bytes per bin, nothing per shot).
  bool keep_times = false;
  double lsb_s = 0;  // the TDC's nominal LSB: the bins of the time sums

  ShotTotals stats;
  const std::vector<std::uint64_t>& total() const { return total_; }
  // The codes of the measurement being filled (empty without measurement_done).
  const std::vector<std::uint64_t>& filling() const { return measurement_; }

 private:
  std::vector<std::uint64_t> total_;  // summed over all measurements
  std::uint64_t shots_per_measurement_;
  std::vector<std::uint64_t> measurement_;  // the measurement being filled
  readout::TimeSums times_;
};

}  // namespace dtof::pixel

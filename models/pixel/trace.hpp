// Tracer: an observer sink that replays the first N shots onto sc_signals at
// their exact times, so a shot-level run still yields a VCD for GTKWave.
#pragma once

#include <memory>
#include <queue>
#include <string>
#include <systemc>
#include <vector>

#include "pixel/modules.hpp"

namespace dtof::pixel {

struct TracerConfig {
  std::string vcd_path;          // without the ".vcd" SystemC appends
  std::uint64_t shots = 1;       // traced shots
  int spads = 1;
  double laser_width_s = 250e-12;
  double spad_pulse_s = 1e-9;    // drawn width of a SPAD output pulse (its dead time)
  bool coincidence = false;      // trace the coincidence block
  double tdc_pulse_s = 250e-12;  // drawn width of TDC start/stop strobes
};

class Tracer : public sc_core::sc_module,
               public sink_if<ShotInfo>,
               public sink_if<SpadPhotons>,
               public sink_if<SpadPulses>,
               public sink_if<OrOutput>,
               public sink_if<CoincidenceOutput>,
               public sink_if<TdcOutput> {
 public:
  Tracer(sc_core::sc_module_name name, TracerConfig config, double window_s);
  ~Tracer() override;
  void put(const ShotInfo& shot) override;
  void put(const SpadPhotons& in) override;
  void put(const SpadPulses& in) override;
  void put(const OrOutput& in) override;
  void put(const CoincidenceOutput& in) override;
  void put(const TdcOutput& in) override;

 private:
  struct Change {
    sc_core::sc_time at;
    std::uint64_t order;  // ties keep insertion order
    int signal;
    int value;
    bool operator>(const Change& o) const { return at != o.at ? at > o.at : order > o.order; }
  };
  bool traced(const ShotInfo* shot) const { return shot->index < cfg_.shots; }
  void schedule(double t_in_shot, int signal, int value);
  void write(int signal, int value);
  void pulse(double t, double width, int signal);
  void replay();

  TracerConfig cfg_;
  double window_s_;
  sc_core::sc_time shot_start_;
  std::uint64_t order_ = 0;
  std::priority_queue<Change, std::vector<Change>, std::greater<Change>> queue_;
  sc_core::sc_event wake_;
  sc_core::sc_trace_file* file_ = nullptr;
  // Signals, indexed by the enum below, then photon_i and spad_i for each SPAD.
  sc_core::sc_signal<bool> laser_{"laser"}, tdc_start_{"tdc_start"}, tdc_stop_{"tdc_stop"},
      or_out_{"or_out"}, trigger_{"trigger"};
  sc_core::sc_signal<int> tdc_code_{"tdc_code"}, count_{"count"};
  sc_core::sc_vector<sc_core::sc_signal<bool>> photon_, spad_;
  enum : int { kLaser, kTdcStart, kTdcStop, kOrOut, kTrigger, kTdcCode, kCount, kFirstPhoton };
};

}  // namespace dtof::pixel

// Reference (b): a bare pin-level SystemC chain with the semantics of dtofsim
// for the Fig. 15 pixel: plain sc_signal<bool> wires and SC_METHODs (laser,
// photon sources, SPADs, OR-tree, coincidence, TDC), one activation per edge.
// Used only to compare speed against; no dtofsim code.
//
//   ref_systemc SHOTS BACKGROUND_HZ SEED [SIGNAL_PER_PULSE TOF_S] > histogram.csv
#include <systemc>

#include <algorithm>
#include <cstdlib>
#include <random>
#include <vector>

#include "ref_common.hpp"

using namespace sc_core;
using namespace ref;

static double now_s() { return sc_time_stamp().to_seconds(); }
static sc_time at(double s) { return sc_time(s, SC_SEC); }

struct Params {
  double lambda, n_echo, tof, period = 10e-6;
};

// Fires one laser pulse per repetition period.
SC_MODULE(Laser) {
  sc_out<bool> out{"out"};
  double period = 10e-6;
  void run() {
    out.write(!out.read());  // high for 1 ns at each shot
    next_trigger(at(out.read() ? period - 1e-9 : 1e-9));
  }
  SC_CTOR(Laser) { SC_METHOD(run); }
};

// One SPAD's photons (background + dark, and the echo) as toggles of its line.
SC_MODULE(PhotonSource) {
  sc_in<bool> laser{"laser"};
  sc_out<bool> photon{"photon"};
  Xoshiro* rng = nullptr;
  const Params* p = nullptr;
  std::vector<double> times;
  std::size_t next = 0;
  double shot_start = 0;
  sc_event due;
  void shot() {
    shot_start = now_s();
    times.clear();
    next = 0;
    if (p->lambda > 0)
      for (double t = rng->exponential() / p->lambda; t < kWindowS;
           t += rng->exponential() / p->lambda)
        times.push_back(t);
    std::poisson_distribution<int> count(p->n_echo);
    std::normal_distribution<double> laser_shape(p->tof, kLaserSigmaS);
    for (int k = count(*rng); k > 0; --k) {
      const double t = laser_shape(*rng);
      if (t > 0 && t < kWindowS) times.push_back(t);
    }
    std::sort(times.begin(), times.end());
    if (!times.empty()) due.notify(at(times[0]));
  }
  void emit() {
    photon.write(!photon.read());
    if (++next < times.size()) due.notify(at(shot_start + times[next] - now_s()));
  }
  SC_CTOR(PhotonSource) {
    SC_METHOD(shot);
    sensitive << laser.pos();
    dont_initialize();
    SC_METHOD(emit);
    sensitive << due;
    dont_initialize();
  }
};

// Active quenching: the line is high from a detection to its recharge; photons
// while dead do nothing. The stationary state is drawn at each laser shot.
SC_MODULE(Spad) {
  sc_in<bool> laser{"laser"}, photon{"photon"};
  sc_out<bool> out{"out"};
  Xoshiro* rng = nullptr;
  double lambda = 0, dead_until = 0;
  sc_event recharge;
  void shot() {
    const double p_dead = lambda * kDeadS / (1 + lambda * kDeadS);
    dead_until = now_s() + (rng->uniform() <= p_dead ? kDeadS * (1 - rng->uniform()) : 0);
  }
  void run() {  // one writer of the line: a photon or the recharge woke it
    if (!photon.event()) return out.write(false);
    if (now_s() < dead_until) return;
    dead_until = now_s() + kDeadS;
    out.write(true);
    recharge.notify(at(kDeadS));
  }
  SC_CTOR(Spad) {
    SC_METHOD(shot);
    sensitive << laser.pos();
    dont_initialize();
    SC_METHOD(run);
    sensitive << photon << recharge;
    dont_initialize();
  }
};

// Each SPAD rise opens a 1 ns pulse; rises less than min_gap after the open
// pulse's end merge into it; the output lags by min_pulse + min_gap.
SC_MODULE(OrTree) {
  sc_vector<sc_in<bool>> in{"in", kSpads};
  sc_out<bool> out{"out"};
  bool open = false;
  double end = 0;
  sc_event close;
  sc_event_queue edge{"edge"};  // a fall and the next rise may be pending at once
  void input() {
    const double s = now_s();
    if (open) {
      end = std::max(end, s + kPulseS);
      close.cancel();
      close.notify(at(end + kMinGapS - s));
      return;
    }
    open = true;
    end = s + kPulseS;
    edge.notify(at(kLatencyS));  // the rise
    close.notify(at(kPulseS + kMinGapS));
  }
  void closed() {
    open = false;
    edge.notify(at(kMinPulseS));  // the fall, at end + latency
  }
  void drive() { out.write(!out.read()); }  // rises and falls alternate
  SC_CTOR(OrTree) {
    SC_METHOD(input);
    for (auto& i : in) sensitive << i.pos();
    dont_initialize();
    SC_METHOD(closed);
    sensitive << close;
    dont_initialize();
    SC_METHOD(drive);
    sensitive << edge;
    dont_initialize();
  }
};

// Rolling window, N = 2: a rise within the window of the previous one fires;
// the time stamp is the previous (first) edge. Empty at each laser shot.
SC_MODULE(Coincidence) {
  sc_in<bool> laser{"laser"}, in{"in"};
  sc_out<bool> trigger{"trigger"};
  sc_out<double> stamp{"stamp"};
  double prev = -1;
  long long triggers = 0;
  void shot() { prev = -1; }
  void rise() {
    const double t = now_s();
    if (prev >= 0 && t - prev <= kCoincWindowS) {
      ++triggers;
      stamp.write(prev);
      trigger.write(!trigger.read());
    }
    prev = t;
  }
  SC_CTOR(Coincidence) {
    SC_METHOD(shot);
    sensitive << laser.pos();
    dont_initialize();
    SC_METHOD(rise);
    sensitive << in.pos();
    dont_initialize();
  }
};

// Started at the laser fire, stopped by the first trigger; jitter, even/odd
// DNL quantisation; a shot is histogrammed at the next laser fire.
SC_MODULE(Tdc) {
  sc_in<bool> laser{"laser"}, trigger{"trigger"};
  sc_in<double> stamp{"stamp"};
  Xoshiro* rng = nullptr;
  double start = 0, stop = -1;
  long long stopped = 0, histogram[kCodes] = {};
  void finish() {
    if (stop < 0) return;
    ++stopped;
    std::normal_distribution<double> jitter(0.0, kJitterSigmaS);
    const int code = tdc_code((stop - start + jitter(*rng)) / kLsbS);
    if (code >= 0 && code < kCodes) ++histogram[code];
    stop = -1;
  }
  void shot() {
    finish();
    start = now_s();
  }
  void stopped_by() {
    if (stop < 0) stop = stamp.read();
  }
  SC_CTOR(Tdc) {
    SC_METHOD(shot);
    sensitive << laser.pos();
    dont_initialize();
    SC_METHOD(stopped_by);
    sensitive << trigger;
    dont_initialize();
  }
};

int sc_main(int argc, char** argv) {
  if (argc < 4) {
    std::fprintf(stderr, "usage: %s SHOTS BACKGROUND_HZ SEED [SIGNAL_PER_PULSE TOF_S]\n", argv[0]);
    return 2;
  }
  const long long shots = std::atoll(argv[1]);
  Params p;
  p.lambda = std::atof(argv[2]) / kSpads + kDcrHz;
  p.n_echo = (argc > 4 ? std::atof(argv[4]) : kSignalPerPulse) / kSpads;
  p.tof = argc > 5 ? std::atof(argv[5]) : kTofS;
  Xoshiro rng(std::strtoull(argv[3], nullptr, 10));
  sc_set_time_resolution(1, SC_FS);
  sc_report_handler::set_actions(SC_ID_NO_SC_START_ACTIVITY_, SC_DO_NOTHING);

  sc_signal<bool> laser{"laser"}, or_out{"or_out"}, trigger{"trigger"};
  sc_signal<double> stamp{"stamp"};
  sc_vector<sc_signal<bool>> photon{"photon", kSpads}, spad_out{"spad_out", kSpads};
  Laser las{"las"};
  las.out(laser);
  sc_vector<PhotonSource> src{"src", kSpads};
  sc_vector<Spad> spad{"spad", kSpads};
  OrTree tree{"tree"};
  for (int i = 0; i < kSpads; ++i) {
    src[i].rng = &rng;
    src[i].p = &p;
    src[i].laser(laser);
    src[i].photon(photon[i]);
    spad[i].rng = &rng;
    spad[i].lambda = p.lambda;
    spad[i].laser(laser);
    spad[i].photon(photon[i]);
    spad[i].out(spad_out[i]);
    tree.in[i](spad_out[i]);
  }
  tree.out(or_out);
  Coincidence coinc{"coinc"};
  coinc.laser(laser);
  coinc.in(or_out);
  coinc.trigger(trigger);
  coinc.stamp(stamp);
  Tdc tdc{"tdc"};
  tdc.rng = &rng;
  tdc.laser(laser);
  tdc.trigger(trigger);
  tdc.stamp(stamp);

  sc_start(
      at(p.period * static_cast<double>(shots) - 1e-9));  // the last shot's window is long over
  tdc.finish();
  long long detections = 0;  // not counted at pin level
  report(shots, tdc.stopped, detections, coinc.triggers, tdc.histogram);
  return 0;
}

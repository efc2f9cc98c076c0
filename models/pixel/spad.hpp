// SPAD kernel: dead time with active (non-paralysable) or passive (paralysable)
// quenching, dark counts, and an exact stationary state at the window start.
#pragma once

#include <algorithm>
#include <cstdint>
#include <vector>

#include "physics/random.hpp"
#include "pixel/photon_source.hpp"

namespace dtof::pixel {

// Active: non-paralysable dead time; passive: paralysable.
enum class Quenching { active, passive };

// The SPAD's state when the observation window opens.
enum class StartState {
  stationary,    // exact: the free-running SPAD's stationary state
  offset_trick,  // the seed's approximation (Section 4.2), to measure its error
  synchronous    // recharged at the window start (a gated SPAD)
};

struct SpadConfig {
  double dead_time_s = 0;
  Quenching quenching = Quenching::active;
  double dcr_hz = 0;
  // Rate of avalanche-capable events outside the echo (background + dark): sets
  // the free-running state at the window start.
  double stationary_rate_hz = 0;
  StartState start_state = StartState::stationary;
};

// What one event does to the SPAD's output line, which is high while it is dead.
struct SpadStep {
  bool fired;       // the line rises at the event
  double recharge;  // the line falls then, unless a later step moves it (kNever: unchanged)
};

class SpadKernel {
 public:
  explicit SpadKernel(SpadConfig config);
  const SpadConfig& config() const { return cfg_; }

  // New observation window: draws the state the asynchronously running SPAD is
  // in at t = 0 from the stationary distribution, and the shot's dark counts.
  void start_window(const rng::StreamKey& shot_key);

  // Pin level: one avalanche-capable event (photon or dark count) at t, in time
  // order. Returns true if it fires the SPAD.
  bool push(double t);
  // push() as the output line sees it (pin level, and the waveforms drawn from it).
  SpadStep step(double t);

  // Shot level: every detection in (0, window_s), photons taken from `photons`
  // and dark counts from the SPAD's own stream, appended to `out`. Photons that
  // reach an active-quenched SPAD while it is dead are skipped, not generated.
  void run_window(PhotonStream& photons, double window_s, std::vector<double>& out) {
    run_until(photons, window_s, window_s, out);
  }
  // The same in consecutive slices: the detections before `to` (on the 1 fs
  // grid, or window_s for the last slice) not yet delivered since start_window.
  // Slicing changes nothing but how many detections are held at once.
  void run_until(PhotonStream& photons, double to, double window_s, std::vector<double>& out);

  // The next dark count after t (for pin-level stimulus and traces). The offset
  // trick's first detection is delivered as one too.
  double next_dark_after(double t, double limit);

  // Until when the SPAD is dead (<= 0 means alive at the window start).
  double dead_until() const { return dead_until_; }
  // Photons and dark counts the kernel looked at, over its lifetime: the work it
  // did (shot level: skipped photons cost none; pin level: every pushed event).
  std::uint64_t events_examined() const { return events_examined_; }

 private:
  SpadConfig cfg_;
  double p_dead_ = 0;  // active, stationary: dead at the window start with this probability
  PoissonStream dark_;
  // next_dark_after's last query and answer: a later query before that answer
  // (same limit) has the same one (the shot level asks after every detection).
  double dark_asked_ = kNever, dark_limit_ = 0, dark_answer_ = kNever;
  rng::KeyHasher keys_;
  double dead_until_ = 0;
  double forced_ = kNever;  // offset trick: the first detection, placed by hand
  std::uint64_t events_examined_ = 0;
  double last_ = 0;         // active: the last detection; passive: the last event
  bool paralysed_ = false;  // passive: stopped, it cannot recover in this window
  bool cannot_recover(double t, double window_s) const;
};

// One SPAD over one window, event by event as the pin level sees it: after
// start_window, every event (photon or dark count) in time order through
// push(). Calls dead(a, b) for each stretch [a, b) it is dead, in order and
// without overlap (the state at the window start, each detection, each
// extension of a passive SPAD's dead time), and returns its first detection
// (kNever: none). Stretches may end past the window.
template <class Events, class Dead>
double for_each_dead_time(SpadKernel& spad, const Events& events, Dead dead) {
  if (spad.dead_until() > 0) dead(0.0, spad.dead_until());
  double first = kNever;
  for (double t : events) {
    const double before = spad.dead_until();
    if (spad.push(t) && first == kNever) first = t;
    // Fired: dead from t; extended while dead (passive): from the old recharge.
    if (spad.dead_until() > before) dead(std::max(t, before), spad.dead_until());
  }
  return first;
}

// Stationary (forward-recurrence) distribution of the first detection after an
// arbitrary instant, for Poisson input of rate lambda and dead time tau:
// active  f(t) = lambda/(1+lambda tau) on [0, tau], then times exp(-lambda (t - tau));
// passive f(t) = c = lambda e^{-lambda tau} on [0, tau], then c S(t - tau), with S
// the survival of f (a delay equation, integrated by the method of steps).
class FirstDetectionDistribution {
 public:
  FirstDetectionDistribution(Quenching q, double lambda, double tau, double t_max);
  double cdf(double t) const;
  double probability(double a, double b) const { return cdf(b) - cdf(a); }

 private:
  Quenching q_;
  double lambda_, tau_, h_ = 0;
  std::vector<double> survival_;  // passive: S on a grid of step h_
};

// Mean output rate of a dead-time process fed with Poisson events of rate lambda.
double dead_time_output_rate(Quenching q, double lambda, double tau);

}  // namespace dtof::pixel

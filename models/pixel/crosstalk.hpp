// Crosstalk between the SPADs of a pixel: an avalanche of one SPAD triggers
// each of its neighbours (by a layout) with a probability, after a fixed delay.
// The induced event is avalanche-capable like a photon (SpadKernel::inject):
// it fires only if that SPAD can. Chained: induced avalanches induce in turn.
#pragma once

#include <cstdint>
#include <vector>

#include "physics/random.hpp"
#include "pixel/photon_source.hpp"
#include "pixel/spad.hpp"
#include "pixel/timegrid.hpp"

namespace dtof::pixel {

// row: SPAD i neighbours i - 1 and i + 1. grid: ceil(sqrt(N)) columns filled
// row by row (the last row may be short), the 4 SPADs sharing an edge.
enum class CrosstalkLayout { row, grid };

struct CrosstalkConfig {
  double probability = 0;   // per avalanche and neighbour
  double delay_s = 20e-12;  // > 0 (at least one 1 fs grid step): after its cause
  CrosstalkLayout layout = CrosstalkLayout::row;
  bool chained = false;
};

class CrosstalkKernel {
 public:
  CrosstalkKernel(CrosstalkConfig config, int spads);
  const CrosstalkConfig& config() const { return cfg_; }
  const std::vector<int>& neighbours(int spad) const {
    return neighbours_[static_cast<std::size_t>(spad)];
  }
  // The shot's draws (the key's SPAD is ignored: each source has its own).
  void start_window(const rng::StreamKey& shot_key) { shot_key_ = shot_key; }
  // An avalanche of SPAD `source` at t (on the 1 fs grid); `induced`: itself
  // caused by crosstalk. Calls inject(j, t + delay) for each neighbour j it
  // triggers. Each (source, instant, target) has its own draw, so the shot and
  // pin levels agree.
  template <class Inject>
  void avalanche(int source, double t, bool induced, Inject inject) {
    if (induced && !cfg_.chained) return;
    rng::StreamKey k = shot_key_;
    k.spad = static_cast<std::uint64_t>(source);
    const std::uint64_t key = rng::KeyHasher::of(keys_.shot(k), rng::Purpose::crosstalk);
    const double at = on_grid(t + cfg_.delay_s);
    for (int j : neighbours(source))
      if (draw(key, t, j) <= cfg_.probability) inject(j, at);
  }

 private:
  static double draw(std::uint64_t key, double t, int target);
  CrosstalkConfig cfg_;
  std::vector<std::vector<int>> neighbours_;
  rng::StreamKey shot_key_;
  rng::KeyHasher keys_;
};

// Shot level: the SPADs of a pixel advanced together in time order, each with
// its photons, its own events and the crosstalk of the others. run_until is
// SpadKernel::run_until for all of them at once (the same slices).
class CoupledSpads {
 public:
  CoupledSpads(const SpadConfig& spad, CrosstalkConfig crosstalk, int spads);
  void start_window(const rng::StreamKey& shot_key);
  // The detections of each SPAD before `to` (out[i], ascending).
  void run_until(const std::vector<PhotonStream*>& photons, double to,
                 std::vector<std::vector<double>>& out);
  std::vector<SpadKernel>& spads() { return spads_; }
  const std::vector<SpadKernel>& spads() const { return spads_; }

 private:
  std::vector<SpadKernel> spads_;
  CrosstalkKernel crosstalk_;
  std::vector<double> last_;  // each SPAD's last event so far in the window
};

}  // namespace dtof::pixel

// Photon source kernel: the stream of avalanche-capable photons that reaches one
// SPAD in one shot, as the superposition of background (homogeneous Poisson) and
// laser echo (inhomogeneous Poisson: the envelope delayed by the time of flight).
//
// The streams are random access: next_after(t) returns the first photon after t
// without generating the photons before it, so photons that arrive while a SPAD
// is dead cost no work, yet every caller (pin level, shot level, a tracer)
// sees the same photons. PDP thinning is applied here (a thinned Poisson process
// is Poisson): photons that could never fire the SPAD are never generated.
#pragma once

#include <cstdint>
#include <limits>
#include <vector>

#include "physics/envelope.hpp"
#include "physics/random.hpp"

namespace dtof::pixel {

inline constexpr double kNever = std::numeric_limits<double>::infinity();

// Homogeneous Poisson process on [0, inf) of a given rate (points per unit of its
// coordinate). The axis is cut into slots holding kPointsPerSlot points on
// average, each drawn from its own keyed generator, so any slot can be generated
// alone. Inside a slot the points are drawn lazily from its start by exponential
// gaps (exact for a Poisson process restricted to the slot; the gap that
// crosses the slot end is dropped, memoryless), so monotone queries continue
// where they are (amortised O(1)) and an empty stretch costs one draw. A query
// before the point already passed restarts the slot: the same points again.
//
// kPointsPerSlot: the usual scenes have well under 16 points per SPAD and shot
// (900 Mcps on 8 SPADs: about 7 in 64 ns), so a shot is one slot; at extreme
// rates a jump over a dead time lands in a fresh slot and costs at most about
// 16 draws, not one per photon while dead. A shot with (nearly) no point, the
// usual case at low rates, costs no logarithm: see first_beyond.
class PoissonStream {
 public:
  static constexpr double kPointsPerSlot = 16.0;
  PoissonStream() = default;
  void reset(double rate, std::uint64_t key);
  // First point strictly after x and before limit, or kNever.
  double next_after(double x, double limit);

 private:
  void start_slot(std::int64_t slot);
  bool first_beyond(double limit);
  double rate_ = 0, slot_len_ = 0;
  std::uint64_t key_ = 0;
  std::int64_t slot_ = -1;
  rng::Rng rng_{0};
  double start_ = kNever, end_ = -kNever;  // of the slot
  double prev_ = 0;                        // the last point passed over (-kNever: none yet)
  double cur_ = 0;  // the next point of the slot (>= end_: the slot holds no more)
  // The slot's first point is start_ - log(first_u_) / rate_, computed when
  // needed (pending_ until then).
  double first_u_ = 1;
  bool pending_ = false;
  double beyond_limit_ = -kNever, beyond_u_ = 0;  // first_beyond's threshold for that limit
};

struct EchoConfig {
  double detections_per_pulse = 0;  // mean avalanche-capable echo photons at this SPAD
  double delay_s = 0;               // time of flight
  // 0: exact sampling. > 0: the seed's per-bin method (Section 3.2), for
  // measuring its error: the envelope cut into bins of this width, one
  // exponential draw per bin, kept if it falls inside the bin (so at most one
  // photon per bin).
  double per_bin_s = 0;
};

// Per-bin method: how many bins of width per_bin_s cover the envelope (all but
// 1e-9 of it at each end); one draw each per shot.
double per_bin_count(const phys::Envelope& envelope, double per_bin_s);

// The echo: a unit-rate Poisson process in "cumulative intensity" u in
// [0, detections_per_pulse), mapped to time through the envelope's quantile.
class EchoStream {
 public:
  EchoStream(const phys::Envelope& envelope, EchoConfig config);
  void reset(std::uint64_t key) {
    key_ = key;
    unit_.reset(1.0, key);
    asked_ = kNever;
  }
  double next_after(double t, double limit);

 private:
  double next_after_per_bin(double t, double limit) const;
  double search(double t, double limit);
  // The last query and its answer: a later query before that answer (same
  // limit) has the same one, with no envelope CDF to evaluate.
  double asked_ = kNever, asked_limit_ = 0, answer_ = kNever;
  double cdf_t_ = kNever, cdf_u_ = 0;  // the last instant searched from, its cumulative intensity
  const phys::Envelope* env_;
  EchoConfig cfg_;
  PoissonStream unit_;
  std::uint64_t key_ = 0;
  double first_bin_s_ = 0;  // per-bin method: start of bin 0 (envelope time)
  std::int64_t bins_ = 0;
};

struct PhotonSourceConfig {
  double background_rate_hz = 0;  // avalanche-capable background photons at one SPAD
  EchoConfig echo;
};

enum class PhotonKind { background, echo };

// One SPAD's photons in one shot: background merged with the echo, on the 1 fs grid.
class PhotonStream {
 public:
  PhotonStream(const phys::Envelope& envelope, PhotonSourceConfig config)
      : cfg_(config), echo_(envelope, config.echo) {}
  void reset(const rng::StreamKey& shot_key);
  double next_after(double t, double limit) { return next_tagged(t, limit, nullptr); }
  // Every photon in (0, limit) in time order, with its kind: f(t, kind). For
  // traces and pin-level stimulus.
  template <class F>
  void for_each_before(double limit, F f) {
    PhotonKind kind;
    for (double t = next_tagged(0.0, limit, &kind); t != kNever; t = next_tagged(t, limit, &kind))
      f(t, kind);
  }
  std::vector<double> all_before(double limit) {
    std::vector<double> out;
    for_each_before(limit, [&](double t, PhotonKind) { out.push_back(t); });
    return out;
  }

 private:
  double next_tagged(double t, double limit, PhotonKind* kind);
  PhotonSourceConfig cfg_;
  PoissonStream background_;
  EchoStream echo_;
  rng::KeyHasher keys_;
};

}  // namespace dtof::pixel

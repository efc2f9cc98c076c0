#include "pixel/photon_source.hpp"

#include <algorithm>
#include <cmath>

#include "pixel/timegrid.hpp"

namespace dtof::pixel {

void PoissonStream::reset(double rate, std::uint64_t key) {
  if (rate != rate_ || slot_len_ == 0) {  // the same rate every shot, usually
    beyond_limit_ = -kNever;
    slot_len_ = rate > 0 ? kPointsPerSlot / rate : kNever;
  }
  rate_ = rate;
  key_ = key;
  slot_ = -1;
  start_ = kNever;
  end_ = -kNever;
  // Every shot asks in slot 0 first: start it here, which spares the first
  // query finding its slot.
  if (rate > 0) start_slot(0);
}

void PoissonStream::start_slot(std::int64_t slot) {
  // Slot 0 (a whole shot, usually) draws from the key itself; the others from
  // the key hashed with their index.
  rng_ = rng::Rng(slot == 0 ? key_ : rng::hash_more(key_, {static_cast<std::uint64_t>(slot)}));
  slot_ = slot;
  prev_ = -kNever;
  start_ = static_cast<double>(slot) * slot_len_;
  end_ = static_cast<double>(slot + 1) * slot_len_;
  first_u_ = rng_.uniform();
  pending_ = true;
}

// True if slot 0's first point lies surely at or after limit, decided without
// its logarithm: u < exp(-rate limit), the exponential computed once per limit
// (the window, every shot). The margin of 1e-9 (where rate x limit <= 1) keeps
// the test far from rounding, so the point is start_ - log(u) / rate_ however
// it is asked for.
bool PoissonStream::first_beyond(double limit) {
  if (slot_ != 0) return false;
  if (limit != beyond_limit_) {
    beyond_limit_ = limit;
    beyond_u_ = rate_ * limit <= 1 ? std::exp(-rate_ * limit) * (1 - 1e-9) : 0;
  }
  return first_u_ < beyond_u_;
}

double PoissonStream::next_after(double x, double limit) {
  if (!(rate_ > 0)) return kNever;
  // Not in the slot at hand, or before a point it has passed: find the slot.
  if (!((x >= start_ || slot_ == 0) && x < end_ && x >= prev_)) {
    // Slot 0 (usually the whole shot) without the division.
    std::int64_t slot = x < slot_len_ ? 0 : static_cast<std::int64_t>(std::floor(x / slot_len_));
    // x / slot_len_ may round up onto the next slot: x must not lie before its start.
    if (slot > 0 && x < static_cast<double>(slot) * slot_len_) --slot;
    if (slot != slot_ || x < prev_) start_slot(slot);
  }
  for (;;) {
    if (pending_) {
      if (first_beyond(limit)) return kNever;
      pending_ = false;
      cur_ = start_ + -std::log(first_u_) / rate_;
    }
    while (cur_ <= x) {
      prev_ = cur_;
      cur_ += rng_.exponential() / rate_;
    }
    if (cur_ < end_) return cur_ < limit ? cur_ : kNever;
    if (end_ >= limit) return kNever;
    start_slot(slot_ + 1);
  }
}

double per_bin_count(const phys::Envelope& envelope, double per_bin_s) {
  return std::ceil((envelope.quantile(1 - 1e-9) - envelope.quantile(1e-9)) / per_bin_s);
}

EchoStream::EchoStream(const phys::Envelope& envelope, EchoConfig config)
    : env_(&envelope), cfg_(config) {
  if (cfg_.per_bin_s > 0) {
    first_bin_s_ = env_->quantile(1e-9);
    bins_ = static_cast<std::int64_t>(per_bin_count(envelope, cfg_.per_bin_s));
  }
}

double EchoStream::next_after_per_bin(double t, double limit) const {
  const double n = cfg_.detections_per_pulse, w = cfg_.per_bin_s;
  std::int64_t i = std::max<std::int64_t>(
      0, static_cast<std::int64_t>(std::floor((t - cfg_.delay_s - first_bin_s_) / w)));
  for (; i < bins_; ++i) {
    const double start = first_bin_s_ + static_cast<double>(i) * w;
    if (cfg_.delay_s + start >= limit) return kNever;
    const double rate = n * (env_->cdf(start + w) - env_->cdf(start)) / w;
    if (!(rate > 0)) continue;
    rng::Rng rng(rng::hash_words({key_, static_cast<std::uint64_t>(i)}));
    const double dt = rng.exponential() / rate;
    const double arrival = cfg_.delay_s + start + dt;
    if (dt < w && arrival > t) return arrival < limit ? arrival : kNever;
  }
  return kNever;
}

double EchoStream::next_after(double t, double limit) {
  if (!(cfg_.detections_per_pulse > 0)) return kNever;
  if (cfg_.per_bin_s > 0) return next_after_per_bin(t, limit);
  if (t >= asked_ && t < answer_ && limit == asked_limit_) return answer_;
  asked_ = t;
  asked_limit_ = limit;
  return answer_ = search(t, limit);
}

double EchoStream::search(double t, double limit) {
  const double n = cfg_.detections_per_pulse;
  // Every shot asks first at the same instant: its CDF is kept.
  if (t != cdf_t_) {
    cdf_t_ = t;
    cdf_u_ = n * env_->cdf(t - cfg_.delay_s);
  }
  double u = cdf_u_;
  for (;;) {
    u = unit_.next_after(u, n);
    if (u == kNever) return kNever;
    const double arrival = cfg_.delay_s + env_->quantile(u / n);
    if (arrival >= limit) return kNever;
    if (arrival > t) return arrival;  // else rounding put it at or before t: take the next
  }
}

void PhotonStream::reset(const rng::StreamKey& shot_key) {
  // A stream that draws nothing needs no key.
  const double rate = cfg_.background_rate_hz;
  const std::uint64_t shot = keys_.shot(shot_key);
  background_.reset(rate, rate > 0 ? rng::KeyHasher::of(shot, rng::Purpose::background) : 0);
  echo_.reset(cfg_.echo.detections_per_pulse > 0 ? rng::KeyHasher::of(shot, rng::Purpose::echo)
                                                 : 0);
}

double PhotonStream::next_tagged(double t, double limit, PhotonKind* kind) {
  return next_on_grid(t, limit, [&](double x) {
    const double background = background_.next_after(x, limit), echo = echo_.next_after(x, limit);
    if (kind) *kind = echo < background ? PhotonKind::echo : PhotonKind::background;
    return std::min(background, echo);
  });
}

}  // namespace dtof::pixel

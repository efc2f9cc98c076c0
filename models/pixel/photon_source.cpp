#include "pixel/photon_source.hpp"

#include <algorithm>
#include <cmath>

#include "pixel/timegrid.hpp"

namespace dtof::pixel {

void PoissonStream::reset(double rate, std::uint64_t key) {
  rate_ = rate;
  key_ = key;
  slot_len_ = rate > 0 ? kPointsPerSlot / rate : kNever;
  slot_ = -1;
  points_.clear();
}

void PoissonStream::load_slot(std::int64_t slot) {
  rng::Rng rng(rng::hash_words({key_, static_cast<std::uint64_t>(slot)}));
  const double start = static_cast<double>(slot) * slot_len_;
  points_.resize(rng.poisson(kPointsPerSlot));
  for (double& p : points_) p = start + slot_len_ * (1.0 - rng.uniform());  // in [start, end)
  std::sort(points_.begin(), points_.end());
  slot_ = slot;
}

double PoissonStream::next_after(double x, double limit) {
  if (!(rate_ > 0)) return kNever;
  std::int64_t slot = x < 0 ? 0 : static_cast<std::int64_t>(std::floor(x / slot_len_));
  for (; static_cast<double>(slot) * slot_len_ < limit; ++slot) {
    if (slot != slot_) load_slot(slot);
    const auto it = std::upper_bound(points_.begin(), points_.end(), x);
    if (it != points_.end()) return *it < limit ? *it : kNever;
  }
  return kNever;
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
  const double n = cfg_.detections_per_pulse;
  if (!(n > 0)) return kNever;
  if (cfg_.per_bin_s > 0) return next_after_per_bin(t, limit);
  double u = n * env_->cdf(t - cfg_.delay_s);
  for (;;) {
    u = unit_.next_after(u, n);
    if (u == kNever) return kNever;
    const double arrival = cfg_.delay_s + env_->quantile(u / n);
    if (arrival >= limit) return kNever;
    if (arrival > t) return arrival;  // else rounding put it at or before t: take the next
  }
}

void PhotonStream::reset(const rng::StreamKey& shot_key) {
  rng::StreamKey k = shot_key;
  k.purpose = rng::Purpose::background;
  background_.reset(cfg_.background_rate_hz, k.hash());
  k.purpose = rng::Purpose::echo;
  echo_.reset(k.hash());
}

double PhotonStream::next_tagged(double t, double limit, PhotonKind* kind) {
  return next_on_grid(t, limit, [&](double x) {
    const double background = background_.next_after(x, limit), echo = echo_.next_after(x, limit);
    if (kind) *kind = echo < background ? PhotonKind::echo : PhotonKind::background;
    return std::min(background, echo);
  });
}

}  // namespace dtof::pixel

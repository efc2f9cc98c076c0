#include "pixel/spad.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "pixel/timegrid.hpp"

namespace dtof::pixel {

SpadKernel::SpadKernel(SpadConfig config) : cfg_(config) {
  if (!(cfg_.dead_time_s >= 0)) throw std::invalid_argument("spad: dead_time_s must be >= 0");
  if (!(cfg_.dcr_hz >= 0)) throw std::invalid_argument("spad: dcr_hz must be >= 0");
  if (!(cfg_.stationary_rate_hz >= 0))
    throw std::invalid_argument("spad: stationary_rate_hz must be >= 0");
  // Renewal intervals tau + Exp(lambda): a random instant falls in a dead time
  // with probability lambda tau / (1 + lambda tau), uniformly within it.
  const double lambda = cfg_.stationary_rate_hz, tau = cfg_.dead_time_s;
  p_dead_ = lambda * tau / (1.0 + lambda * tau);
}

void SpadKernel::start_window(const rng::StreamKey& shot_key) {
  const std::uint64_t shot = keys_.shot(shot_key);
  dark_.reset(cfg_.dcr_hz, cfg_.dcr_hz > 0 ? rng::KeyHasher::of(shot, rng::Purpose::dark) : 0);
  dark_asked_ = kNever;
  const double lambda = cfg_.stationary_rate_hz, tau = cfg_.dead_time_s;
  dead_until_ = 0;
  forced_ = kNever;
  last_ = 0;
  paralysed_ = false;
  if (cfg_.start_state == StartState::synchronous || !(lambda > 0)) return;
  rng::Rng rng(rng::KeyHasher::of(shot, rng::Purpose::spad_state));
  if (cfg_.start_state == StartState::offset_trick) {
    // Seed Section 4.2: the train's first arrival T0 ~ Exp(lambda) is shifted by
    // an offset ~ U(-T0, tau), so the first detection is uniform on (0, T0 + tau);
    // nothing fires before it.
    const double t0 = rng.exponential() / lambda;
    forced_ = on_grid((t0 + tau) * (1.0 - rng.uniform()));
    dead_until_ = forced_;
    return;
  }
  if (!(tau > 0)) return;
  if (cfg_.quenching == Quenching::active) {
    // Dead with probability p_dead_ (see the constructor), uniformly within it.
    if (rng.uniform() <= p_dead_) dead_until_ = tau * (1.0 - rng.uniform());
  } else {
    // Paralysable: dead iff the last event (backward recurrence ~ Exp(lambda))
    // came less than tau ago; then dead until that event plus tau.
    const double age = rng.exponential() / lambda;
    if (age < tau) dead_until_ = tau - age;
  }
}

double SpadKernel::next_dark_after(double t, double limit) {
  if (!(t >= dark_asked_ && t < dark_answer_ && limit == dark_limit_)) {
    dark_asked_ = t;
    dark_limit_ = limit;
    dark_answer_ = next_on_grid(t, limit, [&](double x) { return dark_.next_after(x, limit); });
  }
  const double dark = dark_answer_;
  return forced_ > t && forced_ < limit && forced_ < dark ? forced_ : dark;
}

bool SpadKernel::push(double t) {
  ++events_examined_;
  const bool fires = t >= dead_until_;
  if (fires || cfg_.quenching == Quenching::passive) dead_until_ = t + cfg_.dead_time_s;
  return fires;
}

SpadStep SpadKernel::step(double t) {
  const double dead_before = dead_until_;
  const bool fired = push(t);
  // Dead time 0: the line falls at once. An event that changes nothing (active,
  // while dead) leaves the pending recharge as it was.
  return {fired, dead_until_ != dead_before ? std::max(t, dead_until_) : kNever};
}

void SpadKernel::run_until(PhotonStream& photons, double to, double window_s,
                           std::vector<double>& out) {
  auto next_event = [&](double x) {
    return std::min(photons.next_after(x, to), next_dark_after(x, to));
  };
  if (cfg_.quenching == Quenching::active) {
    // Nothing that arrives while dead matters: jump straight to the recharge.
    // An event exactly at the recharge fires (push: t >= dead_until), so the
    // search starts just below it, but after the last detection (dead time 0).
    auto recharge = [&] { return dead_until_ > 0 ? std::max(last_, below(dead_until_)) : last_; };
    for (double t = next_event(recharge()); t != kNever; t = next_event(recharge())) {
      last_ = t;
      ++events_examined_;
      out.push_back(t);
      dead_until_ = t + cfg_.dead_time_s;
    }
  } else {
    // Every event while dead extends the dead time. A paralysed SPAD would cost
    // one step per photon; stop once it can no longer recover in the window.
    if (paralysed_) return;
    for (double t = next_event(last_); t != kNever; t = next_event(t)) {
      last_ = t;
      if (push(t)) out.push_back(t);
      else if (cannot_recover(t, window_s)) {
        paralysed_ = true;
        break;
      }
    }
  }
}

bool SpadKernel::cannot_recover(double t, double window_s) const {
  // Recovery needs a photon-free gap of tau. Among the ~lambda (W - t) gaps left,
  // each is that long with probability exp(-lambda tau) (lambda: the rate outside
  // the echo, a lower bound of the real rate), so recovery has probability at
  // most (lambda (W - t) + 1) exp(-lambda tau). Below 1e-30 it cannot change any
  // result of a run of up to 1e12 shots x 4096 SPADs.
  const double lambda = cfg_.stationary_rate_hz, tau = cfg_.dead_time_s;
  const double log_p = std::log1p(lambda * (window_s - t)) - lambda * tau;
  return log_p < std::log(1e-30);
}

double dead_time_output_rate(Quenching q, double lambda, double tau) {
  return q == Quenching::active ? lambda / (1.0 + lambda * tau) : lambda * std::exp(-lambda * tau);
}

FirstDetectionDistribution::FirstDetectionDistribution(Quenching q, double lambda, double tau,
                                                       double t_max)
    : q_(q), lambda_(lambda), tau_(tau) {
  if (q_ == Quenching::active) return;
  const double c = lambda * std::exp(-lambda * tau);
  // Grid of at most ~4000 steps per dead time and ~4e6 in all (trapezoid error ~h^2).
  const auto per_tau = static_cast<std::size_t>(std::clamp(4e6 * tau / t_max, 64.0, 4000.0));
  h_ = tau / static_cast<double>(per_tau);
  const std::size_t n = static_cast<std::size_t>(std::ceil(t_max / h_)) + 2;
  survival_.resize(n + 1);
  for (std::size_t i = 0; i <= n; ++i) {
    if (i <= per_tau) {
      survival_[i] = 1.0 - c * static_cast<double>(i) * h_;
    } else {  // trapezoid on the delayed term S(t - tau)
      const std::size_t j = i - per_tau;
      survival_[i] = survival_[i - 1] - c * h_ * 0.5 * (survival_[j - 1] + survival_[j]);
    }
  }
}

double FirstDetectionDistribution::cdf(double t) const {
  if (t <= 0) return 0.0;
  if (q_ == Quenching::active) {
    if (t <= tau_) return lambda_ * t / (1.0 + lambda_ * tau_);
    return (lambda_ * tau_ - std::expm1(-lambda_ * (t - tau_))) / (1.0 + lambda_ * tau_);
  }
  const double x = t / h_;
  const std::size_t i = std::min(static_cast<std::size_t>(x), survival_.size() - 2);
  const double f = x - static_cast<double>(i);
  return 1.0 - (survival_[i] + f * (survival_[i + 1] - survival_[i]));
}

}  // namespace dtof::pixel

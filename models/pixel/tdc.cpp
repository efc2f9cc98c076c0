#include "pixel/tdc.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <utility>

namespace dtof::pixel {

TdcKernel::TdcKernel(TdcConfig config) : cfg_(std::move(config)) {
  if (!(cfg_.lsb_s > 0)) throw std::invalid_argument("tdc: lsb_s must be > 0");
  if (cfg_.bits < 1 || cfg_.bits > 24) throw std::invalid_argument("tdc: bits must be in 1..24");
  if (!(cfg_.jitter_sigma_s >= 0)) throw std::invalid_argument("tdc: jitter_sigma_s must be >= 0");
  if (!std::isfinite(cfg_.offset_s)) throw std::invalid_argument("tdc: offset_s must be finite");
  if (cfg_.max_events < 1 || (cfg_.mode != TdcMode::multi && cfg_.max_events != 1))
    throw std::invalid_argument("tdc: max_events must be >= 1, and 1 unless multi-event");
  if (!(cfg_.dead_time_s >= 0)) throw std::invalid_argument("tdc: dead_time_s must be >= 0");
  if (!(cfg_.gate_start_s >= 0 && cfg_.gate_stop_s > cfg_.gate_start_s))
    throw std::invalid_argument("tdc: the gate must have 0 <= gate_start_s < gate_stop_s");
  const auto& e = cfg_.edges_lsb;
  if (!e.empty()) {
    if (static_cast<std::int64_t>(e.size()) != cfg_.codes() + 1)
      throw std::invalid_argument("tdc: edges_lsb needs codes + 1 entries");
    if (e.front() != 0.0 || e.back() != static_cast<double>(cfg_.codes()))
      throw std::invalid_argument("tdc: code edges must start at 0 and end at codes");
    for (std::size_t i = 1; i < e.size(); ++i)
      if (!(e[i] > e[i - 1])) throw std::invalid_argument("tdc: code edges must increase");
  }
}

std::vector<double> edges_from_even_odd(std::int64_t codes, double dnl_even) {
  std::vector<double> e(static_cast<std::size_t>(codes) + 1);
  for (std::int64_t k = 0; k <= codes; ++k)
    e[static_cast<std::size_t>(k)] = static_cast<double>(k) + (k % 2 ? dnl_even : 0.0);
  e.back() = static_cast<double>(codes);
  return e;
}

std::vector<double> edges_from_dnl(const std::vector<double>& dnl_lsb) {
  // Sums in long double: 2^24 codes would otherwise add up 2^24 roundings, more
  // than the narrowest code the scene allows (1e-6 LSB); each edge is rounded once.
  long double total = 0;
  for (double d : dnl_lsb) total += 1.0L + d;
  const long double scale = dnl_lsb.size() / total;
  std::vector<double> e{0.0};
  long double edge = 0;
  for (double d : dnl_lsb) e.push_back(static_cast<double>(edge += (1.0L + d) * scale));
  e.back() = static_cast<double>(dnl_lsb.size());
  return e;
}

std::vector<double> edges_from_inl(const std::vector<double>& inl_lsb) {
  std::vector<double> e;
  for (std::size_t k = 0; k < inl_lsb.size(); ++k) e.push_back(static_cast<double>(k) + inl_lsb[k]);
  e.push_back(static_cast<double>(inl_lsb.size()));
  e.front() = 0.0;  // code 0 starts at the start signal: its INL is the reference
  return e;
}

std::int64_t TdcKernel::quantise(double t_lsb) const {
  const auto& e = cfg_.edges_lsb;
  t_lsb -= cfg_.code_offset_lsb();
  if (e.empty()) {
    const double code = std::floor(t_lsb);
    if (code < 0) return -1;
    return code >= static_cast<double>(cfg_.codes()) ? cfg_.codes()
                                                     : static_cast<std::int64_t>(code);
  }
  return static_cast<std::int64_t>(std::upper_bound(e.begin(), e.end(), t_lsb) - e.begin()) - 1;
}

TdcSample TdcKernel::convert(double stop_s, const rng::StreamKey& shot_key,
                             std::uint64_t event) const {
  TdcSample s;
  if (!std::isfinite(stop_s)) return s;
  s.trigger_s = s.measured_s = stop_s;
  if (cfg_.jitter_sigma_s > 0) {
    rng::StreamKey k = shot_key;
    k.purpose = rng::Purpose::tdc_jitter;
    rng::Rng rng(k.hash(event));  // event 0: the first-event TDC's draw
    s.measured_s += cfg_.jitter_sigma_s * rng.normal();
  }
  if (cfg_.offset_s != 0) s.measured_s += cfg_.offset_s;  // (+0 would turn -0 into +0)
  const std::int64_t code = quantise(s.measured_s / cfg_.lsb_s);
  if (code < 0) {
    s.kind = TdcSample::Kind::underflow;
  } else if (code >= cfg_.codes()) {
    s.kind = TdcSample::Kind::overflow;
  } else {
    s.kind = TdcSample::Kind::code;
    s.code = code;
  }
  return s;
}

}  // namespace dtof::pixel

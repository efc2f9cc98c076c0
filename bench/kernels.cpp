// Micro-benchmarks of dtofsim's kernels and photon streams on the Fig. 15 pixel
// (stimuli/tontini2020_fig15.toml): 64 ns window, 8 SPADs, 15 ns dead time.
// The argument is the pixel's background rate in Mcps (1, 90, 900); every
// benchmark iteration is one shot (a fresh stream key), items are photons,
// detections or edges. Run: build/release/bench/dtof_bench
#include <benchmark/benchmark.h>

#include <algorithm>
#include <vector>

#include "physics/envelope.hpp"
#include "physics/random.hpp"
#include "pixel/coincidence.hpp"
#include "pixel/or_tree.hpp"
#include "pixel/photon_source.hpp"
#include "pixel/spad.hpp"
#include "pixel/tdc.hpp"

using namespace dtof;
using namespace dtof::pixel;

namespace {

constexpr int kSpads = 8;
constexpr double kWindowS = 64e-9, kDeadS = 15e-9, kDcrHz = 6.8e3;
constexpr double kSignalPerPulse = 0.10378317228587017, kTofS = 1.2675435617529778e-8;

double per_spad_hz(const benchmark::State& st) { return st.range(0) * 1e6 / kSpads; }

rng::StreamKey shot_key(std::uint64_t shot, std::uint64_t spad = 0) {
  rng::StreamKey k;
  k.seed = 15;
  k.shot = shot;
  k.spad = spad;
  return k;
}

const phys::Envelope& envelope() {
  static const phys::Envelope e(phys::EnvelopeParams{});  // Gaussian, 250 ps FWHM
  return e;
}

PhotonSourceConfig source(double background_hz) {
  PhotonSourceConfig c;
  c.background_rate_hz = background_hz;
  c.echo.detections_per_pulse = kSignalPerPulse / kSpads;
  c.echo.delay_s = kTofS;
  return c;
}

SpadConfig spad(double background_hz) {
  SpadConfig c;
  c.dead_time_s = kDeadS;
  c.dcr_hz = kDcrHz;
  c.stationary_rate_hz = background_hz + kDcrHz;
  return c;
}

// The detections of one pixel's shot (all SPADs, sorted): input of the OR-tree.
std::vector<double> pixel_detections(double background_hz, std::uint64_t shot) {
  PhotonStream photons(envelope(), source(background_hz));
  SpadKernel k(spad(background_hz));
  std::vector<double> out;
  for (int i = 0; i < kSpads; ++i) {
    const auto key = shot_key(shot, static_cast<std::uint64_t>(i));
    photons.reset(key);
    k.start_window(key);
    k.run_window(photons, kWindowS, out);
  }
  std::sort(out.begin(), out.end());
  return out;
}

void BM_PoissonStream_NextAfter(benchmark::State& st) {
  PoissonStream s;
  std::uint64_t shot = 0, points = 0;
  for (auto _ : st) {
    s.reset(per_spad_hz(st), rng::hash_words({15, shot++}));
    for (double t = s.next_after(0, kWindowS); t != kNever; t = s.next_after(t, kWindowS)) ++points;
  }
  st.SetItemsProcessed(static_cast<std::int64_t>(points));
}

void BM_PhotonStream_AllBefore(benchmark::State& st) {
  PhotonStream s(envelope(), source(per_spad_hz(st)));
  std::uint64_t shot = 0, points = 0;
  for (auto _ : st) {
    s.reset(shot_key(shot++));
    const auto all = s.all_before(kWindowS);
    points += all.size();
    benchmark::DoNotOptimize(all.data());
  }
  st.SetItemsProcessed(static_cast<std::int64_t>(points));
}

// The access pattern of an active-quenched SPAD: the first photon after each recharge.
void BM_PhotonStream_NextAfterDeadTime(benchmark::State& st) {
  PhotonStream s(envelope(), source(per_spad_hz(st)));
  std::uint64_t shot = 0, points = 0;
  for (auto _ : st) {
    s.reset(shot_key(shot++));
    for (double t = s.next_after(0, kWindowS); t != kNever; t = s.next_after(t + kDeadS, kWindowS))
      ++points;
  }
  st.SetItemsProcessed(static_cast<std::int64_t>(points));
}

void BM_SpadKernel_RunWindow(benchmark::State& st) {
  PhotonStream photons(envelope(), source(per_spad_hz(st)));
  SpadKernel k(spad(per_spad_hz(st)));
  std::vector<double> out;
  std::uint64_t shot = 0, detections = 0;
  for (auto _ : st) {
    const auto key = shot_key(shot++);
    photons.reset(key);
    k.start_window(key);
    out.clear();
    k.run_window(photons, kWindowS, out);
    detections += out.size();
  }
  st.SetItemsProcessed(static_cast<std::int64_t>(detections));
}

// Kernels downstream of the SPADs, fed with 64 precomputed shots.
std::vector<std::vector<double>> shots_of_detections(double background_hz) {
  std::vector<std::vector<double>> v;
  for (std::uint64_t s = 0; s < 64; ++s) v.push_back(pixel_detections(background_hz, s));
  return v;
}

OrTreeConfig or_tree() {
  OrTreeConfig c;
  c.pulse_width_s = 1e-9;
  c.min_pulse_s = c.min_gap_s = 200e-12;
  return c;
}

void BM_OrTreeKernel(benchmark::State& st) {
  const auto shots = shots_of_detections(st.range(0) * 1e6 / kSpads);
  OrTreeKernel k(or_tree());
  std::vector<Edge> edges;
  std::size_t i = 0;
  std::uint64_t inputs = 0;
  for (auto _ : st) {
    const auto& d = shots[i++ % shots.size()];
    k.reset();
    edges.clear();
    for (double t : d) k.push(t, edges);
    k.flush(edges);
    inputs += d.size();
    benchmark::DoNotOptimize(edges.data());
  }
  st.SetItemsProcessed(static_cast<std::int64_t>(inputs));
}

void BM_CoincidenceKernel(benchmark::State& st) {
  std::vector<std::vector<double>> rises;
  OrTreeKernel tree(or_tree());
  for (const auto& d : shots_of_detections(st.range(0) * 1e6 / kSpads)) {
    std::vector<Edge> edges;
    tree.reset();
    for (double t : d) tree.push(t, edges);
    tree.flush(edges);
    rises.emplace_back();
    for (const Edge& e : edges)
      if (e.rising) rises.back().push_back(e.t);
  }
  CoincidenceKernel k(CoincidenceConfig{2, 2.3e-9, Timestamp::first});
  std::size_t i = 0;
  std::uint64_t edges = 0;
  for (auto _ : st) {
    const auto& r = rises[i++ % rises.size()];
    k.reset();
    double stamp = 0;
    for (double t : r) benchmark::DoNotOptimize(k.push(t, &stamp));
    edges += r.size();
  }
  st.SetItemsProcessed(static_cast<std::int64_t>(edges));
}

void BM_TdcKernel_Convert(benchmark::State& st) {
  TdcConfig c{250e-12, 8, 1500e-12 / 2.3548200450309493, edges_from_even_odd(256, 0.1)};
  TdcKernel k(c);
  std::uint64_t shot = 0;
  for (auto _ : st) {
    const auto s = k.convert(13e-9, shot_key(shot++));
    benchmark::DoNotOptimize(s.code);
  }
  st.SetItemsProcessed(st.iterations());
}

void Rates(benchmark::internal::Benchmark* b) { b->Arg(1)->Arg(90)->Arg(900); }

}  // namespace

BENCHMARK(BM_PoissonStream_NextAfter)->Apply(Rates);
BENCHMARK(BM_PhotonStream_AllBefore)->Apply(Rates);
BENCHMARK(BM_PhotonStream_NextAfterDeadTime)->Apply(Rates);
BENCHMARK(BM_SpadKernel_RunWindow)->Apply(Rates);
BENCHMARK(BM_OrTreeKernel)->Apply(Rates);
BENCHMARK(BM_CoincidenceKernel)->Apply(Rates);
BENCHMARK(BM_TdcKernel_Convert);

BENCHMARK_MAIN();

// In-process tests of the shot-level SystemC modules (tests/sc_test.hpp): each
// module elaborated between a stimulus and a recorder, over shots sent in 1 to
// 4 slices, gives exactly what its kernel gives for the whole shot.
#include <gtest/gtest.h>

#include <cstdint>
#include <vector>

#include "physics/random.hpp"
#include "pixel/coincidence.hpp"
#include "pixel/modules.hpp"
#include "pixel/tdc.hpp"
#include "pixel/timegrid.hpp"
#include "sc_test.hpp"

namespace {

using namespace dtof::pixel;
using sc_test::Record;

constexpr double ns = 1e-9, kWindow = 100 * ns;

// One shot of OR-tree output (pulses of 0.5 ns, gaps of at least 0.1 ns, about
// one rise per 1.6 ns), sent in `slices` consecutive time slices.
struct Shot {
  std::vector<Edge> edges;
  int slices;
};

std::vector<Shot> random_shots(int count) {
  dtof::rng::Rng rng(dtof::rng::hash_words({0x5C7E57}));
  std::vector<Shot> shots;
  for (int i = 0; i < count; ++i) {
    Shot s{{}, 1 + i % 4};
    for (double t = on_grid(rng.exponential() * ns); t + 0.5 * ns < kWindow;
         t = on_grid(t + 0.6 * ns + rng.exponential() * ns)) {
      s.edges.push_back({t, true});
      s.edges.push_back({on_grid(t + 0.5 * ns), false});
    }
    shots.push_back(s);
  }
  return shots;
}

dtof::rng::StreamKey key_of(std::uint64_t shot) { return {2020, 0, 0, shot}; }

// A stimulus that sends shot k at k x 1 us as OrOutput slices.
sc_test::Stimulus<OrOutput>* or_tree_output(const std::vector<Shot>& shots) {
  return new sc_test::Stimulus<OrOutput>(
      "or_tree", sc_core::sc_time(1, sc_core::SC_US),
      [&shots](sc_test::Stimulus<OrOutput>& s, std::uint64_t i) {
        ShotInfo info;
        info.index = i;
        info.key = key_of(i);
        const Shot& shot = shots[i];
        auto from = shot.edges.begin();
        for (int j = 1; j <= shot.slices; ++j) {
          info.first_slice = j == 1;
          info.last_slice = j == shot.slices;
          info.slice_to = info.last_slice ? kWindow : on_grid(kWindow * j / shot.slices);
          auto to = from;
          while (to != shot.edges.end() && (info.last_slice || to->t < info.slice_to)) ++to;
          const std::vector<Edge> slice(from, to);
          from = to;
          s.send(OrOutput{&info, &slice});
        }
        return i + 1 < shots.size();
      });
}

TEST(Modules, CoincidenceModuleGivesTheKernelsTriggers) {
  const std::vector<Shot> shots = random_shots(200);
  const CoincidenceConfig config{2, 1 * ns, Timestamp::first};
  // Per trigger (shot, time, stamp); per shot end (shot, -1, triggers of the shot).
  const Record got = sc_test::simulate([&](Record& record) {
    auto* source = or_tree_output(shots);
    auto* coincidence = new CoincidenceModule("coincidence", config);
    // The count of a shot comes on the observer port, with the last slice (before its output).
    auto* triggers = new std::uint64_t(0);
    auto* counted = new sc_test::Recorder<TriggerCount>(
        "counted", [triggers](const TriggerCount& c) { *triggers = c.triggers; });
    auto* sink = new sc_test::Recorder<CoincidenceOutput>(
        "sink", [&record, triggers](const CoincidenceOutput& o) {
          for (const Trigger& t : *o.triggers)
            record.insert(record.end(), {double(o.shot->index), t.at, t.stamp});
          if (o.shot->last_slice)
            record.insert(record.end(), {double(o.shot->index), -1.0, double(*triggers)});
        });
    source->out.bind(*coincidence);
    coincidence->out.bind(*sink);
    coincidence->counted.bind(*counted);
  });
  Record expected;
  CoincidenceKernel kernel(config);
  for (std::size_t i = 0; i < shots.size(); ++i) {
    kernel.reset();
    for (const Edge& e : shots[i].edges) {
      double stamp;
      if (e.rising && kernel.push(e.t, &stamp))
        expected.insert(expected.end(), {double(i), e.t, stamp});
    }
    expected.insert(expected.end(), {double(i), -1.0, double(kernel.triggers())});
  }
  EXPECT_GT(expected.size(), 3 * shots.size() + 3 * 1000) << "too few triggers to compare";
  EXPECT_TRUE(sc_test::same_record(got, expected));
}

TEST(Modules, TdcModuleStopsOnTheFirstRiseOfTheShot) {
  std::vector<Shot> shots = random_shots(200);
  for (std::size_t i = 0; i < shots.size(); i += 7) shots[i].edges.clear();  // no stop
  TdcConfig config;
  config.bits = 2;  // a range of 1 ns: later first rises overflow
  config.jitter_sigma_s = 200e-12;
  // Per shot (shot, kind, code, measured time).
  const Record got = sc_test::simulate([&](Record& record) {
    auto* source = or_tree_output(shots);
    auto* tdc = new TdcModule("tdc", config);
    auto* sink = new sc_test::Recorder<TdcOutput>("sink", [&record](const TdcOutput& o) {
      record.insert(record.end(), {double(o.shot->index), double(static_cast<int>(o.sample.kind)),
                                   double(o.sample.code), o.sample.measured_s});
    });
    source->out.bind(*tdc);
    tdc->out.bind(*sink);
  });
  Record expected;
  const TdcKernel kernel(config);
  int codes = 0;
  for (std::size_t i = 0; i < shots.size(); ++i) {
    const double first = shots[i].edges.empty() ? kNever : shots[i].edges.front().t;
    const TdcSample s = kernel.convert(first, key_of(i));
    codes += s.kind == TdcSample::Kind::code;
    expected.insert(expected.end(),
                    {double(i), double(static_cast<int>(s.kind)), double(s.code), s.measured_s});
  }
  EXPECT_GT(codes, 50);
  EXPECT_LT(codes, 200 - 29 - 20);  // overflows (and 29 shots without a stop) too
  EXPECT_TRUE(sc_test::same_record(got, expected));
}

}  // namespace

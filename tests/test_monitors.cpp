// Shot-level monitor modules, elaborated in-process: the recorder that gathers
// each block's counts of a shot from their observer ports, and the
// histogrammer that writes each finished measurement to its port. The
// transactions are put directly, as the blocks would.
#include <gtest/gtest.h>

#include <cstdint>
#include <systemc>
#include <vector>

#include "pixel/modules.hpp"

namespace {

using namespace dtof::pixel;

struct ShotCapture : sink_if<ShotDone> {
  std::vector<std::uint64_t> index;
  std::vector<ShotCounts> counts;
  void put(const ShotDone& d) override {
    index.push_back(d.shot->index);
    counts.push_back(*d.counts);
  }
};

struct MeasurementCapture : sink_if<MeasurementDone> {
  std::vector<std::uint64_t> index, shots;
  std::vector<std::vector<std::uint64_t>> counts;
  std::vector<std::vector<std::uint64_t>> timed;  // TimeSums counts per bin
  void put(const MeasurementDone& m) override {
    index.push_back(m.index);
    shots.push_back(m.shots);
    counts.push_back(*m.counts);
    timed.push_back(m.times->count);
  }
};

TdcSample code(std::int64_t c, double measured_s) {
  TdcSample s;
  s.kind = TdcSample::Kind::code;
  s.code = c;
  s.trigger_s = s.measured_s = measured_s;
  return s;
}

TEST(ShotRecorder, HandsEachShotItsOwnCounts) {
  ShotRecorder recorder("recorder", 2);
  ShotCapture monitor;
  recorder.out(monitor);
  sc_core::sc_start(sc_core::SC_ZERO_TIME);  // ends the elaboration: the ports are bound

  ShotInfo first, second;
  second.index = 1;
  recorder.put(PhotonCount{7});
  recorder.put(DetectionCount{1, 2});
  recorder.put(DetectionCount{1, 3});  // totals, not increments: the last one holds
  recorder.put(OrTreeCounts{3, 2, 1, 0});
  recorder.put(TriggerCount{2});
  recorder.put(TdcOutput{&first, code(5, 1.3e-9)});
  recorder.put(ShotOver{&first});
  recorder.put(ShotOver{&second});  // a shot in which no block counted anything

  ASSERT_EQ(monitor.index, (std::vector<std::uint64_t>{0, 1}));
  const ShotCounts& a = monitor.counts[0];
  EXPECT_EQ(a.photons, 7u);
  EXPECT_EQ(a.detections, (std::vector<std::uint64_t>{0, 3}));
  EXPECT_EQ(a.or_tree.inputs, 3u);
  EXPECT_EQ(a.or_tree.pulses, 2u);
  EXPECT_EQ(a.or_tree.merged, 1u);
  EXPECT_EQ(a.triggers, 2u);
  EXPECT_EQ(a.tdc.kind, TdcSample::Kind::code);
  EXPECT_EQ(a.tdc.code, 5);
  const ShotCounts& b = monitor.counts[1];
  EXPECT_EQ(b.photons, 0u);
  EXPECT_EQ(b.detections, (std::vector<std::uint64_t>{0, 0}));
  EXPECT_EQ(b.or_tree.inputs, 0u);
  EXPECT_EQ(b.or_tree.pulses, 0u);
  EXPECT_EQ(b.triggers, 0u);
  EXPECT_EQ(b.tdc.kind, TdcSample::Kind::no_stop);
}

TEST(Histogrammer, WritesEachFinishedMeasurementToItsPort) {
  HistogrammerConfig c;
  c.codes = 4;
  c.shots_per_measurement = 2;
  c.keep_times = true;
  c.lsb_s = 1e-9;
  HistogrammerModule histogrammer("histogrammer", c);
  MeasurementCapture readout;
  histogrammer.measurements(readout);
  sc_core::sc_start(sc_core::SC_ZERO_TIME);

  ShotCounts counts;
  counts.detections = {1};
  TdcSample overflow;
  overflow.kind = TdcSample::Kind::overflow;
  const TdcSample results[] = {code(1, 1.5e-9), TdcSample{}, code(3, 3.2e-9), overflow};
  for (std::uint64_t i = 0; i < 4; ++i) {
    ShotInfo shot;
    shot.index = i;
    shot.measurement = i / 2;
    counts.tdc = results[i];
    histogrammer.put(ShotDone{&shot, &counts});
  }

  ASSERT_EQ(readout.index, (std::vector<std::uint64_t>{0, 1}));
  EXPECT_EQ(readout.shots, (std::vector<std::uint64_t>{2, 2}));
  EXPECT_EQ(readout.counts[0], (std::vector<std::uint64_t>{0, 1, 0, 0}));
  EXPECT_EQ(readout.counts[1], (std::vector<std::uint64_t>{0, 0, 0, 1}));
  EXPECT_EQ(readout.timed[0], (std::vector<std::uint64_t>{0, 1, 0, 0}));
  EXPECT_EQ(readout.timed[1], (std::vector<std::uint64_t>{0, 0, 0, 1}));
  EXPECT_EQ(histogrammer.total(), (std::vector<std::uint64_t>{0, 1, 0, 1}));
  EXPECT_EQ(histogrammer.stats().stopped.sum, 3.0);  // codes and the overflow
  EXPECT_EQ(histogrammer.stats().overflows, 1u);
  EXPECT_EQ(histogrammer.stats().detections[0].sum, 4.0);
}

// Nothing bound to `measurements`: no per-measurement histogram is kept.
TEST(Histogrammer, KeepsNoMeasurementWithoutAReadout) {
  HistogrammerConfig c;
  c.codes = 4;
  HistogrammerModule histogrammer("histogrammer", c);
  sc_core::sc_start(sc_core::SC_ZERO_TIME);
  ShotInfo shot;
  ShotCounts counts;
  counts.detections = {0};
  counts.tdc = code(2, 2.5e-9);
  histogrammer.put(ShotDone{&shot, &counts});
  EXPECT_EQ(histogrammer.total(), (std::vector<std::uint64_t>{0, 0, 1, 0}));
  EXPECT_TRUE(histogrammer.filling().empty());
}

}  // namespace

// libsystemc needs an sc_main; gtest_main's main() runs instead of it.
int sc_main(int, char**) { return 1; }

// The waveform building blocks: the --vcd-shots selection, the stride, and
// the VCD writer's time axis (slots, clipping, merged strobes, reset values).
#include <gtest/gtest.h>

#include <stdexcept>

#include "cli.hpp"
#include "pixel/wave.hpp"
#include "vcd.hpp"

using namespace dtof::pixel;

namespace {

using Ranges = std::vector<std::pair<std::uint64_t, std::uint64_t>>;

TEST(ShotSelection, NAloneMeansTheFirstNShots) {
  const ShotSelection s = parse_shot_selection("4");
  EXPECT_FALSE(s.listed);
  EXPECT_EQ(s.ranges, (Ranges{{0, 3}}));
  EXPECT_TRUE(s.contains(0));
  EXPECT_TRUE(s.contains(3));
  EXPECT_FALSE(s.contains(4));
}

TEST(ShotSelection, ListsAndRangesAreSortedAndMerged) {
  const ShotSelection s = parse_shot_selection("250,0,17,10-20,21,5-5");
  EXPECT_TRUE(s.listed);
  EXPECT_EQ(s.ranges, (Ranges{{0, 0}, {5, 5}, {10, 21}, {250, 250}}));
  EXPECT_EQ(s.last(), 250u);
  for (std::uint64_t shot : {0, 5, 10, 17, 21, 250}) EXPECT_TRUE(s.contains(shot)) << shot;
  for (std::uint64_t shot : {1, 4, 6, 9, 22, 249, 251}) EXPECT_FALSE(s.contains(shot)) << shot;
  EXPECT_EQ(parse_shot_selection("7-7").ranges, (Ranges{{7, 7}}));
}

TEST(ShotSelection, BadSelectionsSayWhy) {
  for (const char* bad : {"", "0", "-3", "3-", "5-3", "1,,2", "1,", "x", "1.5", "+2", " 1", "1-2-3",
                          "99999999999999999999"}) {
    try {
      parse_shot_selection(bad);
      ADD_FAILURE() << "'" << bad << "' accepted";
    } catch (const std::invalid_argument& e) {
      EXPECT_GT(std::string(e.what()).size(), 10u) << bad;
    }
  }
}

TEST(ShotList, WritesRanges) {
  EXPECT_EQ(shot_list({0, 1, 2, 7, 9, 10}), "0-2,7,9-10");
  EXPECT_EQ(shot_list({5}), "5");
  EXPECT_EQ(shot_list({}), "");
}

TEST(Stride, IsTheNextRoundNumberAboveTenPercentMore) {
  EXPECT_DOUBLE_EQ(wave_stride_s(79e-9), 100e-9);   // 86.9 ns -> 100 ns
  EXPECT_DOUBLE_EQ(wave_stride_s(90e-9), 100e-9);   // 99 ns
  EXPECT_DOUBLE_EQ(wave_stride_s(91e-9), 200e-9);   // 100.1 ns
  EXPECT_DOUBLE_EQ(wave_stride_s(300e-9), 500e-9);  // 330 ns
  EXPECT_DOUBLE_EQ(wave_stride_s(1e-6), 2e-6);      // 1.1 us
  EXPECT_EQ(time_text(100e-9), "100 ns");
  EXPECT_EQ(time_text(10e-6), "10 us");
  EXPECT_EQ(time_text(0), "0 s");
}

// Draws two shots on a 1-SPAD, no-coincidence layout and reads them back.
TEST(VcdWriter, PlacesShotsBackToBackMergesStrobesAndClips) {
  const std::string path = temp_dir() + "/writer.vcd";
  const WaveLayout l(1, false);
  {
    VcdWriter w(path, l, 100e-9);
    w.begin_shot(7, 70e-6);
    w.pulse(WaveLayout::laser, 0, 250e-12);
    w.strobe(l.background(0), 10e-9);
    w.strobe(l.background(0), 10.0005e-9);  // overlaps the first: one merged pulse
    w.set(l.spad(0), 10e-9, 1);
    w.set(l.spad(0), 1e-6, 0);  // beyond the slot: clipped to its last instant
    w.set(WaveLayout::tdc_code, 20e-9, -1);
    w.end_shot();
    w.begin_shot(9, 90e-6);
    w.set(WaveLayout::or_out, 5e-9, 1);
    w.set(WaveLayout::or_out, 5e-9, 0);  // up and down at one instant: no change shown
    w.finish();
  }
  const Vcd v = parse_vcd(read_file(path));
  auto changes_of = [&](const std::string& name) {
    std::vector<std::pair<long long, std::string>> c;
    for (const auto& x : v.changes)
      if (x.name == name) c.emplace_back(x.t_fs, x.value);
    return c;
  };
  using C = std::vector<std::pair<long long, std::string>>;
  EXPECT_EQ(changes_of("pixel.shot"), (C{{0, "b111"}, {100000000, "b1001"}}));
  EXPECT_EQ(changes_of("pixel.laser"), (C{{0, "1"}, {250000, "0"}}));
  EXPECT_EQ(changes_of("pixel.photons.background_0"),
            (C{{0, "0"}, {10000000, "1"}, {10001500, "0"}}));
  EXPECT_EQ(changes_of("pixel.spads.spad_0"), (C{{0, "0"}, {10000000, "1"}, {99999999, "0"}}));
  EXPECT_EQ(changes_of("pixel.tdc.code"),
            (C{{0, "bx"}, {20000000, "b11111111111111111111111111111111"}, {100000000, "bx"}}));
  EXPECT_EQ(changes_of("pixel.or_tree.out"), (C{{0, "0"}}));
  EXPECT_EQ(v.end_fs, 200000000);
  ASSERT_GE(v.comments.size(), 3u);
  EXPECT_NE(v.comments[0].find("k x 100 ns"), std::string::npos) << v.comments[0];
  EXPECT_EQ(v.comments[1], "shot 7, real start 70 us");
  EXPECT_EQ(v.comments[2], "shot 9, real start 90 us");
}

}  // namespace

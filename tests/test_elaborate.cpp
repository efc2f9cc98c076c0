// `dtofsim elaborate SCENE`: the hierarchy `run` elaborates, without simulating;
// what the scene does not need is absent.
#include <gtest/gtest.h>

#include <string>

#include "cli.hpp"

namespace {

const std::string kStimuli = DTOFSIM_SOURCE_DIR "/stimuli/";

TEST(Elaborate, Fig15HasACoincidenceModuleBetweenOrTreeAndTdc) {
  const CliResult r = run_cli({"elaborate", kStimuli + "tontini2020_fig15.toml"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("pixel.coincidence (CoincidenceModule)"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("out: sc_port<sink_if<OrOutput>> -> pixel.coincidence"), std::string::npos);
  EXPECT_NE(r.out.find("out: sc_port<sink_if<CoincidenceOutput>> -> pixel.tdc"), std::string::npos);
  EXPECT_NE(r.out.find("pixel.spad_7 (SpadModule)"), std::string::npos);  // 8 SPADs
  EXPECT_EQ(r.out.find("tracer"), std::string::npos) << "no tracer without --vcd";
  EXPECT_EQ(r.out.find("shot_log"), std::string::npos);
  EXPECT_EQ(r.out.find("neighbour"), std::string::npos) << "no shared TDC without tdc.shared_by";
  EXPECT_EQ(r.out.find("(and others?)"), std::string::npos) << "a port of an unlisted interface";
}

// tdc.shared_by = 3: the pixel's and two neighbours' triggers into one TDC, at both levels.
TEST(Elaborate, SharedTdcTakesThePixelsAndItsNeighboursTriggers) {
  const CliResult shot = run_cli(
      {"elaborate", kStimuli + "tontini2020_fig15.toml", "--set", "tdc.shared_by=3", "--vcd"});
  ASSERT_EQ(shot.exit_code, 0) << shot.err;
  for (const char* line :
       {"pixel.shared_tdc (SharedTdcModule)",
        "-> pixel.photon_source, pixel.neighbour_shots_1, "
        "pixel.neighbour_shots_2",
        "out: sc_port<sink_if<CoincidenceOutput>> -> pixel.shared_tdc.in_0",
        "out: sc_port<sink_if<CoincidenceOutput>> -> pixel.shared_tdc.in_2, tracer.neighbour_1",
        "pixel.neighbour_2 (ShotLevelPixel)", "out_0: sc_port<sink_if<TdcOutput>> -> recorder"})
    EXPECT_NE(shot.out.find(line), std::string::npos) << line << " missing from\n" << shot.out;
  EXPECT_EQ(shot.out.find("pixel.tdc ("), std::string::npos) << "the pixel's own TDC";
  const CliResult pin = run_cli({"elaborate", kStimuli + "tontini2020_table1.toml", "--level",
                                 "pin", "--set", "tdc.shared_by=2"});
  ASSERT_EQ(pin.exit_code, 0) << pin.err;
  for (const char* line :
       {"pixel.shared_tdc (PinSharedTdc)", "stop_0: sc_in<sc_signal_in_if<bool>> -> pixel.or_out",
        "stop_1: sc_in<sc_signal_in_if<bool>> -> pixel.neighbour_1.or_out",
        "shot: sc_port<shot_if> -> pixel.neighbour_shots_1"})
    EXPECT_NE(pin.out.find(line), std::string::npos) << line << " missing from\n" << pin.out;
}

TEST(Elaborate, Table1HasNoCoincidenceModule) {
  const CliResult r = run_cli({"elaborate", kStimuli + "tontini2020_table1.toml"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(r.out.find("coincidence"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("out: sc_port<sink_if<OrOutput>> -> pixel.tdc"), std::string::npos) << r.out;
}

TEST(Elaborate, PinLevelListsThePinModulesAndSignals) {
  const CliResult r = run_cli({"elaborate", kStimuli + "tontini2020_fig15.toml", "--level", "pin",
                               "--vcd", "--shot-log", "--set", "pixel.spads=2"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  for (const char* line :
       {"pixel (PinLevelPixel)", "pixel.spad_1 (PinSpad)", "pixel.or_tree (PinOrTree)",
        "pixel.coincidence (PinCoincidence)", "pixel.tdc (PinTdc)", "laser: sc_signal<bool>",
        "or_out: sc_signal<bool>", "stamp: sc_signal<double>",
        "photon: sc_in<sc_signal_in_if<bool>> -> pixel.photon_line_1",
        "stop: sc_in<sc_signal_in_if<bool>> -> pixel.trigger", "tracer (PinTracer)",
        "shot_log (ShotLog)", "out: sc_port<sink_if<ShotDone>> -> histogrammer, shot_log, tracer"})
    EXPECT_NE(r.out.find(line), std::string::npos) << line << " missing from\n" << r.out;
  EXPECT_EQ(r.out.find("spad_2"), std::string::npos);
  EXPECT_EQ(r.out.find("(and others?)"), std::string::npos);
}

TEST(Elaborate, BadSceneIsExitTwo) {
  const CliResult r = run_cli({"elaborate", kStimuli + "missing.toml"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("cannot open the scene"), std::string::npos) << r.err;
}

TEST(Elaborate, HelpNamesTheOptions) {
  const CliResult r = run_cli({"elaborate", "--help"});
  EXPECT_EQ(r.exit_code, 0);
  for (const char* o : {"SCENE", "--level", "--set", "--vcd", "--shot-log"})
    EXPECT_NE(r.out.find(o), std::string::npos) << o;
}

}  // namespace

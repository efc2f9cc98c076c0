// load_scene_text: the in-memory path that load_scene and the fuzzer share, and
// regressions for the hostile inputs that tests/fuzz found.
#include <gtest/gtest.h>

#include <sstream>
#include <string>

#include "cli.hpp"
#include "scene/scene.hpp"

namespace {

using dtof::scene::load_scene;
using dtof::scene::load_scene_text;
using dtof::scene::SceneError;

const std::string kTable1 = DTOFSIM_SOURCE_DIR "/stimuli/tontini2020_table1.toml";

// The SceneError message of loading `text`, or "" if it loads.
std::string error_of(const std::string& text, const std::string& name = "mem.toml") {
  try {
    load_scene_text(text, name);
  } catch (const SceneError& e) {
    return e.what();
  }
  return "";
}

TEST(SceneText, SameSceneAsFromTheFile) {
  const auto a = load_scene(kTable1, {{"target.distance", "\"1 m\""}});
  const auto b = load_scene_text(read_file(kTable1), kTable1, {{"target.distance", "\"1 m\""}});
  EXPECT_EQ(a.resolved, b.resolved);
  EXPECT_EQ(a.source, b.source);
}

TEST(SceneText, NameIsTheFileInMessagesAndTheBaseOfRelativePaths) {
  EXPECT_EQ(error_of("[target]\ndistance = \"1.9\"\n").rfind("mem.toml:2: target.distance: ", 0),
            0u);
  const std::string env = write_temp_file("text/env.csv", "0,0\n1e-10,1\n2e-10,0\n");
  const auto s = load_scene_text("[emitter]\npulse = { file = \"env.csv\" }\n",
                                 temp_dir() + "/text/virtual.toml");
  EXPECT_EQ(s.emitter.pulse.file, env);
  EXPECT_EQ(s.emitter.pulse.file_time_s.size(), 3u);
}

// toml++ 3.3.0 asserts or reaches __builtin_unreachable on these (scene/toml.hpp).
TEST(SceneText, TomlParserBugsGiveSyntaxErrors) {
  for (const char* text : {"[)a = 1\n", "[[[1]]]\n", "x = [}\n", "x = 1979-05-27T;17:32:00Z\n",
                           "[tar\xCE\xBCsd]\n", "a\xC2\xB5 = 1\n"}) {
    SCOPED_TRACE(text);
    EXPECT_NE(error_of(text).find("TOML syntax error"), std::string::npos) << error_of(text);
  }
}

TEST(SceneText, DeviceFileIsBoundedNotReadForever) {
  const std::string e = error_of("[emitter]\npulse = { file = \"/dev/zero\" }\n");
  EXPECT_NE(e.find("emitter.pulse.file: file larger than 64 MiB: '/dev/zero'"), std::string::npos)
      << e;
}

// An integral number in float notation is an integer, in the file and in --set.
TEST(SceneText, IntegerKeysTakeAnyIntegralNotation) {
  const auto s =
      load_scene_text("[acquisition]\nshots = 1e6\nmeasurements = 1.0e1\nseed = 7.0\n", "mem.toml");
  EXPECT_EQ(s.acquisition.shots, 1000000u);
  EXPECT_EQ(s.acquisition.measurements, 10u);
  EXPECT_EQ(s.acquisition.seed, 7u);
  const auto t = load_scene_text(
      "", "mem.toml",
      {{"acquisition.shots", "2.5e3"}, {"pixel.spads", "16"}, {"tdc.bits", "1.2e1"}});
  EXPECT_EQ(t.acquisition.shots, 2500u);
  EXPECT_EQ(t.pixel.spads, 16);
  EXPECT_EQ(t.tdc.bits, 12);
  EXPECT_EQ(t.resolved.at("acquisition.shots"), "2500");  // the resolved scene holds an integer
}

TEST(SceneText, RunLengthCannotWrapAround) {
  const std::string e = error_of("[acquisition]\nshots = 4294967296\nmeasurements = 4294967296\n");
  EXPECT_NE(e.find("mem.toml:3: acquisition.measurements: acquisition.shots x "
                   "acquisition.measurements must be <= 1e12"),
            std::string::npos)
      << e;
}

}  // namespace

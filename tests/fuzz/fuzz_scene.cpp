// libFuzzer target: scene parsing and validation (load_scene_text), --set
// parsing (parse_override) and the pulse-envelope CSV reader.
//
// Input: scene text, then optionally, in either order, a line "--set" followed
// by one KEY=VALUE override per line, and a line "--envelope" followed by the
// text of env.csv, a file next to the scene (`pulse = { file = "env.csv" }`).
// SceneError is how bad input is rejected; any other exception, a crash, a
// sanitizer report, a leak or a hang is a finding. See docs/robustness.md.
#include <unistd.h>

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <string_view>
#include <vector>

#include "scene/scene.hpp"

namespace {

namespace fs = std::filesystem;
using std::string_view;

constexpr string_view kSet = "\n--set\n", kEnvelope = "\n--envelope\n";

fs::path& scene_dir() {
  static fs::path dir;
  return dir;
}

// The text after `marker` up to the next marker; `found` tells whether it is there.
string_view section(string_view in, string_view marker, bool& found) {
  const auto at = in.find(marker);
  found = at != string_view::npos;
  if (!found) return {};
  const string_view rest = in.substr(at + marker.size());
  return rest.substr(0, std::min(rest.find(kSet), rest.find(kEnvelope)));
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  // A scene may name "/dev/stdin" as a file: never block on a terminal.
  if (!std::freopen("/dev/null", "r", stdin)) std::abort();
  const char* tmp = std::getenv("TMPDIR");
  std::string tmpl = std::string(tmp && *tmp ? tmp : "/tmp") + "/dtofsim_fuzz_XXXXXX";
  if (!mkdtemp(tmpl.data())) std::abort();
  scene_dir() = tmpl;
  std::atexit([] {
    std::error_code ec;
    fs::remove_all(scene_dir(), ec);
  });
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const string_view input(reinterpret_cast<const char*>(data), size);
  const string_view scene = input.substr(0, std::min(input.find(kSet), input.find(kEnvelope)));
  bool has_set = false, has_envelope = false;
  string_view set = section(input, kSet, has_set);
  const string_view envelope = section(input, kEnvelope, has_envelope);

  const fs::path env = scene_dir() / "env.csv";
  std::error_code ec;
  if (has_envelope)
    std::ofstream(env, std::ios::binary | std::ios::trunc)
        .write(envelope.data(), static_cast<std::streamsize>(envelope.size()));
  else fs::remove(env, ec);

  std::vector<dtof::scene::Override> overrides;
  while (!set.empty()) {
    const auto eol = set.find('\n');
    const std::string arg(set.substr(0, eol));
    set = eol == string_view::npos ? string_view() : set.substr(eol + 1);
    try {
      overrides.push_back(dtof::scene::parse_override(arg));
    } catch (const dtof::scene::SceneError&) {
      // A rejected argument: go on with the others, so the loader still runs.
    }
  }
  try {
    dtof::scene::load_scene_text(std::string(scene), (scene_dir() / "fuzz.toml").string(),
                                 overrides);
  } catch (const dtof::scene::SceneError&) {
  }
  return 0;
}

// Conversion of TOML values into typed values: units, intervals, strings and
// the names of enums. Internal to the scene layer.
#pragma once

#include <cstddef>
#include <deque>
#include <filesystem>
#include <map>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "scene/schema.hpp"
#include "scene/toml.hpp"

namespace dtof::scene::detail {

// Where a value came from.
struct Origin {
  std::string file;
  int line = 0;
  bool from_set = false;  // --set: relative paths resolve against the working directory
  bool is_default = false;
};

[[noreturn]] void fail(const Origin& o, const std::string& key, const std::string& reason);

// A value of the scene: its TOML node and where it came from.
struct Entry {
  const toml::node* node;
  Origin origin;
  std::string raw = {};  // a one-key --set: the value text as given
};
using Entries = std::map<std::string, Entry>;

std::string trim(std::string_view s);
// A value as the user wrote it, for messages: 'text', 3, 2.5, true.
std::string shown(const toml::node& n);
// Type and value: "a string '8'", "a floating-point number 2.5", "a table".
std::string described(const toml::node& n);
// The names of a choice spec "a|b".
std::vector<std::string> choices(std::string_view spec);

// The node as key k takes it (SI units, range checked, paths resolved against
// base and checked readable); errors name the origin and the key.
Value convert(const Key& k, const toml::node& n, const Origin& o,
              const std::filesystem::path& base);
// The value as a canonical string ("1.9 m", "0.25", "active") for Scene::resolved.
std::string canonical(const Key& k, const Value& v);
// A --set value or a default: TOML value text, else the raw text as a string.
toml::table value_table(const std::string& text);

// ------------------------------------------------------- names of enums -----

// The TOML name of each enumerator a key offers: the one mapping both ways.
template <class E>
struct Named {
  const char* name;
  E value;
};

inline constexpr Named<PulseShape> kPulseShapes[] = {{"gaussian", PulseShape::gaussian},
                                                     {"rectangular", PulseShape::rectangular}};
inline constexpr Named<SpotShape> kSpotShapes[] = {{"circular", SpotShape::circular},
                                                   {"square", SpotShape::square}};
inline constexpr Named<SolarColumn> kSolarColumns[] = {
    {"extraterrestrial", SolarColumn::extraterrestrial},
    {"global", SolarColumn::global},
    {"direct", SolarColumn::direct}};
inline constexpr Named<Quenching> kQuenchings[] = {{"active", Quenching::active},
                                                   {"passive", Quenching::passive}};
inline constexpr Named<CrosstalkLayout> kCrosstalkLayouts[] = {{"row", CrosstalkLayout::row},
                                                               {"grid", CrosstalkLayout::grid}};
inline constexpr Named<StartState> kStartStates[] = {{"stationary", StartState::stationary},
                                                     {"offset_trick", StartState::offset_trick},
                                                     {"synchronous", StartState::synchronous}};
inline constexpr Named<Timestamp> kTimestamps[] = {{"first", Timestamp::first},
                                                   {"last", Timestamp::last}};
inline constexpr Named<Illumination> kIlluminations[] = {{"flat", Illumination::flat},
                                                         {"gaussian", Illumination::gaussian}};
inline constexpr Named<Quantization> kQuantizations[] = {{"floor", Quantization::floor},
                                                         {"round", Quantization::round}};
inline constexpr Named<TdcMode> kTdcModes[] = {
    {"first", TdcMode::first}, {"multi", TdcMode::multi}, {"last", TdcMode::last}};

// The choice spec "a|b" of a table (kept for the life of the program).
template <class E, std::size_t n>
const char* choice_spec(const Named<E> (&names)[n]) {
  static std::deque<std::string> specs;  // stable addresses
  std::string& s = specs.emplace_back();
  for (const Named<E>& x : names) s += (s.empty() ? "" : "|") + std::string(x.name);
  return s.c_str();
}

// The enumerator of a name (convert has checked it is one of them).
template <class E, std::size_t n>
E named(const Named<E> (&names)[n], const std::string& name) {
  for (const Named<E>& x : names)
    if (name == x.name) return x.value;
  throw std::logic_error("no enumerator named " + name);
}

}  // namespace dtof::scene::detail

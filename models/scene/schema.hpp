// The scene's schema: one row per key (name, kind, unit, range or choices,
// default, where it goes in Scene). Internal to the scene layer.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "physics/units.hpp"
#include "scene/scene.hpp"

namespace dtof::scene::detail {

enum class Kind { quantity, quantity_list, integer, boolean, choice, choice_list, path };

struct Value {
  double x = 0;                    // quantity, SI
  std::vector<double> list;        // quantity_list, SI
  std::int64_t i = 0;              // integer, boolean (0 or 1)
  std::string s;                   // choice name, resolved path
  std::vector<std::string> names;  // choice_list
};
using V = const Value&;
using Setter = void (*)(Scene&, V);

// A key of one group with a different `alt` excludes the others; the group text is the hint.
struct Key {
  const char* name;
  Kind kind;
  phys::Dimension dim;  // quantity
  const char* spec;     // quantity, integer: interval "(0 m, 1e6 m]"; choice: "a|b"
  const char* def;      // default, written like a --set value; nullptr: absent unless given
  Setter set;
  const char* group = nullptr;
  int alt = 0;
  // Only valid (and defaulted) together with this key, or with this table
  // given at all ("array": the keys of an array scene, absent from a lone
  // pixel's resolved scene).
  const char* needs = nullptr;
};

// The optional table that makes a scene an array.
inline constexpr const char* kArrayTable = "array";

// The keys in schema order.
const std::vector<Key>& schema();
const Key* find_key(std::string_view name);  // nullptr: not a key
// Every proper prefix of a key: "emitter", "emitter.pulse", ...
const std::vector<std::string>& tables();
bool is_table(const std::string& name);
// Two keys of one group that exclude each other (alternatives).
bool conflicts(const Key& a, const Key& b);
// "unknown key 'x' (did you mean 'y'?)", or the valid keys of its table.
std::string unknown(const std::string& name, bool as_table);

}  // namespace dtof::scene::detail

// The scene's schema: one row per key (name, kind, unit, range or choices,
// default, where it goes in Scene). Internal to the scene layer.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "physics/units.hpp"
#include "scene/scene.hpp"

namespace dtof::scene::detail {

enum class Kind {
  quantity,
  quantity_list,
  integer,
  integer_list,
  boolean,
  choice,
  choice_list,
  path
};

struct Value {
  double x = 0;                    // quantity, SI
  std::vector<double> list;        // quantity_list, SI
  std::int64_t i = 0;              // integer, boolean (0 or 1)
  std::vector<std::int64_t> ints;  // integer_list
  std::string s;                   // choice name, resolved path
  std::vector<std::string> names;  // choice_list
  std::size_t element = 0;         // a key of an array of tables: the table's index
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
  // An option that is off by default (issue 14's): listed in the resolved
  // scene only when given, so a scene without it resolves as it always did.
  bool off_by_default = false;
};

// The optional table that makes a scene an array.
inline constexpr const char* kArrayTable = "array";

// Arrays of tables ([[target.box]]): their keys are named "target.box[].center"
// in the schema and "target.box[2].center" in a scene (the third box).
// The schema name of a scene's key (the index dropped), and the index (0 if none).
std::string schema_name(std::string_view name);
std::size_t element_index(std::string_view name);
bool is_element_key(const Key& k);

// The keys in schema order.
const std::vector<Key>& schema();
const Key* find_key(std::string_view name);  // nullptr: not a key (indices dropped first)
// Every proper prefix of a key: "emitter", "emitter.pulse", ...
const std::vector<std::string>& tables();
bool is_table(const std::string& name);
// "target.box": an array of tables (the schema has "target.box[]." keys).
bool is_table_array(const std::string& name);
// "every target.box needs center, size and reflectivity" (its keys have no defaults).
std::string element_needs(const std::string& table_array);
// Two keys of one group that exclude each other (alternatives).
bool conflicts(const Key& a, const Key& b);
// "unknown key 'x' (did you mean 'y'?)", or the valid keys of its table.
std::string unknown(const std::string& name, bool as_table);

}  // namespace dtof::scene::detail

// The scene API: loading (collecting the keys of the file and the overrides,
// defaults, conversion, data files, validation), overrides, errors.
#include "scene/scene.hpp"

#include <fmt/format.h>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <deque>
#include <filesystem>
#include <sstream>
#include <string_view>

#include "physics/units.hpp"
#include "scene/convert.hpp"
#include "scene/files.hpp"
#include "scene/schema.hpp"
#include "scene/sha256.hpp"
#include "scene/toml.hpp"
#include "scene/validate.hpp"

namespace dtof::scene {
namespace {

namespace fs = std::filesystem;
using namespace detail;

// The user's text for Scene::written: a string's content, the --set text, or the TOML value.
Scene::Written as_written(const Entry& e) {
  std::string text = e.raw;
  if (auto str = e.node->as_string()) {
    text = str->get();
  } else if (text.empty()) {
    text = shown(*e.node);  // numbers shortest round-trip (0.1, not 0.10000000000000001)
    if (text.empty()) {     // arrays, tables
      std::ostringstream os;
      e.node->visit([&](const auto& v) { os << v; });
      text = os.str();
    }
  }
  const Origin& o = e.origin;
  const std::string file = o.from_set ? "--set" : o.file;
  const int line = o.from_set ? 0 : o.line;
  return {text, file + (line > 0 ? ":" + std::to_string(line) : ""), file, line};
}

int line_of(const toml::key& k, const toml::node& n) {
  const auto line = k.source().begin.line ? k.source().begin.line : n.source().begin.line;
  return static_cast<int>(line);
}

void collect(const toml::table& t, const std::string& prefix, const Origin& where, Entries& out);

// The tables of an array of tables `name` ("target.box") as name[0], name[1], ...
void collect_elements(const toml::node& node, const std::string& name, const Origin& o,
                      Entries& out) {
  const toml::array* a = node.as_array();
  if (!a || (!a->empty() && !a->is_array_of_tables()))
    fail(o, name,
         fmt::format("expected an array of tables ([[{}]]), got {}", name, described(node)));
  for (std::size_t i = 0; i < a->size(); ++i) {
    const toml::node& e = *a->get(i);
    const std::string element = fmt::format("{}[{}]", name, i);
    Origin eo = o;
    if (!o.from_set && e.source().begin.line) eo.line = static_cast<int>(e.source().begin.line);
    if (e.as_table()->empty()) fail(eo, element, "an empty table; " + element_needs(name));
    collect(*e.as_table(), element, eo, out);
  }
}

// Every element of an array of tables has all its keys, and the indices run
// from 0 (a --set of target.box[3].center cannot make a fourth box alone).
void check_elements(const Entries& entries) {
  for (const std::string& t : tables()) {
    if (t.size() < 2 || t.compare(t.size() - 2, 2, "[]") != 0) continue;
    const std::string array = t.substr(0, t.size() - 2);
    std::size_t n = 0;
    const Origin* some = nullptr;  // where an element of it was given
    for (const auto& [name, e] : entries)
      if (name.rfind(array + "[", 0) == 0)
        n = std::max(n, element_index(name) + 1), some = &e.origin;
    for (std::size_t i = 0; i < n; ++i) {
      const std::string element = fmt::format("{}[{}].", array, i);
      const auto first = entries.lower_bound(element);
      const bool given = first != entries.end() && first->first.rfind(element, 0) == 0;
      for (const Key& k : schema()) {
        if (std::string_view(k.name).rfind(t + ".", 0) != 0) continue;
        const std::string name = element + (k.name + t.size() + 1);
        if (!entries.count(name))
          fail(given ? first->second.origin : *some, name, "missing; " + element_needs(array));
      }
    }
  }
}

// Flattens a table into dotted keys, rejecting keys and tables not in the schema.
void collect(const toml::table& t, const std::string& prefix, const Origin& where, Entries& out) {
  for (auto&& [k, node] : t) {
    const std::string name =
        prefix.empty() ? std::string(k.str()) : prefix + "." + std::string(k.str());
    Origin o = where;
    if (!o.from_set) o.line = line_of(k, node);
    if (find_key(name)) {
      out[name] = {&node, o};
    } else if (is_table(name)) {
      if (!node.is_table()) fail(o, name, "expected a table, got " + described(node));
      collect(*node.as_table(), name, o, out);
    } else if (is_table_array(name)) {
      collect_elements(node, name, o, out);
    } else {
      fail(o, "", unknown(name, node.is_table()));
    }
  }
}

std::string where(const std::string& file, int line, const std::string& key,
                  const std::string& reason) {
  return file + (line > 0 ? ":" + std::to_string(line) : "") + ": " +
         (key.empty() ? "" : key + ": ") + reason;
}

}  // namespace

void detail::toml_assert_failed(const char* expr, const char* file, int line) {
  // A precondition on the character under the parser's cursor (*cp): malformed
  // input violates some, and the parser then reports its own error (see scene/toml.hpp).
  if (std::string_view(expr).find("*cp") != std::string_view::npos) return;
  std::fprintf(stderr, "%s:%d: toml++ assertion failed: %s\n", file, line, expr);
  std::abort();
}

SceneError::SceneError(std::string file_, int line_, std::string key_, std::string reason_)
    : BadInput(where(file_, line_, key_, reason_)), file(std::move(file_)), key(std::move(key_)),
      reason(std::move(reason_)), line(line_) {}

SceneError key_error(const Scene& scene, const std::string& key, const std::string& reason) {
  const auto w = scene.written.find(key);
  if (w == scene.written.end()) return SceneError(scene.source, 0, key, reason);  // a default
  return SceneError(w->second.file, w->second.line, key, reason);
}

Override parse_override(const std::string& arg) {
  const auto eq = arg.find('=');
  if (eq == std::string::npos)
    throw SceneError("--set", 0, "", "expected KEY=VALUE, got " + phys::quoted(arg));
  Override o{trim(std::string_view(arg).substr(0, eq)), trim(std::string_view(arg).substr(eq + 1)),
             arg};
  if (o.key.empty())
    throw SceneError("--set", 0, "",
                     "missing KEY in " + phys::quoted(arg) + " (expected KEY=VALUE)");
  return o;
}

Scene load_scene(const std::string& path, const std::vector<Override>& overrides) {
  std::string text;
  std::string why = unreadable(path);
  if (why.empty()) why = read_bounded(path, text);
  if (!why.empty()) throw SceneError(path, 0, "", "cannot open the scene: " + why);
  return load_scene_text(text, path, overrides);
}

Scene load_scene_text(const std::string& text, const std::string& path,
                      const std::vector<Override>& overrides) {
  const Origin file_origin{path};
  toml::table doc;
  try {
    doc = toml::parse(text, path);
  } catch (const toml::parse_error& e) {
    fail({path, static_cast<int>(e.source().begin.line)}, "",
         "TOML syntax error: " + std::string(e.description()));
  }
  const fs::path scene_dir = fs::path(path).parent_path();

  Entries entries;
  collect(doc, "", file_origin, entries);

  // Overrides apply in order and the last one wins: one that picks another
  // alternative (a pulse file instead of a shape, another background kind)
  // drops the values of the alternative chosen before.
  std::deque<toml::table> owned;  // nodes of overrides and defaults
  const auto put = [&](const Entries& given) {
    for (const auto& [name, e] : given)
      for (auto it = entries.begin(); it != entries.end();)
        it = conflicts(*find_key(name), *find_key(it->first)) ? entries.erase(it) : ++it;
    for (const auto& [name, e] : given) entries[name] = e;  // conflicts within are caught below
  };
  for (const Override& ov : overrides) {
    const Origin o{"--set", 0, true};
    const toml::node& n = *owned.emplace_back(value_table(ov.value)).get("v");
    Entries given;
    if (find_key(ov.key)) {
      given[ov.key] = {&n, o, ov.value};
    } else if (is_table(ov.key)) {
      if (!n.is_table()) fail(o, ov.key, "expected a table, got " + described(n));
      collect(*n.as_table(), ov.key, o, given);
    } else if (is_table_array(ov.key)) {  // the whole array: the file's elements go
      collect_elements(n, ov.key, o, given);
      for (auto it = entries.begin(); it != entries.end();)
        it = it->first.rfind(ov.key + "[", 0) == 0 ? entries.erase(it) : ++it;
    } else {
      fail(o, "", unknown(ov.key, false));
    }
    put(given);
  }

  // An array scene: the [array] table is there (even empty), in the file or a --set.
  bool array_given = doc.contains(kArrayTable);
  for (const auto& [name, e] : entries)
    array_given |= name.rfind(std::string(kArrayTable) + ".", 0) == 0;
  const auto array_only = [](const Key& k) {
    return k.needs && k.needs == std::string_view(kArrayTable);
  };
  const auto needs_met = [&](const Key& k) {
    if (!k.needs) return true;
    return array_only(k) ? array_given : entries.count(k.needs) > 0;
  };

  for (const Key& a : schema()) {
    const auto ea = entries.find(a.name);
    if (ea == entries.end()) continue;
    for (const Key& b : schema()) {
      const auto eb = entries.find(b.name);
      if (&b <= &a || eb == entries.end() || !conflicts(a, b)) continue;
      const bool b_later = eb->second.origin.line >= ea->second.origin.line;
      const auto& [blamed, other] = b_later ? std::pair(eb, &a) : std::pair(ea, &b);
      fail(blamed->second.origin, blamed->first,
           fmt::format("cannot be combined with {} ({})", other->name, a.group));
    }
    if (!needs_met(a))
      fail(ea->second.origin, a.name,
           array_only(a) ? "only valid in an array scene (one with an [array] table)"
                         : std::string("only valid with ") + a.needs);
  }
  for (const auto& [name, e] : entries)  // the elements of arrays of tables
    if (const Key& k = *find_key(name); is_element_key(k) && !needs_met(k))
      fail(e.origin, name, "only valid in an array scene (one with an [array] table)");
  check_elements(entries);

  Scene scene;
  for (const auto& [name, e] : entries) scene.written[name] = as_written(e);
  for (const Override& ov : overrides)
    scene.sets.push_back(ov.given.empty() ? ov.key + "=" + ov.value : ov.given);
  for (const std::string& section : schema_sections()) {
    if (section == kArrayTable) continue;  // optional: absent, the scene is one pixel
    bool mentioned = doc.contains(section);
    for (const auto& [name, e] : entries) mentioned |= name.rfind(section + ".", 0) == 0;
    if (!mentioned) scene.defaulted_sections.push_back(section);
  }

  for (const Key& k : schema()) {
    if (!k.def || entries.count(k.name) || !needs_met(k)) continue;
    bool excluded = false;
    for (const auto& [name, e] : entries) excluded |= conflicts(k, *find_key(name));
    if (excluded) continue;
    entries[k.name] = {owned.emplace_back(value_table(k.def)).get("v"), {path, 0, false, true}};
  }

  scene.source = path;
  scene.sha256 = sha256_hex(text);
  for (const Key& k : schema()) {
    if (is_element_key(k)) continue;                            // below, element by element
    const Key* needed = k.needs ? find_key(k.needs) : nullptr;  // array-only through it?
    if ((array_only(k) || (needed && array_only(*needed))) && !array_given)
      continue;  // a lone pixel's scene is as it always was
    const auto it = entries.find(k.name);
    if (it == entries.end() && k.opt_in) continue;  // absent: off
    std::string& resolved = scene.resolved[k.name];
    if (it == entries.end()) continue;
    const Origin& o = it->second.origin;
    const Value v = convert(k, *it->second.node, o, o.from_set ? fs::path() : scene_dir);
    k.set(scene, v);
    resolved = canonical(k, v);
    if (k.opt_in && o.is_default) scene.resolved.erase(k.name);
  }
  for (const auto& [name, e] : entries) {
    const Key& k = *find_key(name);
    if (!is_element_key(k)) continue;
    Key named = k;  // its messages name the element: target.box[2].size
    named.name = name.c_str();
    Value v = convert(named, *e.node, e.origin, e.origin.from_set ? fs::path() : scene_dir);
    v.element = element_index(name);
    k.set(scene, v);
    scene.resolved[name] = canonical(k, v);
  }
  if (!entries.count("optics.filter_center")) {
    scene.optics.filter_center_m = scene.emitter.wavelength_m;
    scene.resolved["optics.filter_center"] = scene.resolved["emitter.wavelength"];
  }

  scene.array.enabled = array_given;
  if (array_given && !entries.count("array.pitch")) {  // square pixels
    scene.array.pitch_m = std::sqrt(scene.pixel.area_m2);
    scene.resolved["array.pitch"] =
        phys::format_quantity(scene.array.pitch_m, phys::Dimension::length);
  }
  if (array_given && !entries.count("array.region")) {  // the whole array
    scene.array.region = {0, 0, scene.array.rows, scene.array.columns};
    scene.resolved["array.region"] =
        fmt::format("[0, 0, {}, {}]", scene.array.rows, scene.array.columns);
  }

  read_data_files(scene);
  validate(scene, entries);
  return scene;
}

}  // namespace dtof::scene

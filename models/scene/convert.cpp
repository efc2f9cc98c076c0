#include "scene/convert.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>
#include <algorithm>
#include <charconv>
#include <cmath>
#include <map>

#include "scene/files.hpp"

namespace dtof::scene::detail {

namespace fs = std::filesystem;
using D = phys::Dimension;

std::string trim(std::string_view s) {
  const auto b = s.find_first_not_of(" \t\r\n");
  if (b == std::string_view::npos) return "";
  return std::string(s.substr(b, s.find_last_not_of(" \t\r\n") - b + 1));
}

std::string shown(const toml::node& n) {
  if (auto s = n.as_string()) return phys::quoted(s->get());
  if (auto i = n.as_integer()) return std::to_string(i->get());
  if (auto b = n.as_boolean()) return b->get() ? "true" : "false";
  if (auto f = n.as_floating_point()) {
    std::string t = fmt::format("{}", f->get());
    if (t.find_first_of(".en") == std::string::npos) t += ".0";  // 8.0 is not the integer 8
    return t;
  }
  return "";
}

std::string described(const toml::node& n) {
  static const std::map<toml::node_type, const char*> names = {
      {toml::node_type::string, "a string"},
      {toml::node_type::integer, "an integer"},
      {toml::node_type::floating_point, "a floating-point number"},
      {toml::node_type::boolean, "a boolean"},
      {toml::node_type::table, "a table"},
      {toml::node_type::array, "an array"},
      {toml::node_type::date, "a date"},
      {toml::node_type::time, "a time"},
      {toml::node_type::date_time, "a date-time"}};
  const std::string value = shown(n);
  return names.at(n.type()) + (value.empty() ? "" : " " + value);
}

[[noreturn]] void fail(const Origin& o, const std::string& key, const std::string& reason) {
  throw SceneError(o.file, o.line, key, reason);
}

namespace {

struct Bound {
  bool present = false, open = false;
  double value = 0;
  std::string text;
};

// "(0 s, 1 us]" -> its two bounds; an empty side is unbounded.
std::pair<Bound, Bound> interval(std::string_view spec) {
  const auto comma = spec.find(',');
  Bound lo, hi;
  lo.text = trim(spec.substr(1, comma - 1));
  hi.text = trim(spec.substr(comma + 1, spec.size() - comma - 2));
  lo.open = spec.front() == '(';
  hi.open = spec.back() == ')';
  for (Bound* b : {&lo, &hi})
    if ((b->present = !b->text.empty()))
      b->value = phys::parse_quantity_or_number(b->text).value_si;
  return {lo, hi};
}

// Empty if x is inside spec, else "> 0 m and <= 1e6 m".
std::string outside(double x, std::string_view spec) {
  const auto [lo, hi] = interval(spec);
  const bool ok = (!lo.present || (lo.open ? x > lo.value : x >= lo.value)) &&
                  (!hi.present || (hi.open ? x < hi.value : x <= hi.value));
  if (ok) return "";
  std::string r;
  if (lo.present) r = (lo.open ? "> " : ">= ") + lo.text;
  if (hi.present) r += (r.empty() ? "" : " and ") + std::string(hi.open ? "< " : "<= ") + hi.text;
  return r;
}

}  // namespace

std::vector<std::string> choices(std::string_view spec) {
  std::vector<std::string> out;
  for (std::size_t b = 0;;) {
    const auto e = spec.find('|', b);
    out.emplace_back(spec.substr(b, e - b));
    if (e == std::string_view::npos) return out;
    b = e + 1;
  }
}

Value convert(const Key& k, const toml::node& n, const Origin& o, const fs::path& base) {
  const auto bad = [&](const std::string& reason) { fail(o, k.name, reason); };
  Value v;
  switch (k.kind) {
    case Kind::quantity: {
      const std::string expected = fmt::format(
          "expected {} such as {}", phys::dimension_name(k.dim), phys::dimension_example(k.dim));
      if (n.is_integer() || n.is_floating_point()) {
        v.x = n.is_integer() ? static_cast<double>(n.as_integer()->get())
                             : n.as_floating_point()->get();
        if (!std::isfinite(v.x)) bad("not a finite number: " + shown(n));
        if (k.dim != D::dimensionless) bad("missing unit in " + shown(n) + "; " + expected);
      } else if (auto s = n.as_string()) {
        phys::Quantity q{};
        try {
          q = k.dim == D::dimensionless ? phys::parse_quantity_or_number(s->get())
                                        : phys::parse_quantity(s->get());
        } catch (const phys::UnitError& e) {
          bad(e.what() + ("; " + expected));
        }
        if (q.dim != k.dim)
          bad(fmt::format("{}, got {} {}", expected, phys::dimension_name(q.dim), shown(n)));
        v.x = q.value_si;
      } else {
        bad(expected + ", got " + described(n));
      }
      if (auto range = outside(v.x, k.spec); !range.empty())
        bad("must be " + range + ", got " + shown(n));
      return v;
    }
    case Kind::quantities:
      if (!n.is_array()) {
        Key one = k;
        one.kind = Kind::quantity;
        v.list.push_back(convert(one, n, o, base).x);
        return v;
      }
      [[fallthrough]];
    case Kind::quantity_list: {
      if (!n.is_array())
        bad("expected an array of quantities such as [\"0 ps\", \"20 ps\"], got " + described(n));
      Key element = k;
      element.kind = Kind::quantity;
      for (const toml::node& e : *n.as_array()) v.list.push_back(convert(element, e, o, base).x);
      return v;
    }
    case Kind::integer: {
      // An integral number in any notation counts (shots = 1e6, 1.0e3): TOML
      // reads those as floats, and they hold the integer exactly.
      const auto f = n.as_floating_point();
      // A --set integer beyond TOML's 64-bit range arrives as a string.
      if (const auto str = n.as_string()) {
        const std::string& t = str->get();
        const std::size_t plus = !t.empty() && t[0] == '+';
        std::int64_t ignored = 0;
        const auto [end, ec] = std::from_chars(t.data() + plus, t.data() + t.size(), ignored);
        if (ec == std::errc::result_out_of_range && end == t.data() + t.size()) {
          const std::string range = outside(t[0] == '-' ? -0x1p80 : 0x1p80, k.spec);
          bad(fmt::format("must be an integer {}, got {}",
                          range.empty() ? "within TOML's 64-bit range (<= 2^63 - 1 = "
                                          "9223372036854775807)"
                                        : range,
                          shown(n)));
        }
      }
      if (!n.is_integer() && !(f && std::isfinite(f->get()) && f->get() == std::floor(f->get())))
        bad("expected an integer, got " + described(n));
      const double x = f ? f->get() : static_cast<double>(n.as_integer()->get());
      if (auto range = outside(x, k.spec); !range.empty())
        bad("must be an integer " + range + ", got " + shown(n));
      if (f && !(std::fabs(x) < 0x1p63))
        bad("must be an integer within the 64-bit range, got " + shown(n));
      v.i = f ? static_cast<std::int64_t>(x) : n.as_integer()->get();
      return v;
    }
    case Kind::integer_list: {
      if (!n.is_array()) bad("expected an array of integers such as [0, 2], got " + described(n));
      Key element = k;
      element.kind = Kind::integer;
      for (const toml::node& e : *n.as_array()) v.ints.push_back(convert(element, e, o, base).i);
      return v;
    }
    case Kind::boolean: {
      if (!n.is_boolean()) bad("expected true or false, got " + described(n));
      v.i = n.as_boolean()->get();
      return v;
    }
    case Kind::choice: {
      const auto names = choices(k.spec);
      const std::string list = "'" + fmt::format("{}", fmt::join(names, "', '")) + "'";
      if (!n.is_string()) bad("expected one of " + list + ", got " + described(n));
      v.s = n.as_string()->get();
      const auto it = std::find(names.begin(), names.end(), v.s);
      if (it == names.end()) bad("must be one of " + list + ", got " + shown(n));
      return v;
    }
    case Kind::choice_list: {
      if (!n.is_array())
        bad(fmt::format("expected an array of names such as [\"{}\"], got {}",
                        choices(k.spec).front(), described(n)));
      Key element = k;
      element.kind = Kind::choice;
      for (const toml::node& e : *n.as_array()) {
        const std::string name = convert(element, e, o, base).s;
        if (std::find(v.names.begin(), v.names.end(), name) != v.names.end())
          bad("lists " + phys::quoted(name) + " twice");
        v.names.push_back(name);
      }
      return v;
    }
    case Kind::path: {
      if (!n.is_string()) bad("expected a file path string, got " + described(n));
      if (n.as_string()->get().empty()) bad("empty file path");
      const fs::path p = (base / n.as_string()->get()).lexically_normal();
      if (auto why = unreadable(p); !why.empty()) bad(why);
      v.s = p.string();
      return v;
    }
  }
  return v;
}

std::string canonical(const Key& k, const Value& v) {
  switch (k.kind) {
    case Kind::quantity: return phys::format_quantity(v.x, k.dim);
    case Kind::quantity_list:
    case Kind::quantities: {
      std::vector<std::string> items;
      for (double x : v.list) items.push_back("\"" + phys::format_quantity(x, k.dim) + "\"");
      return "[" + fmt::format("{}", fmt::join(items, ", ")) + "]";
    }
    case Kind::integer: return std::to_string(v.i);
    case Kind::integer_list: return fmt::format("[{}]", fmt::join(v.ints, ", "));
    case Kind::boolean: return v.i ? "true" : "false";
    case Kind::choice_list: {
      std::vector<std::string> items;
      for (const std::string& x : v.names) items.push_back("\"" + x + "\"");
      return "[" + fmt::format("{}", fmt::join(items, ", ")) + "]";
    }
    case Kind::choice:
    case Kind::path: return v.s;
  }
  return "";
}

toml::table value_table(const std::string& text) {
  try {
    toml::table t = toml::parse("v = " + text);
    if (t.size() == 1 && t.contains("v")) return t;
  } catch (const toml::parse_error&) {
  }
  toml::table t;
  t.insert("v", text);
  return t;
}

}  // namespace dtof::scene::detail

#include "physics/units.hpp"

#include <fmt/format.h>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <string_view>

#include "physics/constants.hpp"

namespace dtof::phys {
namespace {

struct Unit {
  std::string_view symbol;
  Dimension dim;
  bool prefixable;
  int prefix_power;  // 2 for m^2: the prefix is squared
  int exp10;         // decimal scale of the unit itself (% = -2)
};

constexpr Unit kUnits[] = {
    {"s", Dimension::time, true, 1, 0},
    {"m", Dimension::length, true, 1, 0},
    {"m^2", Dimension::area, true, 2, 0},
    {"J", Dimension::energy, true, 1, 0},
    {"W", Dimension::power, true, 1, 0},
    {"W/m^2", Dimension::irradiance, true, 1, 0},
    {"Hz", Dimension::frequency, true, 1, 0},
    {"cps", Dimension::frequency, true, 1, 0},
    {"/s", Dimension::frequency, false, 1, 0},
    {"rad", Dimension::angle, true, 1, 0},
    {"deg", Dimension::angle, false, 1, 0},  // scaled by pi/180 below
    {"%", Dimension::dimensionless, false, 1, -2},
};

constexpr std::pair<char, int> kPrefixes[] = {{'f', -15}, {'p', -12}, {'n', -9}, {'u', -6},
                                              {'m', -3},  {'c', -2},  {'k', 3},  {'M', 6},
                                              {'G', 9},   {'T', 12}};

std::string trim(std::string_view s) {
  std::size_t b = 0, e = s.size();
  while (b < e && std::isspace(static_cast<unsigned char>(s[b]))) ++b;
  while (e > b && std::isspace(static_cast<unsigned char>(s[e - 1]))) --e;
  return std::string(s.substr(b, e - b));
}

// Finds the unit; returns false if unknown. exp10 is the total decimal scale.
bool lookup_unit(std::string u, Dimension& dim, int& exp10, bool& is_deg) {
  // Both micro signs (U+00B5, U+03BC) mean 'u'.
  for (std::string_view mu : {"\xC2\xB5", "\xCE\xBC"})
    if (u.compare(0, mu.size(), mu) == 0) u = "u" + u.substr(mu.size());
  for (const Unit& unit : kUnits) {
    int prefix = 0;
    if (u != unit.symbol) {
      if (!unit.prefixable || u.size() != unit.symbol.size() + 1 ||
          u.compare(1, std::string::npos, unit.symbol) != 0)
        continue;
      bool found = false;
      for (auto [c, e] : kPrefixes)
        if (u[0] == c) prefix = e, found = true;
      if (!found) continue;
    }
    dim = unit.dim;
    exp10 = unit.exp10 + prefix * unit.prefix_power;
    is_deg = unit.symbol == "deg";
    return true;
  }
  return false;
}

Quantity parse(const std::string& raw, bool allow_bare) {
  const std::string text = trim(raw);
  if (text.empty()) throw UnitError("empty value");
  const auto quoted = [&] { return phys::quoted(text); };

  std::size_t i = 0;
  if (text[i] == '+' || text[i] == '-') ++i;
  {
    std::string head = text.substr(i, 3);
    for (char& c : head) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    if (head == "nan" || head == "inf") throw UnitError("not a finite number: " + quoted());
  }
  // Mantissa, then an optional exponent that is merged with the unit's scale
  // so that "250 ps" is converted with a single rounding (exactly 2.5e-10).
  std::size_t digits = 0;
  while (i < text.size() && std::isdigit(static_cast<unsigned char>(text[i]))) ++i, ++digits;
  if (i < text.size() && text[i] == '.') {
    ++i;
    while (i < text.size() && std::isdigit(static_cast<unsigned char>(text[i]))) ++i, ++digits;
  }
  if (digits == 0) throw UnitError("not a number: " + quoted());
  const std::size_t mantissa_end = i;
  long exponent = 0;
  if (i < text.size() && (text[i] == 'e' || text[i] == 'E')) {
    std::size_t j = i + 1;
    const bool negative = j < text.size() && text[j] == '-';
    if (j < text.size() && (text[j] == '+' || text[j] == '-')) ++j;
    if (j < text.size() && std::isdigit(static_cast<unsigned char>(text[j]))) {
      for (; j < text.size() && std::isdigit(static_cast<unsigned char>(text[j])); ++j)
        exponent = std::min(exponent * 10 + (text[j] - '0'), 100000L);  // saturate, overflows below
      if (negative) exponent = -exponent;
      i = j;
    }
  }
  const std::string unit = trim(std::string_view(text).substr(i));

  Dimension dim = Dimension::dimensionless;
  int unit_exp = 0;
  bool is_deg = false;
  if (unit.empty()) {
    if (!allow_bare) throw UnitError("missing unit in " + quoted());
  } else if (!lookup_unit(unit, dim, unit_exp, is_deg)) {
    throw UnitError("unknown unit " + phys::quoted(unit) + " in " + quoted());
  }

  const std::size_t sign_skip = text[0] == '+' ? 1 : 0;
  const std::string normalized =
      text.substr(sign_skip, mantissa_end - sign_skip) + "e" + std::to_string(exponent + unit_exp);
  double value = 0;
  const auto [end, ec] =
      std::from_chars(normalized.data(), normalized.data() + normalized.size(), value);
  // Too small rounds to 0 (or a subnormal) as TOML's bare 1e-400 does; too large is inf, refused
  // below.
  if (ec == std::errc::result_out_of_range)
    value = std::strtod(normalized.c_str(), nullptr);  // the C locale: '.' is the decimal point
  else if (ec != std::errc() || end != normalized.data() + normalized.size())
    throw UnitError("not a number: " + quoted());
  if (is_deg) value = value * kPi / 180.0;
  if (!std::isfinite(value)) throw UnitError("number out of range: " + quoted());
  return {value, dim};
}

}  // namespace

Quantity parse_quantity(const std::string& text) { return parse(text, false); }
Quantity parse_quantity_or_number(const std::string& text) { return parse(text, true); }

namespace {

// The text with control, C1 and bidi characters and invalid UTF-8 escaped, cut
// after max_chars characters ("..." then marks the cut).
std::string escape(std::string_view text, std::size_t max_chars, bool* cut = nullptr) {
  std::string out;
  std::size_t i = 0, chars = 0;
  for (; i < text.size() && chars < max_chars; ++chars) {
    const auto c = static_cast<unsigned char>(text[i]);
    // Length and code point of a well-formed UTF-8 sequence; 0: not one.
    std::size_t len = c < 0x80         ? 1
                      : (c >> 5) == 6  ? 2
                      : (c >> 4) == 14 ? 3
                      : (c >> 3) == 30 ? 4
                                       : 0;
    std::uint32_t cp = len == 1 ? c : len == 2 ? c & 0x1f : len == 3 ? c & 0x0f : c & 0x07;
    for (std::size_t k = 1; k < len; ++k) {
      const auto d = i + k < text.size() ? static_cast<unsigned char>(text[i + k]) : 0;
      if ((d >> 6) != 2) {
        len = 0;
        break;
      }
      cp = cp << 6 | (d & 0x3f);
    }
    if (len == 0) {  // invalid UTF-8: the byte
      out += fmt::format("\\x{:02x}", c);
      ++i;
      continue;
    }
    const bool control = cp < 0x20 || cp == 0x7f || (cp >= 0x80 && cp < 0xa0);
    const bool bidi = cp == 0x061c || cp == 0x200e || cp == 0x200f ||
                      (cp >= 0x202a && cp <= 0x202e) || (cp >= 0x2066 && cp <= 0x2069);
    if (control && cp < 0x80) out += fmt::format("\\x{:02x}", cp);
    else if (control || bidi) out += fmt::format("\\u{:04x}", cp);
    else out.append(text.substr(i, len));
    i += len;
  }
  if (i < text.size()) out += "...";
  if (cut) *cut = i < text.size();
  return out;
}

}  // namespace

std::string quoted(std::string_view text, std::size_t max_chars) {
  bool cut = false;
  std::string out = "'" + escape(text, max_chars, &cut) + "'";
  if (cut) out += fmt::format(" ({} bytes in all)", text.size());
  return out;
}

std::string printable(std::string_view text, std::size_t max_chars) {
  return escape(text, max_chars);
}

std::string format_quantity(double si, Dimension dim) {
  if (dim == Dimension::dimensionless) return fmt::format("{}", si);
  return fmt::format("{} {}", si, si_unit(dim));
}

const char* dimension_name(Dimension dim) {
  switch (dim) {
    case Dimension::length: return "a length";
    case Dimension::area: return "an area";
    case Dimension::time: return "a time";
    case Dimension::energy: return "an energy";
    case Dimension::power: return "a power";
    case Dimension::angle: return "an angle";
    case Dimension::frequency: return "a frequency";
    case Dimension::irradiance: return "an irradiance";
    case Dimension::dimensionless: return "a number";
  }
  return "?";
}

const char* dimension_example(Dimension dim) {
  switch (dim) {
    case Dimension::length: return "\"1.9 m\"";
    case Dimension::area: return "\"3600 um^2\"";
    case Dimension::time: return "\"250 ps\"";
    case Dimension::energy: return "\"6.2 pJ\"";
    case Dimension::power: return "\"10 mW\"";
    case Dimension::angle: return "\"1.7 deg\"";
    case Dimension::frequency: return "\"6.8 kHz\"";
    case Dimension::irradiance: return "\"6.9 W/m^2\"";
    case Dimension::dimensionless: return "0.25 or \"25 %\"";
  }
  return "?";
}

const char* si_unit(Dimension dim) {
  switch (dim) {
    case Dimension::length: return "m";
    case Dimension::area: return "m^2";
    case Dimension::time: return "s";
    case Dimension::energy: return "J";
    case Dimension::power: return "W";
    case Dimension::angle: return "rad";
    case Dimension::frequency: return "Hz";
    case Dimension::irradiance: return "W/m^2";
    case Dimension::dimensionless: return "";
  }
  return "?";
}

}  // namespace dtof::phys

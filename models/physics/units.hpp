// Quantity strings with units ("250 ps", "6.9 W/m^2") to SI values and back.
#pragma once

#include <stdexcept>
#include <string>
#include <string_view>

namespace dtof::phys {

enum class Dimension {
  length,
  area,
  time,
  energy,
  power,
  angle,
  frequency,
  irradiance,
  dimensionless
};

struct Quantity {
  double value_si;
  Dimension dim;
};

class UnitError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// "NUMBER [whitespace] UNIT". Units: s, J, W, m, Hz, cps with SI prefixes
// f p n u µ m c k M G T; m^2 (prefix squared); W/m^2 (prefix on W); rad, mrad,
// urad, deg; /s (= Hz); % (= 0.01). Throws UnitError: "missing unit in '1.9'",
// "unknown unit 'pz' in '3 pz'", "not a number: 'x m'", "not a finite number: 'nan m'",
// "number out of range: '1e400 m'", "empty value". A number too small for a
// double ("1e-400 s") rounds to 0 (or the nearest subnormal), as TOML's 1e-400 does.
Quantity parse_quantity(const std::string& text);

// As parse_quantity, but a bare number ("0.25") is accepted as dimensionless.
Quantity parse_quantity_or_number(const std::string& text);

// Canonical text in the SI base unit, shortest round-trip digits: "1.9 m",
// "2.5e-10 s", "0.25" (dimensionless has no unit). parse_quantity_or_number reads it back exactly.
std::string format_quantity(double si, Dimension dim);

// User text for a message, quoted: 'text'. Control, C1 and bidi characters
// and invalid UTF-8 are escaped (\x1b, \u202e) so that the terminal shows
// what was given; beyond max_chars characters the text is cut: '<max_chars
// characters>...' (N bytes in all). Paths get 4096 (PATH_MAX), so they are never cut.
std::string quoted(std::string_view text, std::size_t max_chars = 80);
// The same escaping without the quotes, for a whole message that embeds user
// text (a parser's): cut after max_chars characters with "...".
std::string printable(std::string_view text, std::size_t max_chars = 400);

const char* dimension_name(Dimension dim);     // "a length", "an area", ..., "a number"
const char* dimension_example(Dimension dim);  // "\"1.9 m\"", ..., "0.25 or \"25 %\"" (TOML text)
const char* si_unit(Dimension dim);            // "m", "m^2", ..., "" for dimensionless

}  // namespace dtof::phys

#include "scene/scene.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <deque>
#include <filesystem>
#include <fmt/format.h>
#include <fmt/ranges.h>
#include <fstream>
#include <sstream>
#include <string_view>

#include "physics/budget.hpp"
#include "physics/units.hpp"
#include "scene/sha256.hpp"
#include "scene/toml.hpp"

namespace dtof::scene {
namespace {

namespace fs = std::filesystem;
using phys::Dimension;

// ---------------------------------------------------------------- schema ----

enum class Kind { quantity, quantity_list, integer, boolean, choice, path };

struct Value {
  double x = 0;        // quantity, SI
  std::vector<double> list;  // quantity_list, SI
  std::int64_t i = 0;  // integer, boolean (0 or 1), or index of a choice
  std::string s;       // choice name, resolved path
};
using V = const Value&;
using Setter = void (*)(Scene&, V);

// Keys of one group with different `alt` exclude each other; the group text is the hint.
constexpr const char* kPulse = "a pulse is either a shape with a fwhm or a file";
constexpr const char* kTdcLinearity =
    "give at most one of tdc.dnl_even_odd, tdc.dnl_file and tdc.inl_file";
constexpr const char* kBackground =
    "give at most one of background.irradiance, background.rate and background.solar";

struct Key {
  const char* name;
  Kind kind;
  Dimension dim;     // quantity
  const char* spec;  // quantity, integer: interval "(0 m, 1e6 m]"; choice: "a|b" in enum order
  const char* def;   // default, written like a --set value; nullptr: absent unless given
  Setter set;
  const char* group = nullptr;
  int alt = 0;
  const char* needs = nullptr;  // only valid (and defaulted) together with this key
};

using D = Dimension;
constexpr Kind Bool = Kind::boolean;
constexpr Kind Qty = Kind::quantity, QtyList = Kind::quantity_list, Int = Kind::integer, Choice = Kind::choice, Path = Kind::path;
constexpr D N = D::dimensionless;  // for keys that are not quantities

const std::vector<Key>& schema() {
  static const std::vector<Key> keys = {
      {"emitter.wavelength", Qty, D::length, "[100 nm, 20 um]", "405 nm",
       [](Scene& s, V v) { s.emitter.wavelength_m = v.x; }},
      {"emitter.pulse_energy", Qty, D::energy, "(0 J, 1 J]", "6.2 pJ",
       [](Scene& s, V v) { s.emitter.pulse_energy_j = v.x; }},
      {"emitter.pulse.shape", Choice, N, "gaussian|rectangular", "gaussian",
       [](Scene& s, V v) { s.emitter.pulse.shape = static_cast<PulseShape>(v.i); }, kPulse, 0},
      {"emitter.pulse.fwhm", Qty, D::time, "(0 s, 1 us]", "250 ps",
       [](Scene& s, V v) { s.emitter.pulse.fwhm_s = v.x; }, kPulse, 0},
      {"emitter.pulse.file", Path, N, "", nullptr,
       [](Scene& s, V v) {
         s.emitter.pulse.shape = PulseShape::file;
         s.emitter.pulse.file = v.s;
       },
       kPulse, 1},
      {"emitter.divergence", Qty, D::angle, "(0 deg, 180 deg)", "1.7 deg",
       [](Scene& s, V v) { s.emitter.divergence_rad = v.x; }},
      {"emitter.spot", Choice, N, "circular|square", "circular",
       [](Scene& s, V v) { s.emitter.spot = static_cast<SpotShape>(v.i); }},
      {"emitter.repetition_period", Qty, D::time, "(0 s, )", "10 us",
       [](Scene& s, V v) { s.emitter.repetition_period_s = v.x; }},
      {"emitter.sampling_bin", Qty, D::time, "[0 s, 1 ns]", "0 s",
       [](Scene& s, V v) { s.emitter.sampling_bin_s = v.x; }},
      {"optics.focal_length", Qty, D::length, "(0 m, )", "6 mm",
       [](Scene& s, V v) { s.optics.focal_length_m = v.x; }},
      {"optics.aperture_diameter", Qty, D::length, "(0 m, )", "5 mm",
       [](Scene& s, V v) { s.optics.aperture_diameter_m = v.x; }},
      {"optics.transmittance", Qty, N, "[0, 1]", "66 %",
       [](Scene& s, V v) { s.optics.transmittance = v.x; }},
      // No default: it follows emitter.wavelength (see load_scene).
      {"optics.filter_center", Qty, D::length, "[100 nm, 20 um]", nullptr,
       [](Scene& s, V v) { s.optics.filter_center_m = v.x; }},
      {"optics.filter_fwhm", Qty, D::length, "(0 m, )", "10 nm",
       [](Scene& s, V v) { s.optics.filter_fwhm_m = v.x; }},
      {"target.distance", Qty, D::length, "(0 m, 1e6 m]", "1.9 m",
       [](Scene& s, V v) { s.target.distance_m = v.x; }},
      {"target.reflectivity", Qty, N, "[0, 1]", "75 %",
       [](Scene& s, V v) { s.target.reflectivity = v.x; }},
      {"target.attenuation", Qty, N, "[1, 1e30]", nullptr,
       [](Scene& s, V v) { s.target.attenuation = v.x; }},
      {"background.irradiance", Qty, D::irradiance, "[0 W/m^2, )", nullptr,
       [](Scene& s, V v) {
         s.background.kind = BackgroundKind::irradiance;
         s.background.irradiance_w_m2 = v.x;
       },
       kBackground, 0},
      {"background.rate", Qty, D::frequency, "[0 Hz, )", nullptr,
       [](Scene& s, V v) {
         s.background.kind = BackgroundKind::rate;
         s.background.rate_hz = v.x;
       },
       kBackground, 1},
      {"background.solar", Choice, N, "extraterrestrial|global|direct", nullptr,
       [](Scene& s, V v) {
         s.background.kind = BackgroundKind::solar;
         s.background.solar = static_cast<SolarColumn>(v.i);
       },
       kBackground, 2},
      {"background.solar_scale", Qty, N, "[0, )", "1",
       [](Scene& s, V v) { s.background.solar_scale = v.x; }, kBackground, 2, "background.solar"},
      {"background.spectrum", Path, N, "", DTOFSIM_DATA_DIR "/spectra/astm_g173.csv",
       [](Scene& s, V v) { s.background.spectrum_file = v.s; }, kBackground, 2, "background.solar"},
      {"pixel.area", Qty, D::area, "(0 m^2, )", "3600 um^2",
       [](Scene& s, V v) { s.pixel.area_m2 = v.x; }},
      {"pixel.fill_factor", Qty, N, "(0, 1]", "26.5 %",
       [](Scene& s, V v) { s.pixel.fill_factor = v.x; }},
      {"pixel.spads", Int, N, "[1, 4096]", "8",
       [](Scene& s, V v) { s.pixel.spads = static_cast<int>(v.i); }},
      {"pixel.pdp", Qty, N, "[0, 1]", "25 %", [](Scene& s, V v) { s.pixel.pdp = v.x; }},
      {"pixel.dcr", Qty, D::frequency, "[0 Hz, )", "6.8 kHz",
       [](Scene& s, V v) { s.pixel.dcr_hz = v.x; }},
      {"pixel.dead_time", Qty, D::time, "[0 s, 1 ms]", "15 ns",
       [](Scene& s, V v) { s.pixel.dead_time_s = v.x; }},
      {"pixel.quenching", Choice, N, "active|passive", "active",
       [](Scene& s, V v) { s.pixel.quenching = static_cast<Quenching>(v.i); }},
      {"pixel.start_state", Choice, N, "stationary|offset_trick|synchronous", "stationary",
       [](Scene& s, V v) { s.pixel.start_state = static_cast<StartState>(v.i); }},
      {"tdc.lsb", Qty, D::time, "[1 fs, 1 us]", "250 ps", [](Scene& s, V v) { s.tdc.lsb_s = v.x; }},
      {"tdc.bits", Int, N, "[1, 24]", "8",
       [](Scene& s, V v) { s.tdc.bits = static_cast<int>(v.i); }},
      {"tdc.jitter_fwhm", Qty, D::time, "[0 s, 1 ms]", "0 s",
       [](Scene& s, V v) { s.tdc.jitter_fwhm_s = v.x; }},
      {"tdc.dnl_even_odd", Qty, N, "[-0.999999, 0.999999]", "0",
       [](Scene& s, V v) { s.tdc.dnl_even_odd = v.x; }, kTdcLinearity, 0},
      {"tdc.dnl_file", Path, N, "", nullptr, [](Scene& s, V v) { s.tdc.dnl_file = v.s; },
       kTdcLinearity, 1},
      {"tdc.inl_file", Path, N, "", nullptr, [](Scene& s, V v) { s.tdc.inl_file = v.s; },
       kTdcLinearity, 2},
      {"or_tree.pulse_width", Qty, D::time, "[1 fs, 1 us]", "1 ps",
       [](Scene& s, V v) { s.or_tree.pulse_width_s = v.x; }},
      {"or_tree.min_pulse", Qty, D::time, "[0 s, 1 us]", "0 s",
       [](Scene& s, V v) { s.or_tree.min_pulse_s = v.x; }},
      {"or_tree.min_gap", Qty, D::time, "[0 s, 1 us]", "0 s",
       [](Scene& s, V v) { s.or_tree.min_gap_s = v.x; }},
      {"or_tree.skew", QtyList, D::time, "[0 s, 1 us]", "[]",
       [](Scene& s, V v) { s.or_tree.skew_s = v.list; }},
      {"coincidence.photons", Int, N, "[1, 4096]", "1",
       [](Scene& s, V v) { s.coincidence.photons = static_cast<int>(v.i); }},
      {"coincidence.window", Qty, D::time, "[0 s, 1 ms]", "2.3 ns",
       [](Scene& s, V v) { s.coincidence.window_s = v.x; }},
      {"coincidence.timestamp", Choice, N, "first|last", "first",
       [](Scene& s, V v) { s.coincidence.timestamp = static_cast<Timestamp>(v.i); }},
      {"readout.estimator", Choice, N, "peak|centroid|matched_filter|mean_timestamp|all", "all",
       [](Scene& s, V v) { s.readout.estimator = v.s; }},
      {"readout.pileup_correction", Bool, N, "", "false",
       [](Scene& s, V v) { s.readout.pileup_correction = v.i != 0; }},
      {"readout.calibration_offset", Qty, D::length, "[-1e6 m, 1e6 m]", "0 m",
       [](Scene& s, V v) { s.readout.calibration_offset_m = v.x; }},
      {"readout.required_precision", Qty, D::length, "(0 m, 1e6 m]", "1 cm",
       [](Scene& s, V v) { s.readout.required_precision_m = v.x; }},
      {"readout.blind_bin_width", Qty, D::length, "[0 m, 1e6 m]", "0 m",
       [](Scene& s, V v) { s.readout.blind_bin_width_m = v.x; }},
      {"readout.window_sigmas", Qty, N, "(0, 100]", "4",
       [](Scene& s, V v) { s.readout.window_sigmas = v.x; }},
      {"acquisition.shots", Int, N, "[1, 1e12]", "1000",
       [](Scene& s, V v) { s.acquisition.shots = static_cast<std::uint64_t>(v.i); }},
      {"acquisition.measurements", Int, N, "[1, )", "1",
       [](Scene& s, V v) { s.acquisition.measurements = static_cast<std::uint64_t>(v.i); }},
      {"acquisition.seed", Int, N, "[0, )", "1",
       [](Scene& s, V v) { s.acquisition.seed = static_cast<std::uint64_t>(v.i); }},
  };
  return keys;
}

const Key* find_key(std::string_view name) {
  for (const Key& k : schema())
    if (name == k.name) return &k;
  return nullptr;
}

// Every proper prefix of a key: "emitter", "emitter.pulse", ...
const std::vector<std::string>& tables() {
  static const std::vector<std::string> t = [] {
    std::vector<std::string> out;
    for (const Key& k : schema()) {
      const std::string name = k.name;
      for (auto dot = name.find('.'); dot != std::string::npos; dot = name.find('.', dot + 1))
        if (std::find(out.begin(), out.end(), name.substr(0, dot)) == out.end())
          out.push_back(name.substr(0, dot));
    }
    return out;
  }();
  return t;
}

bool is_table(const std::string& name) {
  return std::find(tables().begin(), tables().end(), name) != tables().end();
}

// ---------------------------------------------------------------- helpers ---

std::string trim(std::string_view s) {
  const auto b = s.find_first_not_of(" \t\r\n");
  if (b == std::string_view::npos) return "";
  return std::string(s.substr(b, s.find_last_not_of(" \t\r\n") - b + 1));
}

std::size_t edit_distance(std::string_view a, std::string_view b) {
  std::vector<std::size_t> row(b.size() + 1);
  for (std::size_t j = 0; j <= b.size(); ++j) row[j] = j;
  for (std::size_t i = 1; i <= a.size(); ++i) {
    std::size_t diag = row[0];
    row[0] = i;
    for (std::size_t j = 1; j <= b.size(); ++j) {
      const std::size_t up = row[j];
      row[j] = std::min({row[j] + 1, row[j - 1] + 1, diag + (a[i - 1] != b[j - 1])});
      diag = up;
    }
  }
  return row[b.size()];
}

std::string_view leaf(std::string_view name) {
  const auto dot = name.rfind('.');
  return dot == std::string_view::npos ? name : name.substr(dot + 1);
}

// Closest candidate, or "" if none is plausibly meant. The same last component
// in another table ("distance" -> "target.distance") counts as close.
std::string nearest(const std::string& name, const std::vector<std::string>& candidates) {
  // No key is near one this long, and the distance costs its length times each key's.
  if (name.size() > 64) return "";
  std::string best;
  std::size_t best_d = std::max<std::size_t>(1, (leaf(name).size() + 2) / 3) + 1;
  for (const std::string& c : candidates) {
    std::size_t d = edit_distance(name, c);
    if (leaf(c) == leaf(name)) d = std::min<std::size_t>(d, 1);
    if (d < best_d) best = c, best_d = d;
  }
  return best;
}

std::string unknown(const std::string& name, bool as_table) {
  std::vector<std::string> keys;
  for (const Key& k : schema()) keys.push_back(k.name);
  const std::string guess = nearest(name, as_table ? tables() : keys);
  std::string msg = fmt::format("unknown {} {}", as_table ? "table" : "key", phys::quoted(name));
  if (!guess.empty()) return msg + " (did you mean '" + guess + "'?)";
  // No close match: list the keys of its table, or the top-level tables.
  const auto dot = name.rfind('.');
  const std::string section = dot == std::string::npos ? "" : name.substr(0, dot);
  const bool in_table = is_table(section);
  std::vector<std::string> valid;
  for (const std::string& k : in_table ? keys : tables())
    if (in_table ? k.rfind(section + ".", 0) == 0 : k.find('.') == std::string::npos)
      valid.push_back(k);
  return msg + fmt::format(" (valid: {})", fmt::join(valid, ", "));
}

// A value as the user wrote it, for messages: 'text', 3, 2.5, true.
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

// Type and value: "a string '8'", "a floating-point number 2.5", "a table".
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

// Where a value came from.
struct Origin {
  std::string file;
  int line = 0;
  bool from_set = false;  // --set: relative paths resolve against the working directory
  bool is_default = false;
};

[[noreturn]] void fail(const Origin& o, const std::string& key, const std::string& reason) {
  throw SceneError(o.file, o.line, key, reason);
}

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

std::vector<std::string> choices(std::string_view spec) {
  std::vector<std::string> out;
  for (std::size_t b = 0;;) {
    const auto e = spec.find('|', b);
    out.emplace_back(spec.substr(b, e - b));
    if (e == std::string_view::npos) return out;
    b = e + 1;
  }
}

// Paths are escaped but not cut (4096 is PATH_MAX on Linux).
std::string quoted_path(const fs::path& p) { return phys::quoted(p.string(), 4096); }

// Empty if the file can be read, else why not.
std::string unreadable(const fs::path& p) {
  std::error_code ec;
  if (!fs::exists(p, ec)) return "file not found: " + quoted_path(p);
  if (fs::is_directory(p, ec)) return "is a directory: " + quoted_path(p);
  if (!std::ifstream(p)) return "cannot read file: " + quoted_path(p);
  return "";
}

// Input files are read whole but bounded, so that a device ("/dev/zero") or a
// runaway file fails with a message instead of exhausting memory. Pipes
// (`dtofsim run <(...)`) still work.
constexpr std::size_t kMaxFileBytes = std::size_t{64} << 20;

// The file's text into `text`; empty, or why not.
std::string read_bounded(const fs::path& p, std::string& text) {
  std::ifstream in(p, std::ios::binary);
  if (!in) return "cannot read file: " + quoted_path(p);
  text.clear();
  char buf[1 << 16];
  while (in.read(buf, sizeof buf) || in.gcount() > 0) {
    text.append(buf, static_cast<std::size_t>(in.gcount()));
    if (text.size() > kMaxFileBytes)
      return fmt::format("file larger than {} MiB: {}", kMaxFileBytes >> 20, quoted_path(p));
  }
  if (in.bad()) return "cannot read file: " + quoted_path(p);
  return "";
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
    case Kind::quantity_list: {
      if (!n.is_array()) bad("expected an array of quantities such as [\"0 ps\", \"20 ps\"], got " + described(n));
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
      v.i = it - names.begin();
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
    case Kind::quantity_list: {
      std::vector<std::string> items;
      for (double x : v.list) items.push_back("\"" + phys::format_quantity(x, k.dim) + "\"");
      return "[" + fmt::format("{}", fmt::join(items, ", ")) + "]";
    }
    case Kind::integer: return std::to_string(v.i);
    case Kind::boolean: return v.i ? "true" : "false";
    case Kind::choice:
    case Kind::path: return v.s;
  }
  return "";
}

// A --set value or a default: TOML value text, else the raw text as a string.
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

struct Entry {
  const toml::node* node;
  Origin origin;
  std::string raw = {};  // a one-key --set: the value text as given
};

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
  return {text, o.from_set ? "--set" : o.file + (o.line > 0 ? ":" + std::to_string(o.line) : "")};
}
using Entries = std::map<std::string, Entry>;

int line_of(const toml::key& k, const toml::node& n) {
  const auto line = k.source().begin.line ? k.source().begin.line : n.source().begin.line;
  return static_cast<int>(line);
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
    } else {
      fail(o, "", unknown(name, node.is_table()));
    }
  }
}

bool conflicts(const Key& a, const Key& b) {
  return a.group && b.group && std::string_view(a.group) == b.group && a.alt != b.alt;
}

// Strict number of a CSV field; "" or why not.
std::string csv_number(const std::string& field, double& x) {
  const char* b = field.data() + (field.size() > 1 && field[0] == '+');
  const auto [end, ec] = std::from_chars(b, field.data() + field.size(), x);
  if (ec != std::errc() || end != field.data() + field.size() || field.empty())
    return "not a number: " + phys::quoted(field);
  if (!std::isfinite(x)) return "not a finite number: " + phys::quoted(field);
  return "";
}

// Numeric CSV rows of `columns` fields: '#' comments and blank lines skipped, an
// optional header line first. Calls row(line, values); errors name file and line.
template <class Row>
void read_csv(const std::string& file, const char* key, std::size_t columns, const char* what,
              Row row) {
  const auto bad = [&](int line, const std::string& reason) {
    throw SceneError(file, line, key, reason);
  };
  std::string content, text;
  if (auto why = read_bounded(file, content); !why.empty()) bad(0, why);
  std::istringstream in(content);
  int lineno = 0;
  bool first = true;
  std::vector<double> values(columns);
  while (std::getline(in, text)) {
    ++lineno;
    const std::string line = trim(text);
    if (line.empty() || line[0] == '#') continue;
    std::vector<std::string> cols;
    for (std::size_t b = 0;;) {
      const auto e = line.find(',', b);
      cols.push_back(trim(std::string_view(line).substr(b, e - b)));
      if (e == std::string::npos) break;
      b = e + 1;
    }
    const bool header = first && !csv_number(cols[0], values[0]).empty();
    first = false;
    if (header) continue;
    if (cols.size() != columns)
      bad(lineno, fmt::format("expected {} columns ({}), got {}", columns, what, cols.size()));
    for (std::size_t c = 0; c < columns; ++c)
      if (auto why = csv_number(cols[c], values[c]); !why.empty()) bad(lineno, why);
    if (auto why = row(lineno, values); !why.empty()) bad(lineno, why);
  }
}

// The CSV of emitter.pulse.file: "time_s, power" rows.
void read_envelope(Pulse& pulse) {
  auto& t = pulse.file_time_s;
  auto& p = pulse.file_power;
  read_csv(pulse.file, "emitter.pulse.file", 2, "time in s, power",
           [&](int, const std::vector<double>& v) -> std::string {
             if (!t.empty() && !(v[0] > t.back()))
               return fmt::format("time must be strictly increasing, got {} s after {} s", v[0],
                                  t.back());
             if (v[1] < 0) return fmt::format("power must be >= 0, got {}", v[1]);
             t.push_back(v[0]);
             p.push_back(v[1]);
             return "";
           });
  const auto bad = [&](const std::string& reason) {
    throw SceneError(pulse.file, 0, "emitter.pulse.file", reason);
  };
  const std::size_t n = t.size();
  if (n < 2) bad(fmt::format("need at least 2 rows (time in s, power), got {}", n));
  // The envelope's moments are taken relative to its span, which must be a number.
  if (!std::isfinite(t.back() - t.front()))
    bad(fmt::format("the times span {} s to {} s, beyond the range of a double", t.front(), t.back()));
  double area = 0;
  for (std::size_t i = 1; i < n; ++i) area += 0.5 * (t[i] - t[i - 1]) * (p[i] + p[i - 1]);
  if (!std::isfinite(area)) bad("the total power (time x power) is beyond the range of a double");
  if (!(area > 0)) bad("zero total power (the envelope has no area)");
}

// A per-code TDC table: "code, value in LSB" for every code 0 .. codes-1 in
// order; lines[k] is the line of code k.
std::vector<double> read_code_table(const std::string& file, const char* key, std::int64_t codes,
                                    std::vector<int>& lines) {
  std::vector<double> out;
  const bool dnl = std::string_view(key) == "tdc.dnl_file";
  read_csv(file, key, 2, "code, value in LSB", [&](int line, const std::vector<double>& v) -> std::string {
    if (v[0] != static_cast<double>(out.size()))
      return fmt::format("expected code {}, got {}", out.size(), v[0]);
    if (static_cast<std::int64_t>(out.size()) >= codes)
      return fmt::format("more rows than the {} codes of tdc.bits", codes);
    if (dnl && !(v[1] > -1)) return fmt::format("a DNL must be > -1 LSB, got {}", v[1]);
    out.push_back(v[1]);
    lines.push_back(line);
    return "";
  });
  if (static_cast<std::int64_t>(out.size()) != codes)
    throw SceneError(file, 0, key,
                     fmt::format("{} rows for the {} codes of tdc.bits", out.size(), codes));
  return out;
}

// The narrowest code a TDC table may give (LSB): edges then stay strictly
// increasing in double arithmetic up to 2^24 codes (spacing 4e-9 LSB there).
// tdc.dnl_even_odd has the same bound in its range.
constexpr double kMinCodeLsb = 1e-6;

// Widths of the codes the TDC kernel derives from a DNL or INL table (same
// arithmetic as pixel::edges_from_dnl / edges_from_inl).
std::vector<double> code_widths(const Tdc& tdc) {
  std::vector<double> w;
  if (!tdc.dnl_lsb.empty()) {
    long double total = 0;
    for (double d : tdc.dnl_lsb) total += 1.0L + d;
    for (double d : tdc.dnl_lsb)
      w.push_back(static_cast<double>((1.0L + d) * (tdc.dnl_lsb.size() / total)));
  }
  const auto& inl = tdc.inl_lsb;
  for (std::size_t k = 0; k < inl.size(); ++k) {  // code 0 starts at 0, the last ends at codes
    const double lo = k == 0 ? 0.0 : static_cast<double>(k) + inl[k];
    const double hi = k + 1 == inl.size() ? static_cast<double>(k + 1) : static_cast<double>(k + 1) + inl[k + 1];
    w.push_back(hi - lo);
  }
  return w;
}

// Every code of a DNL or INL table at least kMinCodeLsb wide; the error names
// the line that makes the code too narrow.
void check_code_widths(const Tdc& tdc, const std::vector<int>& lines) {
  const std::vector<double> w = code_widths(tdc);
  const bool dnl = !tdc.dnl_lsb.empty();
  for (std::size_t k = 0; k < w.size(); ++k) {
    if (w[k] >= kMinCodeLsb) continue;
    const std::string rule = fmt::format("every code must be at least {} LSB wide", kMinCodeLsb);
    if (dnl) {
      // Narrow by itself, or squeezed when the table is scaled to the range by a wide code.
      std::string why = fmt::format("code {} would be {:.3g} LSB wide", k, w[k]);
      const auto widest = std::max_element(tdc.dnl_lsb.begin(), tdc.dnl_lsb.end()) - tdc.dnl_lsb.begin();
      if (1 + tdc.dnl_lsb[k] >= kMinCodeLsb)
        why += fmt::format(" once the table is scaled to span the {} codes, squeezed by code {} "
                           "(line {}) with DNL {}", w.size(), widest, lines[widest], tdc.dnl_lsb[widest]);
      throw SceneError(tdc.dnl_file, lines[k], "tdc.dnl_file", why + "; " + rule);
    }
    // Code k starts at its own INL row and ends at the next one (the last at the range end).
    const std::size_t row = k + 1 < w.size() ? k + 1 : k;
    throw SceneError(tdc.inl_file, lines[row], "tdc.inl_file",
                     fmt::format("code {} would be {:.3g} LSB wide; {}", k, w[k], rule));
  }
}

// In-range values can still overflow the power budget (seed Eq. 1-10) or
// divide by one that underflowed to 0: every derived quantity must be finite.
// Of the given keys whose default makes that quantity finite again, the one
// farthest from its default (in decades) is blamed; a key without a default
// is tried at 0 (its absence) and blamed only when no key with one helps.
void check_budget(const Scene& scene, const Entries& entries) {
  const auto finite_with = [&](const Key& k, double x, std::string_view name) {
    Scene trial = scene;
    Value v;
    v.x = x;
    k.set(trial, v);
    try {
      for (const auto& [n, y] : phys::compute_budget(trial).fields())
        if (name == n) return std::isfinite(y);
    } catch (const SceneError&) {  // e.g. a filter band off the spectrum: not this key
    }
    return false;
  };
  for (const auto& [name, x] : phys::compute_budget(scene).fields()) {
    if (std::isfinite(x)) continue;
    const Key* blamed = nullptr;
    double worst = -1;
    for (const Key& k : schema()) {
      const auto e = entries.find(k.name);
      if (k.kind != Kind::quantity || e == entries.end() || e->second.origin.is_default) continue;
      const double def = k.def ? convert(k, *value_table(k.def).get("v"), {}, {}).x : 0;
      if (!finite_with(k, def, name)) continue;
      const double given = convert(k, *e->second.node, e->second.origin, {}).x;
      const double decades = k.def ? std::fabs(std::log10(std::fabs(given) / std::fabs(def))) : -0.5;
      if (blamed == nullptr || !(decades <= worst)) blamed = &k, worst = decades;
    }
    const std::string what = fmt::format("the power budget (seed Eq. 1-10): {} = {}", name,
                                         std::isnan(x) ? "NaN" : "inf");
    if (!blamed) fail({scene.source}, "", "overflow in " + what);
    const Entry& e = entries.at(blamed->name);
    fail(e.origin, blamed->name, shown(*e.node) + " overflows " + what);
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
    : std::runtime_error(where(file_, line_, key_, reason_)),
      file(std::move(file_)),
      key(std::move(key_)),
      reason(std::move(reason_)),
      line(line_) {}

Override parse_override(const std::string& arg) {
  const auto eq = arg.find('=');
  if (eq == std::string::npos)
    throw SceneError("--set", 0, "", "expected KEY=VALUE, got " + phys::quoted(arg));
  Override o{trim(std::string_view(arg).substr(0, eq)), trim(std::string_view(arg).substr(eq + 1)), arg};
  if (o.key.empty())
    throw SceneError("--set", 0, "", "missing KEY in " + phys::quoted(arg) + " (expected KEY=VALUE)");
  return o;
}

std::vector<KeyDescription> describe_schema() {
  std::vector<KeyDescription> out;
  for (const Key& k : schema()) {
    std::string takes;
    switch (k.kind) {
      case Kind::quantity:
        takes = k.dim == D::dimensionless ? std::string("number ") + k.spec
                                          : fmt::format("{} {}", phys::dimension_name(k.dim), k.spec);
        break;
      case Kind::quantity_list: takes = fmt::format("array of {} {}", phys::dimension_name(k.dim), k.spec); break;
      case Kind::integer: takes = std::string("integer ") + k.spec; break;
      case Kind::boolean: takes = "true | false"; break;
      case Kind::choice: takes = fmt::format("{}", fmt::join(choices(k.spec), " | ")); break;
      case Kind::path: takes = "file path"; break;
    }
    if (k.group) takes += fmt::format(" ({})", k.group);
    if (k.needs) takes += fmt::format(" (only with {})", k.needs);
    out.push_back({k.name, takes, k.def ? k.def : "(none)"});
  }
  return out;
}

std::vector<std::string> schema_sections() {
  std::vector<std::string> out;
  for (const std::string& t : tables())
    if (t.find('.') == std::string::npos) out.push_back(t);
  return out;
}

std::vector<std::string> schema_keys() {
  std::vector<std::string> out;
  for (const Key& k : schema()) out.push_back(k.name);
  return out;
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
    } else {
      fail(o, "", unknown(ov.key, false));
    }
    put(given);
  }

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
    if (a.needs && !entries.count(a.needs))
      fail(ea->second.origin, a.name, std::string("only valid with ") + a.needs);
  }

  Scene scene;
  for (const auto& [name, e] : entries) scene.written[name] = as_written(e);
  for (const Override& ov : overrides)
    scene.sets.push_back(ov.given.empty() ? ov.key + "=" + ov.value : ov.given);
  for (const std::string& section : schema_sections()) {
    bool mentioned = doc.contains(section);
    for (const auto& [name, e] : entries) mentioned |= name.rfind(section + ".", 0) == 0;
    if (!mentioned) scene.defaulted_sections.push_back(section);
  }

  for (const Key& k : schema()) {
    if (!k.def || entries.count(k.name) || (k.needs && !entries.count(k.needs))) continue;
    bool excluded = false;
    for (const auto& [name, e] : entries) excluded |= conflicts(k, *find_key(name));
    if (excluded) continue;
    entries[k.name] = {owned.emplace_back(value_table(k.def)).get("v"), {path, 0, false, true}};
  }

  scene.source = path;
  scene.sha256 = sha256_hex(text);
  for (const Key& k : schema()) {
    const auto it = entries.find(k.name);
    std::string& resolved = scene.resolved[k.name];
    if (it == entries.end()) continue;
    const Origin& o = it->second.origin;
    const Value v = convert(k, *it->second.node, o, o.from_set ? fs::path() : scene_dir);
    k.set(scene, v);
    resolved = canonical(k, v);
  }
  if (!entries.count("optics.filter_center")) {
    scene.optics.filter_center_m = scene.emitter.wavelength_m;
    scene.resolved["optics.filter_center"] = scene.resolved["emitter.wavelength"];
  }

  // Every TDC code must fit in one repetition period.
  const Entry& period = entries.at("emitter.repetition_period");
  if (scene.emitter.repetition_period_s < scene.tdc.range_s() * (1 - 1e-12)) {
    fail(period.origin, "emitter.repetition_period",
         fmt::format("{} must be >= the TDC range tdc.lsb * 2^tdc.bits = {} * 2^{} = {}",
                     period.origin.is_default
                         ? "the default " + scene.resolved["emitter.repetition_period"]
                         : shown(*period.node),
                     scene.resolved["tdc.lsb"], scene.tdc.bits,
                     phys::format_quantity(scene.tdc.range_s(), Dimension::time)));
  }
  // The run length in shots must stay far from 64-bit wrap-around.
  if (static_cast<double>(scene.acquisition.shots) *
          static_cast<double>(scene.acquisition.measurements) > 1e12) {
    const Entry& m = entries.at("acquisition.measurements");
    fail(m.origin, "acquisition.measurements",
         fmt::format("acquisition.shots x acquisition.measurements must be <= 1e12, got {} x {}",
                     scene.acquisition.shots, scene.acquisition.measurements));
  }
  if (scene.emitter.pulse.shape == PulseShape::file) read_envelope(scene.emitter.pulse);
  const std::int64_t codes = std::int64_t{1} << scene.tdc.bits;
  std::vector<int> table_lines;
  if (!scene.tdc.dnl_file.empty())
    scene.tdc.dnl_lsb = read_code_table(scene.tdc.dnl_file, "tdc.dnl_file", codes, table_lines);
  if (!scene.tdc.inl_file.empty())
    scene.tdc.inl_lsb = read_code_table(scene.tdc.inl_file, "tdc.inl_file", codes, table_lines);
  check_code_widths(scene.tdc, table_lines);
  if (scene.pixel.start_state == StartState::offset_trick &&
      scene.pixel.quenching != Quenching::active)
    fail(entries.at("pixel.start_state").origin, "pixel.start_state",
         "the offset trick (seed Section 4.2) is defined for active quenching only");
  check_budget(scene, entries);
  // N coincident photons need N SPADs.
  if (scene.coincidence.photons > scene.pixel.spads) {
    const Entry& n = entries.at("coincidence.photons");
    fail(n.origin, "coincidence.photons",
         fmt::format("N = {} coincident photons needs at least N SPADs, pixel.spads = {}",
                     scene.coincidence.photons, scene.pixel.spads));
  }
  return scene;
}

}  // namespace dtof::scene

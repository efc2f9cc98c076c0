// An array's depth and reflectivity maps (docs/arrays.md): rows x columns
// values, from a CSV (one image row per line) or a 16-bit greyscale PNG.
#include <fmt/format.h>
#include <png.h>

#include <charconv>
#include <cmath>
#include <csetjmp>
#include <cstring>
#include <sstream>

#include "physics/units.hpp"
#include "scene/convert.hpp"
#include "scene/files.hpp"

namespace dtof::scene::detail {

namespace {

// A map read from its file, before its values are checked.
struct Map {
  int rows = 0, columns = 0;
  std::vector<double> values;  // row-major
  std::vector<int> lines;      // a CSV's line of each row (a PNG: none)
};

struct PngInput {
  const std::string* bytes;
  std::size_t pos = 0;
  char error[256] = "";
};

void read_bytes(png_structp png, png_bytep data, png_size_t n) {
  auto* in = static_cast<PngInput*>(png_get_io_ptr(png));
  if (n > in->bytes->size() - in->pos) png_error(png, "the file ends inside the image");
  std::memcpy(data, in->bytes->data() + in->pos, n);
  in->pos += n;
}

void keep_error(png_structp png, png_const_charp message) {
  auto* in = static_cast<PngInput*>(png_get_error_ptr(png));
  std::snprintf(in->error, sizeof in->error, "%s", message);
  png_longjmp(png, 1);
}

void ignore_warning(png_structp, png_const_charp) {}

// The samples of a PNG, big-endian 16-bit when depth is 16; false with
// in->error set when libpng fails. libpng reports errors by longjmp back
// here: this frame holds no C++ object.
bool decode_png(PngInput* in, png_uint_32* width, png_uint_32* height, int* depth, int* colour,
                std::vector<png_byte>* samples) {
  png_structp png = png_create_read_struct(PNG_LIBPNG_VER_STRING, in, keep_error, ignore_warning);
  if (!png) return false;
  png_infop info = png_create_info_struct(png);
  if (!info || setjmp(png_jmpbuf(png))) {
    png_destroy_read_struct(&png, &info, nullptr);
    return false;
  }
  png_set_read_fn(png, in, read_bytes);
  png_read_info(png, info);
  *width = png_get_image_width(png, info);
  *height = png_get_image_height(png, info);
  *depth = png_get_bit_depth(png, info);
  *colour = png_get_color_type(png, info);
  if (*depth == 16 && *colour == PNG_COLOR_TYPE_GRAY) {
    const std::size_t row_bytes = std::size_t{*width} * 2;
    samples->resize(row_bytes * *height);
    for (int pass = png_set_interlace_handling(png); pass > 0; --pass)
      for (png_uint_32 r = 0; r < *height; ++r)
        png_read_row(png, samples->data() + r * row_bytes, nullptr);
  }
  png_destroy_read_struct(&png, &info, nullptr);
  return true;
}

// The PNG's levels times `scale`.
Map png_map(const std::string& file, const char* key, const std::string& bytes, double scale) {
  PngInput in{&bytes};
  png_uint_32 width = 0, height = 0;
  int depth = 0, colour = 0;
  std::vector<png_byte> samples;
  if (!decode_png(&in, &width, &height, &depth, &colour, &samples))
    throw SceneError(file, 0, key, std::string("not a readable PNG: ") + in.error);
  if (depth != 16 || colour != PNG_COLOR_TYPE_GRAY)
    throw SceneError(file, 0, key,
                     fmt::format("a PNG map must be 16-bit greyscale, got {}-bit colour type {}",
                                 depth, colour));
  Map m{static_cast<int>(height), static_cast<int>(width), {}, {}};
  for (std::size_t i = 0; i + 1 < samples.size(); i += 2)
    m.values.push_back((samples[i] * 256.0 + samples[i + 1]) * scale);
  return m;
}

// One row of the image per line, values separated by commas; '#' comments
// and blank lines skipped.
Map csv_map(const std::string& file, const char* key, const std::string& text) {
  Map m;
  std::istringstream in(text);
  std::string line;
  for (int lineno = 1; std::getline(in, line); ++lineno) {
    const std::string row = trim(line);
    if (row.empty() || row[0] == '#') continue;
    int columns = 0;
    for (std::size_t b = 0;; ++columns) {
      const auto e = row.find(',', b);
      const std::string field = trim(std::string_view(row).substr(b, e - b));
      double x = 0;
      const char* first = field.data() + (field.size() > 1 && field[0] == '+');
      const auto [end, ec] = std::from_chars(first, field.data() + field.size(), x);
      if (field.empty() || ec != std::errc() || end != field.data() + field.size())
        throw SceneError(file, lineno, key,
                         fmt::format("row {}, column {}: not a number: {}", m.rows, columns,
                                     phys::quoted(field)));
      m.values.push_back(x);
      if (e == std::string::npos) break;
      b = e + 1;
    }
    ++columns;
    if (m.rows > 0 && columns != m.columns)
      throw SceneError(
          file, lineno, key,
          fmt::format("row {} has {} values, the rows before it {}", m.rows, columns, m.columns));
    m.columns = columns;
    m.lines.push_back(lineno);
    ++m.rows;
  }
  return m;
}

// The map of `key` (file `file`), checked against the array's shape and the
// values' range [min, max]; `png_scale`: the value of one PNG level (0: CSV only).
std::vector<double> read_map(const Scene& s, const std::string& file, const char* key,
                             double png_scale, double min, double max, const char* unit) {
  std::string bytes;
  if (auto why = unreadable(file); !why.empty()) throw SceneError(file, 0, key, why);
  if (auto why = read_bounded(file, bytes); !why.empty()) throw SceneError(file, 0, key, why);
  const bool png =
      bytes.size() >= 8 && png_sig_cmp(reinterpret_cast<png_const_bytep>(bytes.data()), 0, 8) == 0;
  if (png && png_scale == 0)
    throw SceneError(file, 0, key, "a PNG holds unsigned levels: give this map as a CSV");
  if (!png && s.written.count("target.depth_map_scale") && key == std::string("target.depth_map"))
    throw key_error(s, "target.depth_map_scale",
                    "only for a PNG depth map; " + quoted_path(file) + " is a CSV (metres)");
  Map m = png ? png_map(file, key, bytes, png_scale) : csv_map(file, key, bytes);
  if (m.rows != s.array.rows || m.columns != s.array.columns)
    throw SceneError(file, 0, key,
                     fmt::format("the map is {} x {} (rows x columns), the array {} x {} "
                                 "(array.rows x array.columns)",
                                 m.rows, m.columns, s.array.rows, s.array.columns));
  for (std::size_t i = 0; i < m.values.size(); ++i) {
    const double x = m.values[i];
    if (x >= min && x <= max) continue;
    const int row = static_cast<int>(i / static_cast<std::size_t>(m.columns));
    const int col = static_cast<int>(i % static_cast<std::size_t>(m.columns));
    throw SceneError(
        file, png ? 0 : m.lines[static_cast<std::size_t>(row)], key,
        fmt::format("row {}, column {}: {} is {}; a value must be in [{:g}, {:g}]{}", row, col,
                    std::isnan(x) ? std::string("NaN") : fmt::format("{:g}", x),
                    x < 0 && min == 0 ? "negative" : "out of range", min, max, unit));
  }
  return m.values;
}

}  // namespace

void read_maps(Scene& s) {
  Target& t = s.target;
  if (!t.depth_map_file.empty())
    t.depth_map_m = read_map(s, t.depth_map_file, "target.depth_map", t.depth_map_scale_m, 0, 1e6,
                             " m (0: no target)");
  if (!t.reflectivity_map_file.empty())
    t.reflectivity_map =
        read_map(s, t.reflectivity_map_file, "target.reflectivity_map", 1.0 / 65535.0, 0, 1, "");
  if (!s.array.tdc_skew_map_file.empty())
    s.array.tdc_skew_map_s =
        read_map(s, s.array.tdc_skew_map_file, "array.tdc_skew_map", 0, -1e-6, 1e-6, " s");
}

}  // namespace dtof::scene::detail

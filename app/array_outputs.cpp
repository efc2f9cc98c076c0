#include "array_outputs.hpp"

#include "altimeter.hpp"

#include <fmt/format.h>
#include <hdf5.h>
#include <png.h>

#include <algorithm>
#include <cmath>
#include <csetjmp>
#include <limits>
#include <map>
#include <stdexcept>

namespace dtof::tb {

namespace {

const EstimatorResult* estimator_of(const PixelResult& p, const std::string& name) {
  for (const EstimatorResult& e : p.run.readout)
    if (e.name == name) return &e;
  return nullptr;
}

// A figure as a CSV cell: empty where the data cannot give it.
std::string cell(double x, bool defined) { return defined ? fmt::format("{:.9g}", x) : ""; }

std::string pixels_csv(const scene::Scene& s, const ArrayResult& a) {
  std::vector<std::string> names;
  if (!a.pixels.empty())
    for (const EstimatorResult& e : a.pixels.front().run.readout) names.push_back(e.name);
  std::string out =
      "row,col,index,range_m,reflectivity,illumination,signal_detections_per_pulse,dcr_hz,"
      "tdc_skew_s,detected_fraction,detected_fraction_stderr,counts";
  for (const std::string& n : names)
    out += fmt::format(
        ",{0}_distance_m,{0}_distance_stderr_m,{0}_precision_m,{0}_precision_stderr_m", n);
  out += "\n";
  for (const PixelResult& p : a.pixels) {
    const RunResult& r = p.run;
    out += fmt::format(
        "{},{},{},{:.9g},{:.9g},{:.9g},{:.9g},{:.9g},{:.9g},{},{},{}", p.pixel.row, p.pixel.col,
        p.pixel.index, p.pixel.range_m, p.pixel.reflectivity, p.pixel.illumination,
        r.budget.signal_detections_per_pulse, r.budget.dark_count_rate_hz / r.budget.spads,
        p.pixel.tdc_skew_s, cell(r.detected_fraction.value, r.detected_fraction.has_value()),
        cell(r.detected_fraction.stderr, r.detected_fraction.has_stderr()), r.tdc_codes);
    for (const std::string& n : names) {
      const readout::Assessment& x = estimator_of(p, n)->assessment;
      out += fmt::format(",{},{},{},{}", cell(x.mean_m.value, x.mean_m.has_value()),
                         cell(x.mean_m.stderr, x.mean_m.has_stderr()),
                         cell(x.precision_m.value, x.precision_m.has_value()),
                         cell(x.precision_m.stderr, x.precision_m.has_stderr()));
    }
    out += "\n";
  }
  (void)s;
  return out;
}

// The smallest power of ten (in the unit) that fits `max` into 65535 levels.
double level_scale(double max, double smallest) {
  double scale = smallest;
  while (max / scale > 65535.0) scale *= 10.0;
  return scale;
}

std::uint16_t level(double x, double scale) {
  return static_cast<std::uint16_t>(std::clamp(std::round(x / scale), 0.0, 65535.0));
}

std::string depth_png(const scene::Scene& s, const ArrayResult& a) {
  double max = 0;
  for (const PixelResult& p : a.pixels) max = std::max(max, p.pixel.range_m);
  const double scale = level_scale(1.5 * max, 1e-3);  // room for ranges beyond the truth
  std::vector<std::uint16_t> img(a.pixels.size(), 0);
  for (std::size_t i = 0; i < a.pixels.size(); ++i)
    if (const auto r = measured_range_m(s, a.pixels[i]))
      img[i] = std::max<std::uint16_t>(1, level(*r, scale));
  return png_gray16(s.array.rows, s.array.columns, img,
                    {{"Description",
                      "dtofsim depth: measured range along each pixel's line of "
                      "sight (estimator " +
                          depth_estimator(s) + ")"},
                     {"unit", "m"},
                     {"scale", fmt::format("{:g}", scale)},
                     {"no_data", "0"}});
}

std::string intensity_png(const scene::Scene& s, const ArrayResult& a) {
  double max = 0;
  for (const PixelResult& p : a.pixels) max = std::max(max, static_cast<double>(p.run.tdc_codes));
  const double scale = level_scale(max, 1);
  std::vector<std::uint16_t> img;
  for (const PixelResult& p : a.pixels)
    img.push_back(level(static_cast<double>(p.run.tdc_codes), scale));
  return png_gray16(s.array.rows, s.array.columns, img,
                    {{"Description", "dtofsim intensity: TDC codes counted per pixel (all shots)"},
                     {"unit", "counts"},
                     {"scale", fmt::format("{:g}", scale)}});
}

std::string cloud_ply(const scene::Scene& s, const ArrayResult& a) {
  std::string points;
  std::size_t n = 0;
  for (const PixelResult& p : a.pixels) {
    const auto r = measured_range_m(s, p);
    if (!r) continue;
    const phys::Direction& d = p.pixel.direction;
    points +=
        fmt::format("{:.9g} {:.9g} {:.9g} {}\n", *r * d.x, *r * d.y, *r * d.z, p.run.tdc_codes);
    ++n;
  }
  return fmt::format(
             "ply\nformat ascii 1.0\ncomment dtofsim point cloud: metres, x right, y up, z along "
             "the optical axis; estimator {}\nelement vertex {}\nproperty double x\nproperty "
             "double y\nproperty double z\nproperty uint intensity\nend_header\n",
             depth_estimator(s), n) +
         points;
}

// HDF5 in memory (the core driver, no backing file), returned as the file's bytes.
class H5 {
 public:
  explicit H5(hid_t id) : id_(id) {
    if (id < 0) throw std::runtime_error("HDF5: cannot create histograms.h5");
  }
  ~H5() { H5Idec_ref(id_); }
  H5(const H5&) = delete;
  H5& operator=(const H5&) = delete;
  operator hid_t() const { return id_; }

 private:
  hid_t id_;
};

void string_attribute(hid_t object, const char* name, const std::string& value) {
  const H5 type(H5Tcopy(H5T_C_S1));
  H5Tset_size(type, std::max<std::size_t>(1, value.size()));
  const H5 space(H5Screate(H5S_SCALAR));
  const H5 attr(H5Acreate2(object, name, type, space, H5P_DEFAULT, H5P_DEFAULT));
  H5Awrite(attr, type, value.c_str());
}

void double_attribute(hid_t object, const char* name, double value) {
  const H5 space(H5Screate(H5S_SCALAR));
  const H5 attr(H5Acreate2(object, name, H5T_IEEE_F64LE, space, H5P_DEFAULT, H5P_DEFAULT));
  H5Awrite(attr, H5T_NATIVE_DOUBLE, &value);
}

std::string histograms_h5(const scene::Scene& s, const ArrayResult& a) {
  const std::size_t codes = a.pixels.empty() ? 0 : a.pixels.front().run.histogram.size();
  std::vector<std::uint32_t> cube;
  cube.reserve(a.pixels.size() * codes);
  for (const PixelResult& p : a.pixels)
    for (std::uint64_t c : p.run.histogram) {
      if (c > std::numeric_limits<std::uint32_t>::max())
        throw std::runtime_error("histograms.h5: a count exceeds 32 bits");
      cube.push_back(static_cast<std::uint32_t>(c));
    }
  std::string text;
  for (const auto& [key, value] : s.resolved)
    if (!value.empty()) text.append(key).append(" = ").append(value).append("\n");
  const H5 fapl(H5Pcreate(H5P_FILE_ACCESS));
  H5Pset_fapl_core(fapl, 1 << 20, 0);
  const H5 file(H5Fcreate("histograms.h5", H5F_ACC_TRUNC, H5P_DEFAULT, fapl));
  const hsize_t dims[3] = {static_cast<hsize_t>(s.array.rows),
                           static_cast<hsize_t>(s.array.columns), codes};
  const H5 space(H5Screate_simple(3, dims, nullptr));
  const H5 dcpl(H5Pcreate(H5P_DATASET_CREATE));
  H5Pset_obj_track_times(dcpl, 0);  // no time stamps: the same run gives the same bytes
  const H5 set(
      H5Dcreate2(file, "histograms", H5T_STD_U32LE, space, H5P_DEFAULT, dcpl, H5P_DEFAULT));
  if (H5Dwrite(set, H5T_NATIVE_UINT32, H5S_ALL, H5S_ALL, H5P_DEFAULT, cube.data()) < 0)
    throw std::runtime_error("HDF5: cannot write the histogram cube");
  string_attribute(set, "units", "counts per TDC code; axes row, column, code");
  double_attribute(set, "tdc_lsb_s", s.tdc.lsb_s);
  double_attribute(set, "tdc_code_offset_lsb",
                   a.pixels.empty() ? 0.0 : a.pixels.front().run.tdc_code_offset_lsb);
  string_attribute(set, "scene", text);
  string_attribute(set, "scene_file", s.source);
  H5Fflush(file, H5F_SCOPE_GLOBAL);
  const ssize_t size = H5Fget_file_image(file, nullptr, 0);
  std::string bytes(static_cast<std::size_t>(std::max<ssize_t>(size, 0)), '\0');
  if (size <= 0 || H5Fget_file_image(file, bytes.data(), bytes.size()) != size)
    throw std::runtime_error("HDF5: cannot take the file image of histograms.h5");
  return bytes;
}

void append_png(png_structp png, png_bytep data, png_size_t n) {
  static_cast<std::string*>(png_get_io_ptr(png))->append(reinterpret_cast<const char*>(data), n);
}

// libpng reports errors by longjmp back here: this frame holds no C++ object.
bool write_png(std::string* out, png_uint_32 width, png_uint_32 height, png_bytep* rows,
               png_textp text, int texts) {
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
  if (!png) return false;
  png_infop info = png_create_info_struct(png);
  if (!info || setjmp(png_jmpbuf(png))) {
    png_destroy_write_struct(&png, &info);
    return false;
  }
  png_set_write_fn(png, out, append_png, nullptr);
  png_set_IHDR(png, info, width, height, 16, PNG_COLOR_TYPE_GRAY, PNG_INTERLACE_NONE,
               PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  png_set_text(png, info, text, texts);
  png_set_rows(png, info, rows);
  png_write_png(png, info, PNG_TRANSFORM_IDENTITY, nullptr);
  png_destroy_write_struct(&png, &info);
  return true;
}

}  // namespace

std::string png_gray16(int rows, int columns, const std::vector<std::uint16_t>& pixels,
                       const std::vector<std::pair<std::string, std::string>>& text) {
  std::string out;
  std::vector<png_byte> bytes(pixels.size() * 2);
  for (std::size_t i = 0; i < pixels.size(); ++i) {  // PNG samples are big-endian
    bytes[2 * i] = static_cast<png_byte>(pixels[i] >> 8);
    bytes[2 * i + 1] = static_cast<png_byte>(pixels[i] & 0xFF);
  }
  std::vector<png_bytep> row_ptrs;
  row_ptrs.reserve(static_cast<std::size_t>(rows));
  for (int r = 0; r < rows; ++r)
    row_ptrs.push_back(bytes.data() +
                       static_cast<std::size_t>(r) * static_cast<std::size_t>(columns) * 2);
  std::vector<png_text> chunks(text.size());
  for (std::size_t i = 0; i < text.size(); ++i) {
    chunks[i].compression = PNG_TEXT_COMPRESSION_NONE;
    chunks[i].key = const_cast<char*>(text[i].first.c_str());
    chunks[i].text = const_cast<char*>(text[i].second.c_str());
  }
  if (!write_png(&out, static_cast<png_uint_32>(columns), static_cast<png_uint_32>(rows),
                 row_ptrs.data(), chunks.data(), static_cast<int>(chunks.size())))
    throw std::runtime_error("libpng: cannot encode the image");
  return out;
}

std::string depth_estimator(const scene::Scene& s) {
  return s.readout.estimator == "all" ? "matched_filter" : s.readout.estimator;
}

std::optional<double> measured_range_m(const scene::Scene& s, const PixelResult& p) {
  const EstimatorResult* e = estimator_of(p, depth_estimator(s));
  if (!e || !e->assessment.mean_m.has_value() || e->assessment.detected_fraction.count == 0)
    return std::nullopt;
  return e->assessment.mean_m.value;
}

// array.outputs' names and their files.
const std::pair<const char*, const char*> kOutputFiles[] = {{"pixels", "pixels.csv"},
                                                            {"depth", "depth.png"},
                                                            {"intensity", "intensity.png"},
                                                            {"cloud", "cloud.ply"},
                                                            {"histograms", "histograms.h5"}};

std::vector<std::string> array_output_names(const scene::Scene& s) {
  if (s.array.mode == "altimeter") return {"histogram.csv", "summary.json"};  // one channel
  std::vector<std::string> out;
  for (const auto& [output, file] : kOutputFiles)
    if (s.array.writes(output)) out.emplace_back(file);
  out.emplace_back("summary.json");
  return out;
}

std::vector<std::string> array_output_names() {
  std::vector<std::string> out = {"histogram.csv"};  // the altimeter's
  for (const auto& [output, file] : kOutputFiles) out.emplace_back(file);
  out.emplace_back("summary.json");
  return out;
}

std::string array_output(const std::string& name, const scene::Scene& s, const ArrayResult& a,
                         const Provenance& p) {
  if (a.channel) return altimeter_output(name, *a.channel, p);
  if (name == "pixels.csv") return pixels_csv(s, a);
  if (name == "depth.png") return depth_png(s, a);
  if (name == "intensity.png") return intensity_png(s, a);
  if (name == "cloud.ply") return cloud_ply(s, a);
  if (name == "histograms.h5") return histograms_h5(s, a);
  return array_summary_json(s, a, p).dump(2) + "\n";
}

nlohmann::json array_summary_json(const scene::Scene& s, const ArrayResult& a,
                                  const Provenance& prov) {
  std::uint64_t shots = 0, events = 0, detections = 0, triggers = 0, codes = 0, detecting = 0;
  double sum = 0, sum2 = 0;
  std::map<std::string, std::pair<std::uint64_t, std::string>> warnings;  // code: pixels, first
  for (const PixelResult& p : a.pixels) {
    const RunResult& r = p.run;
    shots += r.shots, events += r.events, detections += r.spad_detections;
    triggers += r.triggers, codes += r.tdc_codes;
    if (const auto m = measured_range_m(s, p); m && p.pixel.target) {  // else no truth
      ++detecting;
      const double e = *m - p.pixel.range_m;
      sum += e, sum2 += e * e;
    }
    for (const Warning& w : r.warnings.list()) {
      auto& [n, first] = warnings[w.code];
      if (n++ == 0) first = fmt::format("pixel ({}, {}): {}", p.pixel.row, p.pixel.col, w.message);
    }
  }
  nlohmann::json j;
  RunResult level;  // the level and batch the pixels ran at
  level.batch = kDefaultBatch;
  j["provenance"] = provenance_json(s, level, prov);
  nlohmann::json w = nlohmann::json::array();
  for (const auto& [code, v] : warnings)
    w.push_back({{"code", code}, {"pixels", v.first}, {"first", v.second}});
  j["warnings"] = w;
  j["seed"] = s.acquisition.seed;
  j["array"] = {{"rows", s.array.rows},
                {"columns", s.array.columns},
                {"pixels", s.array.pixels()},
                {"pitch_m", s.array.pitch_m},
                {"mode", s.array.mode}};
  j["shots_per_pixel"] = s.acquisition.shots * s.acquisition.measurements;
  j["shots"] = shots;
  j["events"] = events;
  j["runtime_s"] = a.runtime_s;
  j["peak_rss_mb"] = peak_rss_mb();
  j["counts"] = {{"spad_detections", detections}, {"triggers", triggers}, {"tdc_codes", codes}};
  const double n = static_cast<double>(detecting);
  nlohmann::json frame = {{"estimator", depth_estimator(s)},
                          {"detecting_pixels", detecting},
                          {"detecting_fraction",
                           static_cast<double>(detecting) / static_cast<double>(a.pixels.size())}};
  const auto figure = [](double value, std::optional<double> stderr, const char* reason) {
    nlohmann::json f = {{"value", value}, {"stderr", nullptr}};
    if (stderr) f["stderr"] = *stderr;
    else f["reason"] = reason;
    return f;
  };
  if (detecting > 0) {
    const double mean = sum / n;
    const double var = detecting > 1 ? (sum2 - n * mean * mean) / (n - 1) : 0;
    frame["mean_depth_error_m"] = figure(
        mean, detecting > 1 ? std::optional(std::sqrt(std::max(var, 0.0) / n)) : std::nullopt,
        "one detecting pixel");
    frame["rms_depth_error_m"] = std::sqrt(sum2 / n);
  } else {
    frame["mean_depth_error_m"] = {
        {"value", nullptr}, {"stderr", nullptr}, {"reason", "no pixel detected"}};
    frame["rms_depth_error_m"] = nullptr;
  }
  j["frame"] = frame;
  j["scene"] = s.resolved;
  return j;
}

std::string altimeter_output(const std::string& name, const ChannelResult& c, const Provenance& p) {
  if (name == "histogram.csv") return histogram_csv(c.run);
  nlohmann::json j = summary_json(c.scene, c.run, p);
  j["altimeter"] = {{"pixels", c.pixels}, {"true_distance_m", c.scene.target.distance_m}};
  return j.dump(2) + "\n";
}

std::string array_summary_text(const scene::Scene& s, const ArrayResult& a) {
  if (a.channel)
    return fmt::format("altimeter: {} pixels in one channel\n", a.channel->pixels) +
           summary_text(a.channel->scene, a.channel->run);
  const nlohmann::json j = array_summary_json(s, a, {});
  const auto& f = j["frame"];
  std::string err = f["mean_depth_error_m"]["value"].is_null()
                        ? "n/a (no pixel detected)"
                        : fmt::format("{:.4g} m", f["mean_depth_error_m"]["value"].get<double>());
  return fmt::format(
      "array {} x {}: {} shots per pixel, {} pixel-shots in {:.3g} s\n"
      "detecting pixels {} of {} ({}); mean depth error {}\n",
      s.array.rows, s.array.columns, j["shots_per_pixel"].get<std::uint64_t>(),
      j["shots"].get<std::uint64_t>(), a.runtime_s, f["detecting_pixels"].get<std::uint64_t>(),
      a.pixels.size(), f["estimator"].get<std::string>(), err);
}

}  // namespace dtof::tb

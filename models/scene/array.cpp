// Array scenes: their checks, and the one-pixel scene each pixel runs.
#include <fmt/format.h>
#include <algorithm>
#include <cmath>

#include "physics/random.hpp"
#include "physics/units.hpp"
#include "scene/scene.hpp"
#include "scene/validate.hpp"

namespace dtof::scene {

bool Array::writes(const std::string& output) const {
  return std::find(outputs.begin(), outputs.end(), output) != outputs.end();
}

phys::ArrayGeometry array_geometry(const Scene& s) {
  return {s.array.rows, s.array.columns, s.array.pitch_m, s.optics.focal_length_m};
}

phys::Plane target_plane(const Scene& s) {
  return {s.target.distance_m, s.target.tilt_x_rad, s.target.tilt_y_rad};
}

Scene pixel_scene(const Scene& a, int row, int col) {
  Scene s = a;
  s.array = Array{};
  ArrayPixel& p = s.array_pixel;
  p.row = row, p.col = col;
  p.index = static_cast<std::uint64_t>(row) * static_cast<std::uint64_t>(a.array.columns) +
            static_cast<std::uint64_t>(col);
  p.direction = phys::line_of_sight(array_geometry(a), row, col);
  // A depth map replaces the plane; where it has no target there is no echo,
  // nor background reflected by a target (reflectivity 0, as the budget has it).
  const std::vector<double>& depth = a.target.depth_map_m;
  p.target = depth.empty() || depth[p.index] > 0;
  p.range_m = depth.empty() ? phys::range_to_plane(target_plane(a), p.direction)
              : p.target    ? phys::range_at_depth(depth[p.index], p.direction)
                            : 0.0;
  if (!a.target.reflectivity_map.empty())
    s.target.reflectivity = a.target.reflectivity_map[p.index];
  if (!p.target) s.target.reflectivity = 0;
  s.target.depth_map_m.clear();  // the pixel's scene is the pixel's target only
  s.target.reflectivity_map.clear();
  if (!a.target.reflectivity_map.empty() || !p.target)
    s.resolved["target.reflectivity"] =
        phys::format_quantity(s.target.reflectivity, phys::Dimension::dimensionless);
  p.illumination = phys::illumination_factor({a.array.illumination, a.emitter.divergence_rad,
                                              a.emitter.spot, a.array.illumination_fwhm_rad},
                                             p.direction);
  // The pixel's DCR, from its own stream: hot or log-normal around the median.
  rng::Rng draw(rng::StreamKey{a.acquisition.seed, p.index, 0, 0, rng::Purpose::pixel_dcr}.hash());
  const bool hot = draw.uniform() <= a.array.hot_fraction;
  const double spread = std::exp(a.array.dcr_spread * draw.normal());
  if (a.array.hot_fraction > 0 || a.array.dcr_spread > 0) {
    s.pixel.dcr_hz = hot ? a.array.hot_dcr_hz : a.pixel.dcr_hz * spread;
    s.resolved["pixel.dcr"] = phys::format_quantity(s.pixel.dcr_hz, phys::Dimension::frequency);
  }
  if (p.target) {  // else target.distance stays the scene's (harmless: no echo)
    s.target.distance_m = p.range_m;
    s.resolved["target.distance"] = phys::format_quantity(p.range_m, phys::Dimension::length);
  }
  return s;
}

namespace detail {

void validate_array(const Scene& s, const Entries& entries) {
  if (!s.array.enabled) return;
  for (const char* key : {"array.rows", "array.columns"})
    if (!entries.count(key)) fail({s.source}, key, "an [array] needs array.rows and array.columns");
  const bool gaussian = s.array.illumination == Illumination::gaussian;
  const auto fwhm = entries.find("array.illumination_fwhm");
  if (gaussian && fwhm == entries.end())
    fail(entries.at("array.illumination").origin, "array.illumination_fwhm",
         "array.illumination = 'gaussian' needs array.illumination_fwhm (the profile's full "
         "angle at half maximum)");
  if (!gaussian && fwhm != entries.end())
    fail(fwhm->second.origin, "array.illumination_fwhm",
         "only valid with array.illumination = 'gaussian'");
  const auto hot_dcr = entries.find("array.hot_dcr");
  if (s.array.hot_fraction > 0 && hot_dcr == entries.end())
    fail(entries.at("array.hot_fraction").origin, "array.hot_dcr",
         "array.hot_fraction > 0 needs array.hot_dcr (the hot pixels' DCR per SPAD)");
  if (s.array.hot_fraction == 0 && hot_dcr != entries.end())
    fail(hot_dcr->second.origin, "array.hot_dcr", "only valid with array.hot_fraction > 0");
  if (s.array.mode == "altimeter") {
    if (const auto o = entries.find("array.outputs"); !o->second.origin.is_default)
      fail(o->second.origin, "array.outputs",
           "the altimeter writes its channel's histogram.csv and summary.json only");
    if (s.readout.pileup_correction)
      fail(entries.at("readout.pileup_correction").origin, "readout.pileup_correction",
           "the altimeter's channel sums many first-event TDCs: a shot may hold many codes, "
           "which the pile-up correction (one stop per shot) does not model");
  }
  // The range's denominator is linear in the pixel's offsets: the corners bound it.
  const phys::ArrayGeometry g = array_geometry(s);
  for (int row : {0, g.rows - 1})
    for (int col : {0, g.columns - 1}) {
      if (phys::range_to_plane(target_plane(s), phys::line_of_sight(g, row, col)) > 0) continue;
      const char* key = std::fabs(s.target.tilt_x_rad) >= std::fabs(s.target.tilt_y_rad)
                            ? "target.tilt_x"
                            : "target.tilt_y";
      const auto e = entries.find(key);
      fail(e != entries.end() ? e->second.origin : Origin{s.source}, key,
           fmt::format("the target plane (tilt_x = {}, tilt_y = {}) never meets the line of "
                       "sight of pixel ({}, {}): it is tilted past it",
                       s.resolved.at("target.tilt_x"), s.resolved.at("target.tilt_y"), row, col));
    }
}

}  // namespace detail
}  // namespace dtof::scene

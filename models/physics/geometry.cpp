#include "physics/geometry.hpp"

#include <cmath>

#include "physics/constants.hpp"

namespace dtof::phys {

Direction line_of_sight(const ArrayGeometry& g, int row, int col) {
  const double tx = (col - (g.columns - 1) / 2.0) * g.pitch_m / g.focal_length_m;
  const double ty = ((g.rows - 1) / 2.0 - row) * g.pitch_m / g.focal_length_m;
  const double n = std::sqrt(tx * tx + ty * ty + 1.0);
  return {tx / n, ty / n, 1.0 / n};
}

double range_to_plane(const Plane& p, const Direction& d) {
  // Points t d with t d.z = distance + t d.x tan(tilt_x) + t d.y tan(tilt_y).
  const double denominator = d.z - d.x * std::tan(p.tilt_x_rad) - d.y * std::tan(p.tilt_y_rad);
  return denominator > 0 ? p.distance_m / denominator : 0.0;
}

double range_at_depth(double depth_m, const Direction& d) { return depth_m / d.z; }

double illumination_factor(const IlluminationParams& p, const Direction& d) {
  const double u = d.x / d.z, v = d.y / d.z;  // tangents of the angles from the axis
  const double half = std::tan(p.divergence_rad / 2.0);
  const bool circular = p.spot == SpotShape::circular;
  if (p.kind == Illumination::flat) {
    const bool inside =
        circular ? u * u + v * v <= half * half : std::fabs(u) <= half && std::fabs(v) <= half;
    return inside ? 1.0 : 0.0;
  }
  // The flat spot covers (pi or 4) half^2 of the tangent plane at unit
  // distance; the Gaussian's 2 pi s^2, with exp(-r^2 / 2 s^2) = 1/2 at r = tan(fwhm / 2).
  const double r_half = std::tan(p.fwhm_rad / 2.0);
  const double s2 = r_half * r_half / (2.0 * std::log(2.0));
  const double spot_area = (circular ? kPi : 4.0) * half * half;
  return spot_area / (2.0 * kPi * s2) * std::exp(-(u * u + v * v) / (2.0 * s2));
}

}  // namespace dtof::phys

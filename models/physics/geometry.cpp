#include "physics/geometry.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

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

double range_to_box(const Box& b, const Direction& d) {
  // Slab test: the ray t d is inside the box for t in [near, far].
  double near = 0, far = std::numeric_limits<double>::infinity();
  const double c[3] = {b.center.x, b.center.y, b.center.z};
  const double h[3] = {b.size.x / 2, b.size.y / 2, b.size.z / 2};
  const double u[3] = {d.x, d.y, d.z};
  bool entered = false;  // near is an entry face (t > 0), not the origin
  for (int i = 0; i < 3; ++i) {
    const double lo = c[i] - h[i], hi = c[i] + h[i];
    if (u[i] == 0) {  // parallel to the slab: inside it or never
      if (lo > 0 || hi < 0) return 0.0;
      continue;
    }
    const double t1 = lo / u[i], t2 = hi / u[i];
    const double enter = std::min(t1, t2), leave = std::max(t1, t2);
    if (enter > near) near = enter, entered = true;
    far = std::min(far, leave);
  }
  return entered && near <= far ? near : 0.0;
}

double range_to_sphere(const Sphere& s, const Direction& d) {
  // |t d - c| = r: t = b -+ sqrt(r^2 - p^2), b = d.c, p the ray's distance
  // from the centre (computed directly: b^2 - |c|^2 cancels at long range).
  const Point& c = s.center;
  const double b = d.x * c.x + d.y * c.y + d.z * c.z;
  const double px = c.x - b * d.x, py = c.y - b * d.y, pz = c.z - b * d.z;
  const double disc = s.radius_m * s.radius_m - (px * px + py * py + pz * pz);
  if (disc < 0 || contains_origin(s)) return 0.0;
  const double t = b - std::sqrt(disc);
  return t > 0 ? t : 0.0;
}

bool contains_origin(const Box& b) {
  return std::fabs(b.center.x) <= b.size.x / 2 && std::fabs(b.center.y) <= b.size.y / 2 &&
         std::fabs(b.center.z) <= b.size.z / 2;
}

bool contains_origin(const Sphere& s) {
  const Point& c = s.center;
  return c.x * c.x + c.y * c.y + c.z * c.z <= s.radius_m * s.radius_m;
}

Hit nearest_hit(const std::vector<Box>& boxes, const std::vector<Sphere>& spheres,
                const Direction& d) {
  Hit h;
  const auto consider = [&](double t, Hit::Object o, std::size_t i) {
    if (t > 0 && (h.object == Hit::Object::none || t < h.range_m)) h = {o, i, t};
  };
  for (std::size_t i = 0; i < boxes.size(); ++i)
    consider(range_to_box(boxes[i], d), Hit::Object::box, i);
  for (std::size_t i = 0; i < spheres.size(); ++i)
    consider(range_to_sphere(spheres[i], d), Hit::Object::sphere, i);
  return h;
}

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

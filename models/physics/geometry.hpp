// Geometry of a flash imager (seed Eq. 6-8): each pixel's line of sight
// through the lens centre (pinhole), its range to a tilted target plane or
// to the nearest of a set of boxes and spheres, and the emitter's
// illumination in that direction. Pure C++, SI units, radians.
#pragma once

#include <cstddef>
#include <vector>

#include "physics/budget.hpp"

namespace dtof::phys {

// A unit vector; z along the optical axis, x to the right, y up (the scene as
// the sensor sees it, the image read upright).
struct Direction {
  double x = 0, y = 0, z = 1;
};

struct ArrayGeometry {
  int rows = 1, columns = 1;
  double pitch_m = 60e-6, focal_length_m = 6e-3;
};

// Pixel (row, col)'s line of sight: row 0 is the top, column 0 the left. Its
// centre lies (col - (columns - 1) / 2) pitches right of the axis and
// ((rows - 1) / 2 - row) pitches up, so tan(angle) = offset / focal length
// (Eq. 7 per pixel instead of for the whole array).
Direction line_of_sight(const ArrayGeometry& g, int row, int col);

// A plane through (0, 0, distance) on the axis whose depth z grows by
// tan(tilt_x) per metre of x and by tan(tilt_y) per metre of y.
struct Plane {
  double distance_m = 1, tilt_x_rad = 0, tilt_y_rad = 0;
};

// Distance from the lens centre to where the line of sight meets the plane;
// 0 if it never does (the plane tilted past the line).
double range_to_plane(const Plane& p, const Direction& d);

// Distance from the lens centre along d to the point at depth z (along the
// optical axis), as a depth map gives it.
double range_at_depth(double depth_m, const Direction& d);

// A point in the sensor's frame: the lens centre at the origin, axes as Direction's.
struct Point {
  double x = 0, y = 0, z = 0;
};

// An axis-aligned box (size: its full edges along x, y, z) and a sphere.
struct Box {
  Point center, size;
};
struct Sphere {
  Point center;
  double radius_m = 0;
};

// Distance from the lens centre along d to where the ray enters the box (the
// slab test) or the sphere; 0 if it misses, the object lies behind, or the
// lens centre is inside it (the scene refuses that).
double range_to_box(const Box& b, const Direction& d);
double range_to_sphere(const Sphere& s, const Direction& d);
bool contains_origin(const Box& b);
bool contains_origin(const Sphere& s);

// The nearest object a line of sight meets: boxes first, then spheres.
struct Hit {
  enum class Object { none, box, sphere };
  Object object = Object::none;
  std::size_t index = 0;  // in its vector
  double range_m = 0;     // 0: none
};
Hit nearest_hit(const std::vector<Box>& boxes, const std::vector<Sphere>& spheres,
                const Direction& d);

enum class Illumination { flat, gaussian };

struct IlluminationParams {
  Illumination kind = Illumination::flat;
  double divergence_rad = 0;  // full angle of the emitter's spot (the budget's)
  SpotShape spot = SpotShape::circular;
  double fwhm_rad = 0;  // gaussian: full angle at half maximum
};

// Irradiance on a plane facing the emitter in direction d, relative to the
// flat spot's uniform one (which the budget, Eq. 9, assumes): flat: 1 inside
// the spot, 0 outside; gaussian: a circular Gaussian in tan(angle) carrying
// the same total power, so its integral over the plane equals the spot's.
double illumination_factor(const IlluminationParams& p, const Direction& d);

}  // namespace dtof::phys

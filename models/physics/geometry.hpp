// Geometry of a flash imager (seed Eq. 6-8): each pixel's line of sight
// through the lens centre (pinhole), its range to a tilted target plane, and
// the emitter's illumination in that direction. Pure C++, SI units, radians.
#pragma once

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

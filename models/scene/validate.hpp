// Checks across keys of a converted scene (data files read). Internal to the
// scene layer.
#pragma once

#include "scene/convert.hpp"
#include "scene/scene.hpp"

namespace dtof::scene::detail {

// Throws a SceneError naming the origin of the key to blame.
void validate(const Scene& scene, const Entries& entries);
// The [array] keys and the target plane against the pixels' lines of sight (scene/array.cpp).
void validate_array(const Scene& scene, const Entries& entries);

}  // namespace dtof::scene::detail

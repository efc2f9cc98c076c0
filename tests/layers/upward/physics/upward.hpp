// A planted upward include: tests/layers/check_includes.cmake must refuse it.
#pragma once

#include "physics/units.hpp"
#include "scene/scene.hpp"

# One static library per layer. Each layer includes and links only the layers
# below it (tests/layers.cmake checks the includes against the same order):
#   physics <- readout <- pixel <- scene
# pixel uses readout because the histogrammer hands each measurement over in
# the readout's own form (TimeSums); scene uses pixel for the enums and the
# physics layer for the parameter structs it converts a scene into.
add_library(dtof_physics STATIC
  physics/units.cpp
  physics/budget.cpp
  physics/solar.cpp
  physics/envelope.cpp
  physics/random.cpp
  physics/geometry.cpp)
target_include_directories(dtof_physics PUBLIC ${PROJECT_SOURCE_DIR}/models)
target_link_libraries(dtof_physics PUBLIC Boost::headers fmt::fmt)

add_library(dtof_readout STATIC
  readout/estimators.cpp
  readout/pileup.cpp
  readout/assessment.cpp
  readout/readout.cpp)
target_link_libraries(dtof_readout PUBLIC dtof_physics)

add_library(dtof_pixel STATIC
  pixel/spad.cpp
  pixel/crosstalk.cpp
  pixel/coupled_spads.cpp
  pixel/photon_source.cpp
  pixel/tdc.cpp
  pixel/tdc_arbiter.cpp
  pixel/shared_tdc.cpp
  pixel/or_tree.cpp
  pixel/coincidence.cpp
  pixel/modules.cpp
  pixel/pin.cpp
  pixel/trace.cpp
  pixel/wave.cpp)
target_link_libraries(dtof_pixel PUBLIC dtof_physics dtof_readout PkgConfig::SystemC)

add_library(dtof_scene STATIC
  scene/scene.cpp
  scene/schema.cpp
  scene/convert.cpp
  scene/files.cpp
  scene/validate.cpp
  scene/budget.cpp
  scene/sha256.cpp
  scene/array.cpp
  scene/maps.cpp)
# The scene uses the pixel kernels' enums (pure C++ headers, models/ is on the
# include path) and no pixel code: no link, so a scene-only program (the fuzz
# target) needs no SystemC.
target_link_libraries(dtof_scene PUBLIC dtof_physics)
# Depth and reflectivity maps may be 16-bit PNGs (Debian libpng-dev).
target_link_libraries(dtof_scene PRIVATE PNG::PNG)
if(DTOFSIM_TOML_HEADER_ONLY)
  target_compile_definitions(dtof_scene PRIVATE TOML_HEADER_ONLY=1)
else()
  target_link_libraries(dtof_scene PRIVATE tomlplusplus::tomlplusplus)
endif()
target_compile_definitions(dtof_scene PRIVATE
  DTOFSIM_DATA_DIR="${PROJECT_SOURCE_DIR}/stimuli")

# The SystemC testbench of one pixel: the stimulus side and the device under
# test (shot- or pin-level pixel) elaborated from a scene, the monitors
# (histogrammer, shot log, tracer) and checkers (warnings), and the readout of
# each measurement; the scoreboard (both levels in one simulation) and the
# hierarchy printer of `dtofsim elaborate`. The application (app/) runs it.
add_library(dtof_testbench STATIC
  pixel.cpp
  array.cpp
  altimeter.cpp
  hierarchy.cpp
  pixel_tb.cpp
  readout_tb.cpp
  scoreboard.cpp
  spad_study.cpp
  warnings.cpp)
target_include_directories(dtof_testbench PUBLIC ${PROJECT_SOURCE_DIR}/testbenches)
target_link_libraries(dtof_testbench PUBLIC dtof_scene dtof_pixel dtof_readout)

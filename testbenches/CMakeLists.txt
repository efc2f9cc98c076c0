# The pixel testbench (elaboration + run) as a library, so tests can link it, and
# the one command-line program that dispatches to it.
add_library(dtof_testbench STATIC
  pixel_tb.cpp
  report.cpp
  gtkw.cpp
  readout_tb.cpp
  cli.cpp
  compare.cpp
  output_set.cpp
  warnings.cpp)
target_include_directories(dtof_testbench PUBLIC ${PROJECT_SOURCE_DIR}/testbenches)
target_link_libraries(dtof_testbench PUBLIC dtof_scene dtof_pixel dtof_readout nlohmann_json::nlohmann_json
  PRIVATE CLI11::CLI11)
target_compile_definitions(dtof_testbench PRIVATE DTOFSIM_VERSION="${DTOFSIM_VERSION}"
  DTOFSIM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")  # dtofsim plot runs scripts/plot.py

add_executable(dtofsim main.cpp)
target_link_libraries(dtofsim PRIVATE dtof_testbench)

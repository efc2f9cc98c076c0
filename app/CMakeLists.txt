# The dtofsim program: command line, signals, output files (all or none),
# reports, comparison of runs, the .gtkw layout. It runs the testbench.
if(DTOFSIM_APP_O0)
  add_compile_options(-O0)  # after the preset's -O1: the last -O wins
endif()
add_library(dtof_app STATIC
  array_jobs.cpp
  array_outputs.cpp
  cli.cpp
  compare.cpp
  gtkw.cpp
  jobs.cpp
  mpi.cpp
  sweep.cpp
  workers.cpp
  output_set.cpp
  report.cpp
  spads.cpp)
target_include_directories(dtof_app PUBLIC ${PROJECT_SOURCE_DIR}/app)
target_link_libraries(dtof_app PUBLIC dtof_testbench nlohmann_json::nlohmann_json
  PRIVATE CLI11::CLI11 PNG::PNG PkgConfig::HDF5)
target_compile_definitions(dtof_app PRIVATE DTOFSIM_VERSION="${DTOFSIM_VERSION}"
  DTOFSIM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")  # dtofsim plot runs scripts/plot.py

if(DTOFSIM_MPI)  # sweeps across MPI ranks (app/mpi.hpp)
  target_link_libraries(dtof_app PRIVATE MPI::MPI_C)
  target_compile_definitions(dtof_app PRIVATE DTOFSIM_MPI=1)
endif()

add_executable(dtofsim main.cpp)
target_link_libraries(dtofsim PRIVATE dtof_app)

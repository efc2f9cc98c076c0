# bench/: speed only, not part of ctest (docs/performance.md).
#   dtof_bench    Google Benchmark micro-benchmarks of the kernels and streams
#   ref_loop      reference (a): bare single-threaded C++ loop, no dtofsim code
#   ref_systemc   reference (b): bare pin-level SystemC chain, no dtofsim code
# ref_numpy.py (reference (c)), check_references and run are scripts.
add_executable(ref_loop ref_loop.cpp)
add_executable(ref_systemc ref_systemc.cpp)
target_link_libraries(ref_systemc PRIVATE PkgConfig::SystemC)

find_package(benchmark QUIET)
if(NOT benchmark_FOUND)
  message(STATUS "bench: Google Benchmark not found (Debian libbenchmark-dev): no dtof_bench")
  return()
endif()
add_executable(dtof_bench kernels.cpp)
target_link_libraries(dtof_bench PRIVATE dtof_pixel benchmark::benchmark)

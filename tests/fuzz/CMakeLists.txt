# libFuzzer target of the scene parser and validator (DTOFSIM_FUZZ=ON, clang++;
# the fuzz preset also compiles the libraries with -fsanitize=fuzzer-no-link).
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "DTOFSIM_FUZZ needs clang++ (cmake --preset fuzz)")
endif()
add_executable(fuzz_scene fuzz_scene.cpp)
target_link_libraries(fuzz_scene PRIVATE dtof_scene)
target_compile_options(fuzz_scene PRIVATE -fsanitize=fuzzer)
target_link_options(fuzz_scene PRIVATE -fsanitize=fuzzer,address,undefined)

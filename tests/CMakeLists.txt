include(GoogleTest)

# dtof_test(NAME SOURCES... ): one GoogleTest executable; ctest runs every TEST
# in its own process (SystemC elaborates once per process).
function(dtof_test name)
  add_executable(${name} ${ARGN})
  # gtest_main first: libsystemc also defines main().
  target_link_libraries(${name} PRIVATE GTest::gtest_main dtof_testbench Boost::headers)
  target_compile_definitions(${name} PRIVATE
    DTOFSIM_EXE="$<TARGET_FILE:dtofsim>"
    DTOFSIM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  add_dependencies(${name} dtofsim)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
endfunction()

add_library(dtof_cli_test STATIC cli.cpp)
target_include_directories(dtof_cli_test PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(dtof_cli_test PUBLIC GTest::gtest nlohmann_json::nlohmann_json)
target_compile_definitions(dtof_cli_test PRIVATE DTOFSIM_EXE="$<TARGET_FILE:dtofsim>")

dtof_test(test_units test_units.cpp)
dtof_test(test_streams test_streams.cpp)
dtof_test(test_spad test_spad.cpp)
dtof_test(test_scene_errors test_scene_errors.cpp)
dtof_test(test_budget test_budget.cpp)
dtof_test(test_pixel_run test_pixel_run.cpp)
dtof_test(test_vcd test_vcd.cpp)
foreach(t test_units test_scene_errors test_budget test_pixel_run test_vcd)
  target_link_libraries(${t} PRIVATE dtof_cli_test)
endforeach()
dtof_test(test_readout test_readout.cpp)
target_link_libraries(test_readout PRIVATE dtof_readout)
dtof_test(test_levels test_levels.cpp)
target_link_libraries(test_levels PRIVATE dtof_cli_test)
dtof_test(test_golden_vcd test_golden_vcd.cpp)
target_link_libraries(test_golden_vcd PRIVATE dtof_cli_test)
dtof_test(test_or_tree test_or_tree.cpp)
dtof_test(test_coincidence test_coincidence.cpp)
dtof_test(test_tdc test_tdc.cpp)
dtof_test(test_modules test_modules.cpp)  # shot-level monitor modules, in-process
dtof_test(test_cli test_cli.cpp)  # the command line: help, errors, output paths, progress
target_link_libraries(test_cli PRIVATE dtof_cli_test)
dtof_test(test_signals test_signals.cpp)  # interrupted `dtofsim run`
target_link_libraries(test_signals PRIVATE dtof_cli_test)
dtof_test(test_output_paths test_output_paths.cpp)  # issue 9: only regular files replaced, all-or-none
target_link_libraries(test_output_paths PRIVATE dtof_cli_test)
dtof_test(test_scene_text test_scene_text.cpp)  # load_scene_text, hostile scene input
target_link_libraries(test_scene_text PRIVATE dtof_cli_test)
dtof_test(test_readout_run test_readout_run.cpp)  # issue 4 acceptance: readout of whole runs, plot
target_link_libraries(test_readout_run PRIVATE dtof_cli_test)
dtof_test(test_stress stress/test_stress.cpp)  # extreme scenes against analytic limits (docs/stress.md)
target_link_libraries(test_stress PRIVATE dtof_cli_test)
dtof_test(test_determinism test_determinism.cpp)
target_link_libraries(test_determinism PRIVATE dtof_cli_test)
dtof_test(test_dsipm_figures test_dsipm_figures.cpp)
target_link_libraries(test_dsipm_figures PRIVATE dtof_cli_test)

# scripts/plot.py's figures checked through matplotlib (tests/test_plots.py) in
# the first python3 that imports matplotlib, as `dtofsim plot` picks it; exit 77
# (skipped) where none does, a failure under $CI.
set(DTOF_PLOT_PYTHON python3)
foreach(py python3 /usr/bin/python3)
  execute_process(COMMAND ${py} -c "import matplotlib, numpy"
                  RESULT_VARIABLE rc OUTPUT_QUIET ERROR_QUIET)
  if(rc EQUAL 0)
    set(DTOF_PLOT_PYTHON ${py})
    break()
  endif()
endforeach()
add_test(NAME PlotScript.FiguresOfSeedScenes
         COMMAND ${DTOF_PLOT_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/test_plots.py
                 $<TARGET_FILE:dtofsim> ${PROJECT_SOURCE_DIR})
set_tests_properties(PlotScript.FiguresOfSeedScenes PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 300)
dtof_test(test_outputs test_outputs.cpp)  # issue 8: warnings, n/a figures, provenance, outputs, docs keys
target_link_libraries(test_outputs PRIVATE dtof_cli_test)
dtof_test(test_wave test_wave.cpp)  # --vcd-shots selection, stride, VCD writer
dtof_test(test_waveforms test_waveforms.cpp)  # issue 8: traced shots at both levels
foreach(t test_wave test_waveforms)
  target_link_libraries(${t} PRIVATE dtof_cli_test)
endforeach()
dtof_test(test_compare test_compare.cpp)  # issue 8: dtofsim compare DIR_A DIR_B
target_link_libraries(test_compare PRIVATE dtof_cli_test)

# Layers one way (models/CMakeLists.txt): no include from a lower layer into a
# higher one; the twin shows the check refuses a planted upward include.
add_test(NAME Layers.IncludesRunOneWay
         COMMAND ${CMAKE_COMMAND} -DMODELS=${PROJECT_SOURCE_DIR}/models
                 -P ${CMAKE_CURRENT_SOURCE_DIR}/layers/check_includes.cmake)
add_test(NAME Layers.AnUpwardIncludeFails
         COMMAND ${CMAKE_COMMAND} -DMODELS=${CMAKE_CURRENT_SOURCE_DIR}/layers/upward
                 -P ${CMAKE_CURRENT_SOURCE_DIR}/layers/check_includes.cmake)
# Passes only on the refusal naming the file and the include (exit code aside).
set_tests_properties(Layers.AnUpwardIncludeFails PROPERTIES PASS_REGULAR_EXPRESSION "physics/upward.hpp: #include \"scene/scene.hpp\" \\(layer physics may include: physics\\)")

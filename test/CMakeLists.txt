add_library(ipg_test_main STATIC kokkos_gtest_main.cpp)
target_link_libraries(ipg_test_main PUBLIC ipg_solvers GTest::gtest PRIVATE ipg_warnings)

function(ipg_gtest name)
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE ipg_test_main ipg_warnings)
  add_test(NAME ${name} COMMAND ${name})
  set_tests_properties(${name} PROPERTIES ENVIRONMENT "OMP_PROC_BIND=false" LABELS unit)
endfunction()

ipg_gtest(test_bspline)
ipg_gtest(test_constitutive)
ipg_gtest(test_transfers)
ipg_gtest(test_explicit)
ipg_gtest(test_implicit)
ipg_gtest(test_multigrid)

# Plain C++ tests (no Kokkos needed).
foreach(name test_scene_json test_io)
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE ipg_core GTest::gtest_main ipg_warnings)
  target_compile_definitions(${name} PRIVATE IPG_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  add_test(NAME ${name} COMMAND ${name} WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  set_tests_properties(${name} PROPERTIES LABELS unit)
endforeach()

add_executable(test_thread_consistency test_thread_consistency.cpp)
target_link_libraries(test_thread_consistency PRIVATE ipg_solvers ipg_warnings)
add_test(NAME test_thread_consistency COMMAND test_thread_consistency WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
set_tests_properties(test_thread_consistency PROPERTIES LABELS unit)

# The runner rejects bad scene files with a message naming the problem.
function(ipg_bad_scene name file regex)
  add_test(NAME ${name} COMMAND ipg-sim ${CMAKE_CURRENT_SOURCE_DIR}/data/${file} --out ${CMAKE_CURRENT_BINARY_DIR}/${name})
  set_tests_properties(${name} PROPERTIES WILL_FAIL FALSE PASS_REGULAR_EXPRESSION "${regex}" LABELS cli)
endfunction()
ipg_bad_scene(cli_negative_E bad_negative_E.json "scene error.*E: must be > 0")
ipg_bad_scene(cli_unknown_key bad_unknown_key.json "scene error.*substep_dtt.*substep_dt")
ipg_bad_scene(cli_malformed bad_malformed.json "scene error.*malformed JSON")
ipg_bad_scene(cli_outside_grid bad_outside_grid.json "scene error.*particles\\[0\\].*grid")

# The default scene runs end to end and writes its frames.
add_test(NAME cli_jelly_drop_short COMMAND jelly_drop --frames 3 --quiet --out ${CMAKE_CURRENT_BINARY_DIR}/jelly_short)
set_tests_properties(cli_jelly_drop_short PROPERTIES PASS_REGULAR_EXPRESSION "ok: [0-9]+ steps, 4 frames" LABELS cli)

# The stiff-impulse scene file runs with the implicit integrator at 20x the base step.
add_test(NAME cli_stiff_impulse_implicit
         COMMAND ipg-sim ${PROJECT_SOURCE_DIR}/scenes/stiff_impulse.json --dt 2e-3 --frames 1 --quiet
                 --out ${CMAKE_CURRENT_BINARY_DIR}/stiff_impulse)
set_tests_properties(cli_stiff_impulse_implicit PROPERTIES PASS_REGULAR_EXPRESSION "ok: 20 steps, 2 frames" LABELS cli)

# The benchmark harness's metrics, and its tools' refusal of a bad method.
add_executable(test_bench_metrics test_bench_metrics.cpp)
target_link_libraries(test_bench_metrics PRIVATE ipg_test_main ipg_bench ipg_warnings)
add_test(NAME test_bench_metrics COMMAND test_bench_metrics)
set_tests_properties(test_bench_metrics PROPERTIES ENVIRONMENT "OMP_PROC_BIND=false" LABELS unit)
add_test(NAME cli_bench_bad_method
         COMMAND stability_sweep --scene stiff_impulse --out ${CMAKE_CURRENT_BINARY_DIR}/bench_bad --method implicit:jvpp=fd)
set_tests_properties(cli_bench_bad_method PROPERTIES PASS_REGULAR_EXPRESSION "unknown option 'jvpp'" LABELS cli)

# Performance checks: the harness's stability and convergence claims, kept short.
add_executable(perf_checks perf_checks.cpp)
target_link_libraries(perf_checks PRIVATE ipg_test_main ipg_bench ipg_warnings)
add_test(NAME perf_checks COMMAND perf_checks)
set_tests_properties(perf_checks PROPERTIES ENVIRONMENT "OMP_PROC_BIND=false" LABELS perf)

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
ipg_gtest(test_plasticity)
ipg_gtest(test_boundaries)
ipg_gtest(test_materials)
ipg_gtest(test_transfers)
ipg_gtest(test_sparse_grid)
ipg_gtest(test_particle_exchange)
ipg_gtest(test_explicit)
ipg_gtest(test_implicit)
ipg_gtest(test_multigrid)
ipg_gtest(test_particle_filling)
ipg_gtest(test_model_input)
ipg_gtest(test_splat_renderer)

# Plain C++ tests (no Kokkos needed).
foreach(name test_scene_json test_io test_gaussian_ply test_gaussian_math test_model_preprocessing test_model_generator)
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
ipg_bad_scene(cli_too_many_particles bad_too_many_particles.json "scene error.*particles.*more than the 2\\^31 - 1")
# A scene that does not fit the memory (capped to 256 MB here; 8e6 particles need ~13 GB)
# is refused before anything is allocated, with the estimate.
add_test(NAME cli_memory_estimate
         COMMAND ${CMAKE_COMMAND} -E env IPG_MEMORY_LIMIT_MB=256
                 $<TARGET_FILE:ipg-sim> ${CMAKE_CURRENT_SOURCE_DIR}/data/big_cube.json --out ${CMAKE_CURRENT_BINARY_DIR}/big_cube)
set_tests_properties(cli_memory_estimate PROPERTIES
                     PASS_REGULAR_EXPRESSION "scene error: particles: a run of up to 8e\\+06 particles needs about [0-9.]+ GB of memory, but 0.268 GB are available"
                     LABELS cli)

# Runs that survive (issue 13): kill -9 at random moments and while frame and
# checkpoint files are being written, then --resume; a torn checkpoint skipped; a
# full disk (a file-size limit) stops the run with a message and no partial file; an
# output directory that cannot be created is refused before any work.
set(IPG_RESUME_SCENE ${CMAKE_CURRENT_SOURCE_DIR}/data/resume_jelly.json)
add_test(NAME cli_kill_resume_explicit
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/kill_resume.sh $<TARGET_FILE:ipg-sim> ${IPG_RESUME_SCENE}
                 ${CMAKE_CURRENT_BINARY_DIR}/kill_resume_explicit 9)
set_tests_properties(cli_kill_resume_explicit PROPERTIES PASS_REGULAR_EXPRESSION "all 9 frames identical" LABELS cli)
add_test(NAME cli_kill_resume_implicit
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/kill_resume.sh $<TARGET_FILE:ipg-sim> ${IPG_RESUME_SCENE}
                 ${CMAKE_CURRENT_BINARY_DIR}/kill_resume_implicit 6 --integrator implicit --dt 0.01)
set_tests_properties(cli_kill_resume_implicit PROPERTIES PASS_REGULAR_EXPRESSION "all 9 frames identical" LABELS cli)
add_test(NAME cli_resume_every_frame_implicit
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/resume_every_frame.sh $<TARGET_FILE:ipg-sim> ${IPG_RESUME_SCENE}
                 ${CMAKE_CURRENT_BINARY_DIR}/resume_every_frame --integrator implicit --dt 0.01)
set_tests_properties(cli_resume_every_frame_implicit PROPERTIES PASS_REGULAR_EXPRESSION "identical every time"
                     LABELS cli)
# The carried acceleration (a on the particles, and whether a^0 was computed) too.
add_test(NAME cli_resume_every_frame_carried_acceleration
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/resume_every_frame.sh $<TARGET_FILE:ipg-sim>
                 ${CMAKE_CURRENT_SOURCE_DIR}/data/resume_jelly_carried.json ${CMAKE_CURRENT_BINARY_DIR}/resume_carried)
set_tests_properties(cli_resume_every_frame_carried_acceleration PROPERTIES
                     PASS_REGULAR_EXPRESSION "identical every time" LABELS cli)
add_test(NAME cli_resume_skips_torn_checkpoint
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/resume_skips_corrupt.sh $<TARGET_FILE:ipg-sim> ${IPG_RESUME_SCENE}
                 ${CMAKE_CURRENT_BINARY_DIR}/resume_corrupt)
set_tests_properties(cli_resume_skips_torn_checkpoint PROPERTIES PASS_REGULAR_EXPRESSION "all 7 frames identical"
                     LABELS cli)
add_test(NAME cli_disk_full
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/disk_full.sh $<TARGET_FILE:ipg-sim> ${IPG_RESUME_SCENE}
                 ${CMAKE_CURRENT_BINARY_DIR}/disk_full)
set_tests_properties(cli_disk_full PROPERTIES PASS_REGULAR_EXPRESSION "disk full: stopped with a message" LABELS cli)
add_test(NAME cli_unwritable_out
         COMMAND ipg-sim ${IPG_RESUME_SCENE} --out ${CMAKE_CURRENT_SOURCE_DIR}/data/resume_jelly.json/out)
set_tests_properties(cli_unwritable_out PROPERTIES
                     PASS_REGULAR_EXPRESSION "error: cannot create output directory .*resume_jelly.json/out.*Not a directory"
                     LABELS cli)

# The default scene runs end to end and writes its frames.
add_test(NAME cli_jelly_drop_short COMMAND jelly_drop --frames 3 --quiet --out ${CMAKE_CURRENT_BINARY_DIR}/jelly_short)
set_tests_properties(cli_jelly_drop_short PROPERTIES PASS_REGULAR_EXPRESSION "ok: [0-9]+ steps, 4 frames" LABELS cli)

# A run renders its frames and compiles them into a video (ffmpeg).
add_test(NAME cli_render_video
         COMMAND jelly_drop --frames 2 --quiet --render_img --compile_video --image-size 96x64
                 --out ${CMAKE_CURRENT_BINARY_DIR}/render_video)
set_tests_properties(cli_render_video PROPERTIES PASS_REGULAR_EXPRESSION "ok: [0-9]+ steps, 3 frames.*images/, video.mp4"
                     LABELS cli)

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
add_test(NAME cli_bench_bad_repeats
         COMMAND stability_sweep --scene stiff_impulse --out ${CMAKE_CURRENT_BINARY_DIR}/bench_bad --repeats 0)
set_tests_properties(cli_bench_bad_repeats PROPERTIES PASS_REGULAR_EXPRESSION "--repeats must be at least 1" LABELS cli)
# Per-integrator steps and repeated runs: explicit only at k = 1, implicit only at
# k = 100, each timed twice (wall_runs lists both), free DOFs reported for implicit.
add_test(NAME cli_bench_repeats
         COMMAND bash -c "$<TARGET_FILE:stability_sweep> --scene stiff_impulse --out bench_repeats --frames 1 \
--explicit-ks 1 --implicit-ks 100 --repeats 2 --method explicit --method implicit --kokkos-threads=2 && \
python3 -c \"import csv; rows = [r for r in csv.DictReader(open('bench_repeats/runs.csv')) if r['method'] != 'reference']; \
assert [(r['method'], r['k']) for r in rows] == [('explicit', '1'), ('implicit', '100')], rows; \
assert all(len(r['wall_runs'].split(';')) == 2 for r in rows), rows; \
assert float(rows[1]['unknowns']) > 0 and rows[0]['unknowns'] == '', rows\"")
set_tests_properties(cli_bench_repeats PROPERTIES ENVIRONMENT "OMP_PROC_BIND=false" LABELS cli)

# Thread placement: without OMP_PROC_BIND / OMP_PLACES the tools re-execute with
# spread / threads, so Kokkos has nothing to warn about; opted out, it warns.
add_test(NAME cli_default_thread_placement
         COMMAND env -u OMP_PROC_BIND -u OMP_PLACES $<TARGET_FILE:stability_sweep> --scene stiff_impulse
                 --out ${CMAKE_CURRENT_BINARY_DIR}/bench_bad --print-cfl-k)
set_tests_properties(cli_default_thread_placement PROPERTIES PASS_REGULAR_EXPRESSION "^[0-9.]+"
                     FAIL_REGULAR_EXPRESSION "OMP_PROC_BIND" LABELS cli)
add_test(NAME cli_thread_placement_off
         COMMAND env -u OMP_PROC_BIND -u OMP_PLACES IPG_THREAD_PLACEMENT=off $<TARGET_FILE:stability_sweep>
                 --scene stiff_impulse --out ${CMAKE_CURRENT_BINARY_DIR}/bench_bad --print-cfl-k)
set_tests_properties(cli_thread_placement_off PROPERTIES PASS_REGULAR_EXPRESSION "OMP_PROC_BIND" LABELS cli)

# Performance checks: the harness's stability and convergence claims, kept short.
add_executable(perf_checks perf_checks.cpp)
target_link_libraries(perf_checks PRIVATE ipg_test_main ipg_bench ipg_warnings)
add_test(NAME perf_checks COMMAND perf_checks)
set_tests_properties(perf_checks PROPERTIES ENVIRONMENT "OMP_PROC_BIND=false" LABELS perf)

# Synthetic 3DGS models: ipg-make-model writes a 3DGS model folder (the fixture for the
# model runs and the third-party check below); a bad flag gives the usage and exit code 2.
add_test(NAME cli_make_model_plant
         COMMAND ipg-make-model --shape plant --count 20000 --sh-degree 3 --seed 1
                 --out ${CMAKE_CURRENT_BINARY_DIR}/synthetic_plant)
set_tests_properties(cli_make_model_plant PROPERTIES PASS_REGULAR_EXPRESSION "ok: plant, 20000 Gaussians, SH degree 3"
                     FIXTURES_SETUP synthetic_plant LABELS cli)
add_test(NAME cli_make_model_bad_flag
         COMMAND sh -c "\"$0\" --shape tree --out \"$1\" 2>&1; echo \"exit status $?\""
                 $<TARGET_FILE:ipg-make-model> ${CMAKE_CURRENT_BINARY_DIR}/bad_model)
set_tests_properties(cli_make_model_bad_flag PROPERTIES
                     PASS_REGULAR_EXPRESSION "unknown shape 'tree'.*usage: ipg-make-model.*exit status 2" LABELS cli)

# Our PLY opens in an independent third-party 3DGS tool, PlayCanvas' splat-transform
# (installed by scripts/setup_node_tools.sh), which must read the count and positions
# we wrote; and the check can fail. A missing tool fails the test: setup installs it.
find_program(IPG_NODE node REQUIRED)
set(IPG_SYNTHETIC_PLANT ${CMAKE_CURRENT_BINARY_DIR}/synthetic_plant)
set(IPG_PLY_CHECK ${IPG_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/third_party_ply_check.mjs
    --ply ${IPG_SYNTHETIC_PLANT}/point_cloud/iteration_30000/point_cloud.ply --info ${IPG_SYNTHETIC_PLANT}/model_info.json)
add_test(NAME third_party_ply_check COMMAND ${IPG_PLY_CHECK})
set_tests_properties(third_party_ply_check PROPERTIES FIXTURES_REQUIRED synthetic_plant
                     PASS_REGULAR_EXPRESSION "ok: splat-transform [0-9.]+ read 20000 Gaussians" LABELS cli)
add_test(NAME third_party_ply_check_wrong_count COMMAND ${IPG_PLY_CHECK} --count 19999)
set_tests_properties(third_party_ply_check_wrong_count PROPERTIES FIXTURES_REQUIRED synthetic_plant LABELS cli
                     PASS_REGULAR_EXPRESSION "FAIL.*count: the tool read 20000 Gaussians, expected 19999")

# PhysGaussian's ficus scene file, unchanged, on the generated plant: PhysGaussian's
# command line, both integrators (implicit at 20x the base step), PLY + HDF5 frames;
# a simulated PLY frame opens in the third-party tool; a malformed model is refused.
add_test(NAME cli_model_ficus_implicit
         COMMAND ipg-sim --model_path ${IPG_SYNTHETIC_PLANT} --config ${PROJECT_SOURCE_DIR}/scenes/ficus_physgaussian.json
                 --output_path ${CMAKE_CURRENT_BINARY_DIR}/ficus_implicit --output_ply --output_h5
                 --integrator implicit --dt 2e-3 --frames 1 --quiet)
set_tests_properties(cli_model_ficus_implicit PROPERTIES FIXTURES_REQUIRED synthetic_plant LABELS cli
                     PASS_REGULAR_EXPRESSION "ok: 20 steps, 2 frames .*frames/, frames.xdmf, ply/")
add_test(NAME cli_model_ficus_explicit
         COMMAND ipg-sim --model ${IPG_SYNTHETIC_PLANT}/point_cloud/iteration_30000/point_cloud.ply
                 ${PROJECT_SOURCE_DIR}/scenes/ficus_physgaussian.json --out ${CMAKE_CURRENT_BINARY_DIR}/ficus_explicit
                 --integrator explicit --frames 1 --quiet)
set_tests_properties(cli_model_ficus_explicit PROPERTIES FIXTURES_REQUIRED synthetic_plant FIXTURES_SETUP ficus_frames
                     LABELS cli PASS_REGULAR_EXPRESSION "ok: 400 steps, 2 frames .*ply/")
add_test(NAME third_party_ply_check_simulated_frame
         COMMAND ${IPG_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/third_party_ply_check.mjs
                 --ply ${CMAKE_CURRENT_BINARY_DIR}/ficus_explicit/ply/frame_000001.ply --count 19600 --sh-degree 3)
set_tests_properties(third_party_ply_check_simulated_frame PROPERTIES FIXTURES_REQUIRED ficus_frames LABELS cli
                     PASS_REGULAR_EXPRESSION "ok: splat-transform [0-9.]+ read 19600 Gaussians")
add_test(NAME cli_model_bad_ply
         COMMAND ipg-sim --model ${CMAKE_CURRENT_SOURCE_DIR}/data/bad_count.ply
                 ${PROJECT_SOURCE_DIR}/scenes/ficus_physgaussian.json --out ${CMAKE_CURRENT_BINARY_DIR}/bad_ply)
set_tests_properties(cli_model_bad_ply PROPERTIES LABELS cli
                     PASS_REGULAR_EXPRESSION "model error: PLY file '.*bad_count.ply'.*element 'vertex'.*truncated")
add_test(NAME cli_model_missing
         COMMAND ipg-sim ${PROJECT_SOURCE_DIR}/scenes/ficus_physgaussian.json --out ${CMAKE_CURRENT_BINARY_DIR}/no_model)
set_tests_properties(cli_model_missing PROPERTIES LABELS cli
                     PASS_REGULAR_EXPRESSION "scene error.*no particles.*--model PATH")

# The unit tests again under AddressSanitizer + UndefinedBehaviorSanitizer, and each
# fuzz target for 60 s (both built by scripts/build_checks.sh, which ./test.sh runs
# after the main build, into build-sanitize and build-fuzz beside this build).
if(NOT IPG_SANITIZE)
  add_test(NAME sanitize_unit_tests
           COMMAND ctest --test-dir ${CMAKE_BINARY_DIR}-sanitize -L unit --output-on-failure)
  set_tests_properties(sanitize_unit_tests PROPERTIES LABELS sanitize TIMEOUT 1800 ENVIRONMENT
    "ASAN_OPTIONS=detect_leaks=0:abort_on_error=1;UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1")
  foreach(target scene_json ply parameter_list)
    add_test(NAME fuzz_${target} COMMAND bash ${PROJECT_SOURCE_DIR}/scripts/run_fuzz.sh ${target} 60)
    set_tests_properties(fuzz_${target} PROPERTIES LABELS fuzz TIMEOUT 300
                         ENVIRONMENT "IPG_BUILD_DIR=${CMAKE_BINARY_DIR}")
  endforeach()
endif()

# Runs spread over MPI ranks (issue 14), label mpi: the same trajectories on 1, 2 and 4
# ranks (4 share this machine's 2 cores: correctness, not speed), migration, collective
# step decisions, and resume across rank counts. Open MPI refuses root without the
# two variables; CI runs as root.
add_executable(test_mpi test_mpi.cpp)
target_link_libraries(test_mpi PRIVATE ipg_test_main ipg_warnings)
add_executable(compare_frames compare_frames.cpp)
target_link_libraries(compare_frames PRIVATE ipg_core ipg_warnings)
set(IPG_MPI_ENVIRONMENT OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMP_NUM_THREADS=1
    OMP_PROC_BIND=false)
foreach(ranks 1 2 4)
  add_test(NAME test_mpi_${ranks}
           COMMAND ${MPIEXEC_EXECUTABLE} --oversubscribe --bind-to none ${MPIEXEC_NUMPROC_FLAG} ${ranks}
                   $<TARGET_FILE:test_mpi>)
  set_tests_properties(test_mpi_${ranks} PROPERTIES ENVIRONMENT "${IPG_MPI_ENVIRONMENT}" LABELS mpi
                       PROCESSORS 2 TIMEOUT 300)
endforeach()
add_test(NAME cli_mpi_runs
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/mpi_runs.sh ${MPIEXEC_EXECUTABLE} $<TARGET_FILE:ipg-sim>
                 $<TARGET_FILE:compare_frames> ${CMAKE_CURRENT_SOURCE_DIR}/data/mpi_crossing.json
                 ${CMAKE_CURRENT_BINARY_DIR}/mpi_runs)
set_tests_properties(cli_mpi_runs PROPERTIES PASS_REGULAR_EXPRESSION "mpi runs agree" LABELS mpi PROCESSORS 2
                     TIMEOUT 600)
# The same with the implicit integrator (E = 1e7, steps of 2e-3 s, an impulse).
add_test(NAME cli_mpi_runs_implicit
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/mpi_runs.sh ${MPIEXEC_EXECUTABLE} $<TARGET_FILE:ipg-sim>
                 $<TARGET_FILE:compare_frames> ${CMAKE_CURRENT_SOURCE_DIR}/data/mpi_crossing_implicit.json
                 ${CMAKE_CURRENT_BINARY_DIR}/mpi_runs_implicit)
set_tests_properties(cli_mpi_runs_implicit PROPERTIES PASS_REGULAR_EXPRESSION "mpi runs agree" LABELS mpi
                     PROCESSORS 2 TIMEOUT 600)
# A frame that cannot be written by the ranks' MPI-IO: every rank stops with the message.
add_test(NAME cli_mpi_write_error
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/mpi_write_error.sh ${MPIEXEC_EXECUTABLE} $<TARGET_FILE:ipg-sim>
                 $<TARGET_FILE:compare_frames> ${CMAKE_CURRENT_SOURCE_DIR}/data/mpi_crossing.json
                 ${CMAKE_CURRENT_BINARY_DIR}/mpi_write_error)
set_tests_properties(cli_mpi_write_error PROPERTIES PASS_REGULAR_EXPRESSION "mpi write error: stopped" LABELS mpi
                     PROCESSORS 2 TIMEOUT 300)
# A 3DGS model on 2 ranks against cli_model_ficus_explicit's 1-rank run.
add_test(NAME cli_mpi_model_ficus
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/mpi_model.sh ${MPIEXEC_EXECUTABLE} $<TARGET_FILE:ipg-sim>
                 $<TARGET_FILE:compare_frames> ${IPG_SYNTHETIC_PLANT}/point_cloud/iteration_30000/point_cloud.ply
                 ${PROJECT_SOURCE_DIR}/scenes/ficus_physgaussian.json ${CMAKE_CURRENT_BINARY_DIR}/ficus_explicit
                 ${CMAKE_CURRENT_BINARY_DIR}/mpi_model_ficus)
set_tests_properties(cli_mpi_model_ficus PROPERTIES FIXTURES_REQUIRED "synthetic_plant;ficus_frames" LABELS mpi
                     PROCESSORS 2 TIMEOUT 600 PASS_REGULAR_EXPRESSION "model on 2 ranks agrees")
# A scene too big for memory on 2 ranks: rank 0 refuses it, every rank stops with its message.
add_test(NAME cli_mpi_memory_estimate
         COMMAND ${CMAKE_COMMAND} -E env IPG_MEMORY_LIMIT_MB=256 ${IPG_MPI_ENVIRONMENT}
                 ${MPIEXEC_EXECUTABLE} --oversubscribe --bind-to none ${MPIEXEC_NUMPROC_FLAG} 2
                 $<TARGET_FILE:ipg-sim> ${CMAKE_CURRENT_SOURCE_DIR}/data/big_cube.json --out ${CMAKE_CURRENT_BINARY_DIR}/mpi_big_cube)
set_tests_properties(cli_mpi_memory_estimate PROPERTIES LABELS mpi TIMEOUT 120
                     PASS_REGULAR_EXPRESSION "scene error: particles: a run of up to 8e\\+06 particles needs about")

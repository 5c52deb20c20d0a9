# The benchmark harness (benchmarks/README.md): shared metrics, reference problems,
# and one executable per experiment. None of it includes the Trilinos solvers.
add_library(ipg_bench STATIC bench_common.cpp reference_problems.cpp)
target_include_directories(ipg_bench PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(ipg_bench PUBLIC ipg_solvers ipg_scenes PRIVATE ipg_warnings)

foreach(name stability_sweep bar_vibration cantilever rigid_motion scaling filling_throughput)
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE ipg_bench ipg_warnings)
endforeach()

# Memory bandwidth (STREAM triad) for the scaling experiment's bandwidth fraction.
add_executable(stream_triad stream_triad.cpp)
target_link_libraries(stream_triad PRIVATE ipg_core ipg_warnings)

# The 3DGS PLY reader's and writer's speed (plain C++).
add_executable(ply_load_throughput ply_load_throughput.cpp)
target_link_libraries(ply_load_throughput PRIVATE ipg_core ipg_warnings)

# The splat renderer's frame rate.
add_executable(render_throughput render_throughput.cpp)
target_link_libraries(render_throughput PRIVATE ipg_kernels ipg_warnings)

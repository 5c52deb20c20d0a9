# The scenes modelled on the paper's (shared by the drivers and the benchmarks).
add_library(ipg_scenes STATIC scenes.cpp)
target_link_libraries(ipg_scenes PUBLIC ipg_core PRIVATE ipg_warnings)
target_compile_definitions(ipg_scenes PRIVATE IPG_DEFAULT_SCENE_DIR="${PROJECT_SOURCE_DIR}/scenes")

add_library(ipg_driver_common STATIC driver_common.cpp)
target_link_libraries(ipg_driver_common PUBLIC ipg_solvers ipg_scenes PRIVATE ipg_warnings)

function(ipg_driver name source)
  add_executable(${name} ${source})
  target_link_libraries(${name} PRIVATE ipg_driver_common ipg_warnings)
endfunction()

ipg_driver(ipg-sim ipg_sim.cpp)
ipg_driver(jelly_drop jelly_drop.cpp)
ipg_driver(stiff_impulse stiff_impulse.cpp)
ipg_driver(pillow_drop pillow_drop.cpp)
ipg_driver(bread_tear bread_tear.cpp)

# The synthetic 3DGS models (plant, loaf, box, sphere) for tests, demos, benchmarks.
add_executable(ipg-make-model make_model.cpp)
target_link_libraries(ipg-make-model PRIVATE ipg_core ipg_warnings)

# A side-by-side splat preview PNG of PLY frames (a look without a 3DGS viewer).
add_executable(ipg-ply-preview ply_preview.cpp)
target_link_libraries(ipg-ply-preview PRIVATE ipg_core ipg_warnings)

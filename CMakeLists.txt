cmake_minimum_required(VERSION 3.18)
project(ipg_sim LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
option(IPG_WARNINGS_AS_ERRORS "Treat compiler warnings as errors" ON)
# AddressSanitizer + UndefinedBehaviorSanitizer on everything built here (the unit tests'
# build of scripts/build_checks.sh, in build-sanitize); Trilinos stays uninstrumented.
option(IPG_SANITIZE "Build with -fsanitize=address,undefined" OFF)
if(IPG_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

# Our code for the build machine's instruction set (AVX2/AVX-512 and FMA here: the
# explicit step 1.19x faster than the x86-64 baseline); Trilinos' libraries stay generic.
# Off for binaries that must run on other CPUs.
option(IPG_NATIVE_ARCH "Compile for the build machine's CPU (-march=native)" ON)
if(IPG_NATIVE_ARCH)
  include(CheckCXXCompilerFlag)
  check_cxx_compiler_flag(-march=native IPG_COMPILER_HAS_MARCH_NATIVE)
  if(IPG_COMPILER_HAS_MARCH_NATIVE)
    add_compile_options(-march=native)
  endif()
endif()

# --- Dependencies -----------------------------------------------------------
# Trilinos comes from scripts/setup_deps.sh (Debian's source package, built with
# Kokkos' OpenMP backend); pass -DTrilinos_DIR or CMAKE_PREFIX_PATH.
find_package(Trilinos REQUIRED COMPONENTS Kokkos KokkosKernels Teuchos Tpetra Belos Ifpack2 NOX MueLu Xpetra Amesos2)
message(STATUS "Trilinos ${Trilinos_VERSION} from ${Trilinos_DIR}")

# Kokkos must have the OpenMP backend: Debian's own Trilinos is Serial-only.
find_file(IPG_KOKKOS_CONFIG_HEADER KokkosCore_config.h PATHS ${Trilinos_INCLUDE_DIRS} NO_DEFAULT_PATH)
if(NOT IPG_KOKKOS_CONFIG_HEADER)
  message(FATAL_ERROR "KokkosCore_config.h not found under ${Trilinos_INCLUDE_DIRS}")
endif()
file(STRINGS "${IPG_KOKKOS_CONFIG_HEADER}" IPG_KOKKOS_OPENMP REGEX "^#define KOKKOS_ENABLE_OPENMP")
if(NOT IPG_KOKKOS_OPENMP)
  message(FATAL_ERROR
    "The Trilinos at ${Trilinos_DIR} has Kokkos without the OpenMP backend "
    "(${IPG_KOKKOS_CONFIG_HEADER} does not define KOKKOS_ENABLE_OPENMP). "
    "Debian's packaged Trilinos is Serial-only: run scripts/setup_deps.sh and point "
    "Trilinos_DIR at the prefix it prints.")
endif()

find_package(MPI REQUIRED COMPONENTS C CXX)
find_package(OpenMP REQUIRED COMPONENTS CXX)
set(HDF5_PREFER_PARALLEL ON)
find_package(HDF5 REQUIRED COMPONENTS C)
find_package(nlohmann_json 3 REQUIRED)
find_package(ZLIB REQUIRED)
find_package(GTest REQUIRED)

# Trilinos as one interface target; its headers are SYSTEM so that our warnings
# flags judge our code only.
add_library(ipg_trilinos INTERFACE)
target_include_directories(ipg_trilinos SYSTEM INTERFACE ${Trilinos_INCLUDE_DIRS} ${Trilinos_TPL_INCLUDE_DIRS})
target_link_libraries(ipg_trilinos INTERFACE ${Trilinos_LIBRARIES} ${Trilinos_TPL_LIBRARIES}
                      MPI::MPI_CXX OpenMP::OpenMP_CXX)

add_library(ipg_warnings INTERFACE)
target_compile_options(ipg_warnings INTERFACE -Wall -Wextra -Wpedantic -Wshadow=local
                       $<$<BOOL:${IPG_WARNINGS_AS_ERRORS}>:-Werror>)

# --- Layers -----------------------------------------------------------------
# core: data model and I/O. kernels: Kokkos kernels (never Tpetra/Belos/NOX).
# solvers: integrators; only implicit_*.cpp include the heavy Trilinos solvers.
add_library(ipg_core
  core/scene.cpp core/scene_json.cpp core/grid.cpp core/particles.cpp core/particle_builder.cpp
  core/frame_writer.cpp core/summary_writer.cpp core/png_writer.cpp core/splat_preview.cpp
  core/gaussian_ply.cpp core/gaussian_math.cpp core/model_preprocessing.cpp core/model_generator.cpp core/thread_placement.cpp core/camera.cpp
  core/resource_limits.cpp core/hdf5_util.cpp core/checkpoint.cpp)
target_include_directories(ipg_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_include_directories(ipg_core SYSTEM PUBLIC ${HDF5_C_INCLUDE_DIRS})
target_link_libraries(ipg_core PUBLIC ipg_trilinos ${HDF5_C_LIBRARIES} nlohmann_json::nlohmann_json
                      ZLIB::ZLIB PRIVATE ipg_warnings)

add_library(ipg_kernels kernels/transfers.cpp kernels/implicit_kernels.cpp kernels/grid_hierarchy.cpp kernels/particle_exchange.cpp
  kernels/particle_filling.cpp kernels/splat_renderer.cpp)
target_link_libraries(ipg_kernels PUBLIC ipg_core PRIVATE ipg_warnings)

add_library(ipg_solvers
  solvers/boundary_runtime.cpp solvers/simulation_state.cpp solvers/explicit_solver.cpp
  solvers/simulation.cpp solvers/integrator_factory.cpp solvers/newmark_problem.cpp solvers/model_input.cpp
  solvers/frame_renderer.cpp solvers/parameter_file.cpp solvers/state_checkpoint.cpp solvers/domain_decomposition.cpp
  solvers/free_dof_exchange.cpp
  # The translation units that compile Tpetra/Belos/Ifpack2/MueLu/NOX templates:
  solvers/implicit_linear_solver.cpp solvers/multigrid_preconditioner.cpp solvers/implicit_solver.cpp)
target_link_libraries(ipg_solvers PUBLIC ipg_kernels PRIVATE ipg_warnings)
# GCC 12's flow analysis flags code inlined from Trilinos' own templates (Tpetra's
# packNonStaticNew); those are not ours to fix, so that one check is off here.
set_source_files_properties(solvers/implicit_linear_solver.cpp solvers/multigrid_preconditioner.cpp
  solvers/implicit_solver.cpp PROPERTIES COMPILE_OPTIONS "-Wno-maybe-uninitialized")

add_subdirectory(drivers)
add_subdirectory(benchmarks)

enable_testing()
add_subdirectory(test)

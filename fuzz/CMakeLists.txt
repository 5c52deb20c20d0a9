# libFuzzer harnesses for the parsers of other people's files (built with clang, on its
# own: scripts/build_checks.sh configures it into build-fuzz). Each target compiles the
# parser's sources itself with -fsanitize=fuzzer,address,undefined.
cmake_minimum_required(VERSION 3.18)
project(ipg_fuzz LANGUAGES C CXX)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
find_package(nlohmann_json 3 REQUIRED)
find_package(MPI REQUIRED COMPONENTS CXX)
find_package(Teuchos REQUIRED)
set(ROOT ${CMAKE_CURRENT_SOURCE_DIR}/..)
set(IPG_FUZZ_FLAGS -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer
    -g -O1)

function(ipg_fuzzer name)
  add_executable(${name} ${ARGN})
  target_include_directories(${name} PRIVATE ${ROOT})
  target_compile_options(${name} PRIVATE ${IPG_FUZZ_FLAGS})
  target_link_options(${name} PRIVATE ${IPG_FUZZ_FLAGS})
  target_link_libraries(${name} PRIVATE nlohmann_json::nlohmann_json)
endfunction()

ipg_fuzzer(fuzz_scene_json fuzz_scene_json.cpp ${ROOT}/core/scene_json.cpp ${ROOT}/core/scene.cpp)
ipg_fuzzer(fuzz_ply fuzz_ply.cpp ${ROOT}/core/gaussian_ply.cpp)
ipg_fuzzer(fuzz_parameter_list fuzz_parameter_list.cpp ${ROOT}/solvers/parameter_file.cpp ${ROOT}/core/scene.cpp)
target_include_directories(fuzz_parameter_list SYSTEM PRIVATE ${Teuchos_INCLUDE_DIRS} ${Teuchos_TPL_INCLUDE_DIRS})
target_link_libraries(fuzz_parameter_list PRIVATE ${Teuchos_LIBRARIES} ${Teuchos_TPL_LIBRARIES} MPI::MPI_CXX)

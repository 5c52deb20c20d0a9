// The generic runner: ipg-sim SCENE.json --out DIR (PhysGaussian-style scene files).
#include "core/heap_tuning.hpp"
#include "core/scene_json.hpp"
#include "core/thread_placement.hpp"
#include "drivers/driver_common.hpp"
#include <Tpetra_Core.hpp>
#include <cstdio>

int main(int argc, char** argv) {
  ipg::apply_default_thread_placement(argv);
  ipg::keep_freed_heap_memory();
  Tpetra::ScopeGuard tpetra(&argc, &argv); // MPI and Kokkos
  const ipg::DriverArguments args = ipg::parse_driver_arguments(argc, argv, true, "out/ipg-sim");
  ipg::SceneDescription scene;
  try {
    std::vector<std::string> warnings;
    scene = ipg::load_scene_file(args.scene_file, args.allow_unknown_keys, &warnings);
    for (const std::string& w : warnings)
      std::fprintf(stderr, "warning: %s\n", w.c_str());
  } catch (const ipg::SceneError& e) {
    std::fprintf(stderr, "scene error in %s: %s\n", args.scene_file.c_str(), e.what());
    return 2;
  }
  return ipg::run_driver(scene, args);
}

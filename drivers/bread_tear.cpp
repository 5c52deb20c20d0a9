// The bread-like scene: a soft block (E = 2e3, nu = 0.3, density 200) pulled apart
// by two opposite prescribed translations of its ends at +-0.2 m/s.
//   bread_tear [--integrator explicit|implicit] [--dt S] [--frames N] [--out DIR]
#include "drivers/driver_common.hpp"
#include "drivers/scenes.hpp"
#include <Tpetra_Core.hpp>

int main(int argc, char** argv) {
  Tpetra::ScopeGuard tpetra(&argc, &argv); // MPI and Kokkos
  const ipg::DriverArguments args = ipg::parse_driver_arguments(argc, argv, false, "out/bread_tear");
  ipg::SceneDescription scene = ipg::bread_tear_scene();
  scene.output.render_png = true;
  return ipg::run_driver(scene, args);
}

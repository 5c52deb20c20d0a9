// The pillow-like scene (PhysGaussian's pillow2sofa): a soft heavy cushion (E = 1e4,
// nu = 0.3, density 2000) falls under g = -5 onto a fixed slab.
//   pillow_drop [--integrator explicit|implicit] [--dt S] [--frames N] [--out DIR]
#include "drivers/driver_common.hpp"
#include "drivers/scenes.hpp"
#include <Tpetra_Core.hpp>

int main(int argc, char** argv) {
  Tpetra::ScopeGuard tpetra(&argc, &argv); // MPI and Kokkos
  const ipg::DriverArguments args = ipg::parse_driver_arguments(argc, argv, false, "out/pillow_drop");
  ipg::SceneDescription scene = ipg::pillow_drop_scene();
  scene.output.render_png = true;
  return ipg::run_driver(scene, args);
}

// The stiff-impulse scene, modelled on PhysGaussian's ficus: a tall stiff plant
// (E = 2e6, nu = 0.4, density 200, a lighter crown of density 70) whose pot is held
// by a fixed cuboid, struck once sideways (scenes/stiff_impulse.json is the same
// scene for ipg-sim).
//   stiff_impulse [--integrator explicit|implicit] [--dt S] [--frames N] [--out DIR]
#include "drivers/driver_common.hpp"
#include "drivers/scenes.hpp"
#include <Tpetra_Core.hpp>

int main(int argc, char** argv) {
  Tpetra::ScopeGuard tpetra(&argc, &argv); // MPI and Kokkos
  const ipg::DriverArguments args = ipg::parse_driver_arguments(argc, argv, false, "out/stiff_impulse");
  ipg::SceneDescription scene = ipg::stiff_impulse_scene();
  scene.output.render_png = true;
  return ipg::run_driver(scene, args);
}

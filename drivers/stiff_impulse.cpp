// The stiff-impulse scene, modelled on PhysGaussian's ficus: a tall stiff plant
// (E = 2e6, nu = 0.4, density 200, a lighter crown of density 70) whose pot is held
// by a fixed cuboid, struck once sideways.
//   stiff_impulse [--integrator explicit|implicit] [--dt S] [--frames N] [--out DIR]
#include "drivers/driver_common.hpp"

// The scene is scenes/stiff_impulse.json; this driver adds the side-view PNGs.
int main(int argc, char** argv) {
  return ipg::run_scene_driver(argc, argv, "stiff_impulse");
}

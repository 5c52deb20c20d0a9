// The pillow-like scene (PhysGaussian's pillow2sofa): a soft heavy cushion (E = 1e4,
// nu = 0.3, density 2000) falls under g = -5 onto a fixed slab.
//   pillow_drop [--integrator explicit|implicit] [--dt S] [--frames N] [--out DIR]
#include "drivers/driver_common.hpp"

// The scene is scenes/pillow_drop.json; this driver adds the side-view PNGs.
int main(int argc, char** argv) {
  return ipg::run_scene_driver(argc, argv, "pillow_drop");
}

// The default scene: an elastic jelly cube dropped onto the domain floor.
//   jelly_drop [--integrator explicit|implicit] [--dt S] [--frames N] [--out DIR]
#include "drivers/driver_common.hpp"

// The scene is scenes/jelly_drop.json; this driver adds the side-view PNGs.
int main(int argc, char** argv) {
  return ipg::run_scene_driver(argc, argv, "jelly_drop");
}

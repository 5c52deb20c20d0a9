// The bread-like scene: a soft block (E = 2e3, nu = 0.3, density 200) pulled apart
// by two opposite prescribed translations of its ends at +-0.2 m/s.
//   bread_tear [--integrator explicit|implicit] [--dt S] [--frames N] [--out DIR]
#include "drivers/driver_common.hpp"

// The scene is scenes/bread_tear.json; this driver adds the side-view PNGs.
int main(int argc, char** argv) {
  return ipg::run_scene_driver(argc, argv, "bread_tear");
}

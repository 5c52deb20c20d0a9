#pragma once
// Shared command line for the scene executables:
//   DRIVER [--out DIR] [--integrator explicit|implicit] [--dt S] [--frames N] [--quiet]
// plus Kokkos' own flags (--kokkos-threads=N; OMP_NUM_THREADS also works).
#include "core/scene.hpp"
#include "solvers/simulation.hpp"
#include <string>

namespace ipg {

struct DriverArguments {
  std::string out_dir;
  std::string scene_file; // ipg-sim only
  std::string integrator, preconditioner, jvp;
  double dt = 0;
  int frames = -1;
  bool quiet = false;
  bool allow_unknown_keys = false;
};

// Parses the flags above; exits with a usage message on an unknown flag.
DriverArguments parse_driver_arguments(int argc, char** argv, bool wants_scene_file,
                                       const std::string& default_out);
// Applies --integrator/--dt/--frames/... overrides to the scene (validated again).
void apply_overrides(SceneDescription& scene, const DriverArguments& args);
// Runs the scene and prints where the output went; returns the process exit code.
int run_driver(SceneDescription scene, const DriverArguments& args);

} // namespace ipg

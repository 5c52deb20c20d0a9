#pragma once
// Shared command line of the executables:
//   DRIVER [--out DIR] [--integrator explicit|implicit] [--dt S] [--frames N]
//          [--preconditioner P] [--jvp exact|fd] [--quiet] [--resume]
//   ipg-sim SCENE.json | --config SCENE.json  [--model PATH] [--ply-format F]
//          [--output_ply] [--output_h5] [--allow-unknown-keys]  (+ the flags above)
// PhysGaussian's spellings --model_path, --output_path and --config work too.
// Kokkos' own flags (--kokkos-threads=N; OMP_NUM_THREADS also works) pass through.
#include "core/scene.hpp"
#include "solvers/simulation.hpp"
#include <string>
#include <vector>

namespace ipg {

struct DriverArguments {
  std::string out_dir;
  std::string scene_file; // ipg-sim only
  std::string model_path; // ipg-sim only: a 3DGS .ply or model folder
  std::string ply_format;
  bool ply_format_given = false;
  std::string integrator, preconditioner, jvp;
  double dt = 0;
  int frames = -1;
  bool quiet = false;
  bool resume = false; // --resume: continue from the newest checkpoint in out_dir
  bool allow_unknown_keys = false;
  // PhysGaussian's output switches: when either is given only the named outputs are
  // written; when neither is, HDF5 frames and (with a model) PLY frames both are.
  bool output_ply = false, output_h5 = false;
  // The splat render (--render_img, --compile_video, --white_bg, --image-size, --fov,
  // --camera).
  bool render_img = false, compile_video = false, white_bg = false;
  int image_width = 0, image_height = 0;
  double fov_degrees = 0;
  static constexpr int kNoCameraOverride = -2;
  int camera_index = kNoCameraOverride; // --camera: the scene's default_camera_index
  std::vector<std::string> warnings;    // accepted flags without effect here
};

// Parses the flags above; exits with a usage message (code 2) on a bad one.
DriverArguments parse_driver_arguments(int argc, char** argv, bool is_runner, const std::string& default_out);
// Applies --integrator/--dt/--frames/... overrides to the scene (validated again).
void apply_overrides(SceneDescription& scene, const DriverArguments& args);
// Runs the scene (with the model, if one is given) and prints where the output went;
// returns the process exit code (0 ok, 1 the run failed, 2 bad input).
int run_driver(SceneDescription scene, const DriverArguments& args);
// A scene driver's whole main: scenes/NAME.json with side-view PNGs.
int run_scene_driver(int argc, char** argv, const std::string& name);

} // namespace ipg

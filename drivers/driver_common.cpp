#include "drivers/driver_common.hpp"
#include "core/gaussian_ply.hpp"
#include "core/heap_tuning.hpp"
#include "core/thread_placement.hpp"
#include "drivers/scenes.hpp"
#include <Tpetra_Core.hpp>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <stdexcept>

namespace ipg {
namespace {

[[noreturn]] void usage(const char* program, bool is_runner, const std::string& problem) {
  if (!problem.empty()) std::fprintf(stderr, "error: %s\n", problem.c_str());
  std::fprintf(stderr,
               "usage: %s %s[--out DIR] [--integrator explicit|implicit] [--dt SECONDS] [--frames N]\n"
               "       [--preconditioner NAME] [--jvp exact|fd] [--quiet] [--resume] [--kokkos-threads=N]\n"
               "       [--render_img] [--compile_video] [--white_bg] [--image-size W[xH]] [--fov DEGREES]\n"
               "       [--camera N (default_camera_index)]\n",
               program, is_runner ? "SCENE.json | --config SCENE.json " : "");
  if (is_runner)
    std::fprintf(stderr, "       [--model PLY_OR_MODEL_DIR] [--ply-format binary|big_endian|ascii]\n"
                         "       [--output_ply] [--output_h5] [--allow-unknown-keys]\n"
                         "       (PhysGaussian's --model_path, --output_path, --config also work)\n");
  std::exit(2);
}

} // namespace

DriverArguments parse_driver_arguments(int argc, char** argv, bool is_runner, const std::string& default_out) {
  DriverArguments args;
  args.out_dir = default_out;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&](const char* name) -> std::string {
      if (i + 1 >= argc) usage(argv[0], is_runner, std::string(name) + " needs a value");
      return argv[++i];
    };
    auto number = [&](const char* name) {
      const std::string text = value(name);
      try {
        std::size_t used = 0;
        const double x = std::stod(text, &used);
        if (used != text.size() || !std::isfinite(x)) throw std::invalid_argument(text);
        return x;
      } catch (const std::exception&) {
        usage(argv[0], is_runner, std::string(name) + " expects a number, got '" + text + "'");
      }
    };
    if (a == "--out" || (is_runner && a == "--output_path"))
      args.out_dir = value(a.c_str());
    else if (a == "--integrator")
      args.integrator = value("--integrator");
    else if (a == "--preconditioner")
      args.preconditioner = value("--preconditioner");
    else if (a == "--jvp")
      args.jvp = value("--jvp");
    else if (a == "--dt") {
      args.dt = number("--dt");
      if (!(args.dt > 0)) usage(argv[0], is_runner, "--dt must be > 0");
    } else if (a == "--frames") {
      const double frames = number("--frames");
      if (frames < 0 || frames > 1e7 || std::floor(frames) != frames)
        usage(argv[0], is_runner, "--frames expects an integer in [0, 1e7]");
      args.frames = static_cast<int>(frames);
    } else if (a == "--quiet")
      args.quiet = true;
    else if (a == "--resume")
      args.resume = true;
    else if (is_runner && a == "--allow-unknown-keys")
      args.allow_unknown_keys = true;
    else if (is_runner && (a == "--model" || a == "--model_path"))
      args.model_path = value(a.c_str());
    else if (is_runner && a == "--config") {
      if (!args.scene_file.empty()) usage(argv[0], true, "two scene files given");
      args.scene_file = value("--config");
    } else if (is_runner && a == "--ply-format") {
      args.ply_format = value("--ply-format");
      args.ply_format_given = true;
    } else if (is_runner && a == "--output_ply")
      args.output_ply = true;
    else if (is_runner && a == "--output_h5")
      args.output_h5 = true;
    else if (a == "--render_img")
      args.render_img = true;
    else if (a == "--compile_video")
      args.render_img = args.compile_video = true;
    else if (a == "--white_bg")
      args.white_bg = true;
    else if (a == "--image-size") {
      const std::string text = value("--image-size");
      int w = 0, h = 0;
      char x = 0, rest = 0;
      const int read = std::sscanf(text.c_str(), "%d%c%d%c", &w, &x, &h, &rest);
      if (!((read == 3 && x == 'x') || read == 1) || w < 1 || w > 16384 || (read == 3 && (h < 1 || h > 16384)))
        usage(argv[0], is_runner, "--image-size expects W or WxH in [1, 16384], got '" + text + "'");
      args.image_width = w;
      args.image_height = read == 3 ? h : w;
    } else if (a == "--fov") {
      args.fov_degrees = number("--fov");
      if (!(args.fov_degrees > 0 && args.fov_degrees < 180))
        usage(argv[0], is_runner, "--fov expects degrees in (0, 180)");
    } else if (a == "--camera") {
      const double index = number("--camera");
      if (index < -1 || index > 1e6 || std::floor(index) != index)
        usage(argv[0], is_runner, "--camera expects a camera index (>= 0) or -1 (the orbit camera)");
      args.camera_index = static_cast<int>(index);
    } else if (is_runner && a == "--debug")
      args.warnings.push_back("--debug is accepted for PhysGaussian's command line but has no effect");
    else if (a == "--help" || a == "-h")
      usage(argv[0], is_runner, "");
    else if (a.rfind("--kokkos", 0) == 0)
      continue; // consumed by Kokkos
    else if (is_runner && args.scene_file.empty() && a.rfind("--", 0) != 0)
      args.scene_file = a;
    else
      usage(argv[0], is_runner, "unknown argument '" + a + "'");
  }
  if (is_runner && args.scene_file.empty()) usage(argv[0], true, "no scene file given");
  return args;
}

void apply_overrides(SceneDescription& scene, const DriverArguments& args) {
  if (args.integrator == "explicit")
    scene.integrator = Integrator::Explicit;
  else if (args.integrator == "implicit")
    scene.integrator = Integrator::Implicit;
  else if (!args.integrator.empty())
    throw SceneError("--integrator", "expected explicit or implicit, got '" + args.integrator + "'");
  if (args.dt != 0) rescale_time_step(scene, args.dt);
  if (args.frames >= 0) scene.frame_num = args.frames;
  if (!args.preconditioner.empty()) scene.implicit.preconditioner = args.preconditioner;
  if (!args.jvp.empty()) scene.implicit.jvp = args.jvp;
  if (!args.model_path.empty()) scene.model_path = args.model_path;
  if (args.ply_format_given) scene.output.ply_format = args.ply_format;
  if (args.output_ply && scene.model_path.empty())
    throw SceneError("--output_ply", "PLY frames need a 3DGS model (--model PATH)");
  if (args.render_img) scene.output.render_img = true;
  if (args.compile_video) scene.output.compile_video = true;
  if (args.white_bg) scene.output.white_bg = true;
  if (args.image_width > 0) {
    scene.output.image_width = args.image_width;
    scene.output.image_height = args.image_height;
  }
  if (args.fov_degrees > 0) scene.output.fov_degrees = args.fov_degrees;
  if (args.camera_index != DriverArguments::kNoCameraOverride)
    scene.camera.default_camera_index = args.camera_index;
  if (args.output_ply || args.output_h5) {
    scene.output.write_frames = args.output_h5;
    scene.output.write_ply = args.output_ply;
  }
  validate_scene(scene);
}

int run_driver(SceneDescription scene, const DriverArguments& args) {
  // A file-size limit (ulimit -f) then fails the write with EFBIG, which the run
  // reports like a full disk, instead of killing the process mid-file.
  std::signal(SIGXFSZ, SIG_IGN);
  // Under mpirun every rank runs this; rank 0 speaks (errors reach every rank alike).
  const bool speaks = Tpetra::getDefaultComm()->getRank() == 0;
  if (!speaks) std::freopen("/dev/null", "w", stdout);
  auto report = [&](const char* kind, const char* what) {
    if (speaks) std::fprintf(stderr, "%s%s\n", kind, what);
  };
  for (const std::string& warning : args.warnings)
    report("warning: ", warning.c_str());
  try {
    apply_overrides(scene, args);
    RunOptions options;
    options.out_dir = args.out_dir;
    options.progress = !args.quiet;
    options.resume = args.resume;
    const RunSummary summary = run_simulation(scene, options);
    if (summary.output_failed) report("error: ", summary.output_failure.c_str());
    if (summary.resumed_from_frame >= 0) std::printf("resumed from frame %d\n", summary.resumed_from_frame);
    std::printf("%s: %d steps, %d frames in %s (summary.json, steps.csv%s%s%s)\n",
                summary.diverged || summary.output_failed ? "FAILED" : "ok", summary.steps, summary.frames_written,
                args.out_dir.c_str(), scene.output.write_frames ? ", frames/, frames.xdmf" : "",
                !scene.model_path.empty() && scene.output.write_ply ? ", ply/" : "",
                scene.output.render_img ? (scene.output.compile_video ? ", images/, video.mp4" : ", images/")
                                        : "");
    return summary.diverged || summary.output_failed ? 1 : 0;
  } catch (const SceneError& e) {
    report("scene error: ", e.what());
    return 2;
  } catch (const PlyError& e) {
    report("model error: ", e.what());
    return 2;
  } catch (const std::exception& e) {
    report("error: ", e.what());
    return 1;
  }
}

int run_scene_driver(int argc, char** argv, const std::string& name) {
  apply_default_thread_placement(argv);
  keep_freed_heap_memory();
  Tpetra::ScopeGuard tpetra(&argc, &argv); // MPI and Kokkos
  const DriverArguments args = parse_driver_arguments(argc, argv, false, "out/" + name);
  SceneDescription scene;
  try {
    scene = named_scene(name);
  } catch (const SceneError& e) {
    std::fprintf(stderr, "scene error in %s/%s.json: %s\n", scene_directory().c_str(), name.c_str(), e.what());
    return 2;
  }
  scene.output.render_png = true;
  return run_driver(scene, args);
}

} // namespace ipg

#include "drivers/driver_common.hpp"
#include <cstdio>
#include <cstdlib>
#include <stdexcept>

namespace ipg {
namespace {

[[noreturn]] void usage(const char* program, bool wants_scene_file, const std::string& problem) {
  if (!problem.empty()) std::fprintf(stderr, "error: %s\n", problem.c_str());
  std::fprintf(stderr,
               "usage: %s %s[--out DIR] [--integrator explicit|implicit] [--dt SECONDS] [--frames N]\n"
               "       [--preconditioner NAME] [--jvp exact|fd] [--quiet]%s [--kokkos-threads=N]\n",
               program, wants_scene_file ? "SCENE.json " : "", wants_scene_file ? " [--allow-unknown-keys]" : "");
  std::exit(2);
}

} // namespace

DriverArguments parse_driver_arguments(int argc, char** argv, bool wants_scene_file,
                                       const std::string& default_out) {
  DriverArguments args;
  args.out_dir = default_out;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&](const char* name) -> std::string {
      if (i + 1 >= argc) usage(argv[0], wants_scene_file, std::string(name) + " needs a value");
      return argv[++i];
    };
    auto number = [&](const char* name) {
      const std::string text = value(name);
      try {
        std::size_t used = 0;
        const double x = std::stod(text, &used);
        if (used != text.size()) throw std::invalid_argument(text);
        return x;
      } catch (const std::exception&) {
        usage(argv[0], wants_scene_file, std::string(name) + " expects a number, got '" + text + "'");
      }
    };
    if (a == "--out")
      args.out_dir = value("--out");
    else if (a == "--integrator")
      args.integrator = value("--integrator");
    else if (a == "--preconditioner")
      args.preconditioner = value("--preconditioner");
    else if (a == "--jvp")
      args.jvp = value("--jvp");
    else if (a == "--dt")
      args.dt = number("--dt");
    else if (a == "--frames")
      args.frames = static_cast<int>(number("--frames"));
    else if (a == "--quiet")
      args.quiet = true;
    else if (a == "--allow-unknown-keys" && wants_scene_file)
      args.allow_unknown_keys = true;
    else if (a == "--help" || a == "-h")
      usage(argv[0], wants_scene_file, "");
    else if (a.rfind("--kokkos", 0) == 0)
      continue; // consumed by Kokkos
    else if (wants_scene_file && args.scene_file.empty() && a.rfind("--", 0) != 0)
      args.scene_file = a;
    else
      usage(argv[0], wants_scene_file, "unknown argument '" + a + "'");
  }
  if (wants_scene_file && args.scene_file.empty()) usage(argv[0], true, "no scene file given");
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
  validate_scene(scene);
}

int run_driver(SceneDescription scene, const DriverArguments& args) {
  try {
    apply_overrides(scene, args);
    RunOptions options;
    options.out_dir = args.out_dir;
    options.progress = !args.quiet;
    const RunSummary summary = run_simulation(scene, options);
    std::printf("%s: %d steps, %d frames in %s (summary.json, steps.csv, frames/, frames.xdmf)\n",
                summary.diverged ? "FAILED" : "ok", summary.steps, summary.frames_written, args.out_dir.c_str());
    return summary.diverged ? 1 : 0;
  } catch (const SceneError& e) {
    std::fprintf(stderr, "scene error: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  }
}

} // namespace ipg

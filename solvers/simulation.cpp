#include "solvers/simulation.hpp"
#include "core/frame_writer.hpp"
#include "core/png_writer.hpp"
#include "core/splat_preview.hpp"
#include "core/summary_writer.hpp"
#include "solvers/frame_renderer.hpp"
#include "solvers/integrator_factory.hpp"
#include "solvers/model_input.hpp"
#include "solvers/simulation_state.hpp"
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <stdexcept>

namespace ipg {
namespace {

double total_mass(const Particles& particles) {
  auto mass = particles.mass;
  double sum = 0;
  Kokkos::parallel_reduce(
      "ipg::total_mass", Kokkos::RangePolicy<ExecSpace>(0, particles.count),
      KOKKOS_LAMBDA(const int p, double& s) { s += mass(p); }, sum);
  return sum;
}

std::string format_seconds(double s) {
  char buf[32];
  if (s < 90)
    std::snprintf(buf, sizeof buf, "%.0fs", s);
  else if (s < 5400)
    std::snprintf(buf, sizeof buf, "%.1fmin", s / 60);
  else
    std::snprintf(buf, sizeof buf, "%.1fh", s / 3600);
  return buf;
}

void write_step_csv(const std::string& path, const std::vector<StepRecord>& records) {
  std::string text = "step,time,dt,bmf,newton_iterations,linear_iterations,backtracks,"
                     "rejected_before,residual_ratio,wall_seconds,unknowns\n";
  char line[256];
  for (const StepRecord& r : records) {
    std::snprintf(line, sizeof line, "%d,%.9g,%.6g,%.6g,%d,%d,%d,%d,%.3e,%.6f,%lld\n", r.step, r.time, r.dt, r.bmf,
                  r.newton_iterations, r.linear_iterations, r.backtracks, r.rejected_before, r.residual_ratio,
                  r.wall_seconds, r.unknowns);
    text += line;
  }
  write_file_atomically(path, text);
}

nlohmann::json summary_json(const SceneDescription& scene, const RunSummary& s) {
  nlohmann::json j;
  j["scene"] = scene.name;
  j["integrator"] = s.integrator;
  j["particles"] = s.particle_count;
  j["dt"] = s.base_dt;
  j["cfl_dt_estimate"] = s.cfl_dt;
  j["min_dt"] = s.min_dt;
  j["steps"] = s.steps;
  j["rejected_steps"] = s.rejected_steps;
  j["frames_written"] = s.frames_written;
  j["simulated_time"] = s.simulated_time;
  j["wall_seconds"] = s.wall_seconds;
  j["phase_seconds"] = s.phase_seconds;
  j["newton_iterations"] = s.total_newton;
  j["linear_iterations"] = s.total_linear;
  if (mean_unknowns(s) > 0) j["mean_unknowns"] = mean_unknowns(s);
  j["diverged"] = s.diverged;
  j["timed_out"] = s.timed_out;
  if (!s.failure.empty()) j["failure"] = s.failure;
  return j;
}

// A host copy of a per-particle View with particle p moved to row id(p).
template <class View, class Ids> auto in_input_order(const View& view, const Ids& id) {
  const auto stored = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), view);
  auto out = Kokkos::create_mirror(stored); // a separate allocation, same extents
  const std::size_t row = stored.extent(0) > 0 ? stored.size() / stored.extent(0) : 0;
  for (std::size_t q = 0; q < stored.extent(0); ++q)
    std::copy_n(stored.data() + q * row, row, out.data() + static_cast<std::size_t>(id(q)) * row);
  return out;
}
// Per particle cov = F cov0 F^T (count x 9, row-major) from host copies of F and cov0.
template <class Matrices> std::vector<double> deformed_covariances(const Matrices& f, const Matrices& cov0) {
  const std::size_t count = f.extent(0);
  std::vector<double> cov(9 * count);
  for (std::size_t i = 0; i < count; ++i) {
    Mat3 fm, c0;
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) {
        fm(a, b) = f(i, a, b);
        c0(a, b) = cov0(i, a, b);
      }
    const Mat3 c = fm * c0 * transpose(fm);
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b)
        cov[9 * i + 3 * a + b] = c(a, b);
  }
  return cov;
}

} // namespace

void write_state_frame(const SimulationState& state, const std::string& out_dir, int index, double time,
                       const FrameOutputs& outputs) {
  if (outputs.model) {
    outputs.model->update(state, index);
    if (outputs.write_ply) outputs.model->write_ply(index);
  }
  if (outputs.renderer && outputs.model) outputs.renderer->render(outputs.model->model(), index);
  FrameWriter* frames = outputs.frames;
  // The particles' own Gaussians, for the preview and for a render without a model.
  const bool particle_render = outputs.renderer && !outputs.model;
  if (!frames && !state.scene.output.render_png && !particle_render) return;
  const Particles& p = state.particles;
  const auto id = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p.id);
  const auto x = in_input_order(p.x, id);
  const auto v = in_input_order(p.v, id);
  const auto f = in_input_order(p.F, id);
  const auto cov0 = in_input_order(p.cov0, id);
  const auto mass = in_input_order(p.mass, id);
  const auto vol0 = in_input_order(p.volume0, id);
  const auto material = in_input_order(p.material, id);
  // The Gaussian's covariance follows the deformation; the current volume is J V0.
  const std::vector<double> cov = deformed_covariances(f, cov0);
  std::vector<double> volume(p.count);
  for (int i = 0; i < p.count; ++i) {
    Mat3 fm;
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b)
        fm(a, b) = f(i, a, b);
    volume[i] = determinant(fm) * vol0(i);
  }
  FrameData frame;
  frame.count = p.count;
  frame.time = time;
  frame.frame_index = index;
  frame.x = x.data();
  frame.v = v.data();
  frame.F = f.data();
  frame.cov = cov.data();
  frame.mass = mass.data();
  frame.volume = volume.data();
  frame.material = material.data();
  if (frames) frames->write(frame);
  if (!state.scene.output.render_png && !particle_render) return;
  const auto colour = in_input_order(p.colour, id);
  const auto opacity = in_input_order(p.opacity, id);
  SplatInput splats;
  splats.count = p.count;
  splats.x = x.data();
  splats.cov = cov.data();
  splats.colour = colour.data();
  splats.colour_stride = p.colour_coefficients;
  splats.opacity = opacity.data();
  splats.domain = state.grid.lim;
  if (particle_render) outputs.renderer->render(splats, index);
  if (state.scene.output.render_png) {
    const int size = state.scene.output.png_size;
    char name[64];
    std::snprintf(name, sizeof name, "/preview/frame_%06d.png", index);
    std::filesystem::create_directories(out_dir + "/preview");
    write_png_rgb(out_dir + name, size, size, render_splat_preview(splats, size));
  }
}

RunSummary run_simulation(const SceneDescription& scene, const RunOptions& options) {
  const auto wall_start = std::chrono::steady_clock::now();
  auto elapsed = [&] {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start).count();
  };
  SimulationState state(scene, options.progress);
  if (options.initialise) options.initialise(state);
  std::unique_ptr<TimeIntegrator> integrator = make_integrator(state);
  RunSummary summary;
  summary.integrator = integrator->name();
  summary.base_dt = scene.substep_dt;
  summary.min_dt = scene.substep_dt;
  summary.particle_count = state.particles.count;
  summary.cfl_dt = integrator->cfl_dt();
  const double mass_total = total_mass(state.particles);
  const bool has_out_dir = !options.out_dir.empty();
  std::unique_ptr<FrameWriter> writer;
  std::unique_ptr<ModelFrameWriter> model_writer;
  std::unique_ptr<FrameRenderer> renderer;
  if (has_out_dir) std::filesystem::create_directories(options.out_dir);
  if (has_out_dir && scene.output.write_frames)
    writer = std::make_unique<FrameWriter>(options.out_dir, scene.output.write_xdmf);
  const bool rendering = has_out_dir && scene.output.render_img;
  if (has_out_dir && state.model && (scene.output.write_ply || rendering))
    model_writer =
        std::make_unique<ModelFrameWriter>(state.model, options.out_dir, ply_format(scene.output.ply_format));
  if (rendering)
    renderer = std::make_unique<FrameRenderer>(scene, state.model.get(), options.out_dir, options.progress);
  FrameOutputs outputs;
  outputs.frames = writer.get();
  outputs.model = model_writer.get();
  outputs.write_ply = scene.output.write_ply;
  outputs.renderer = renderer.get();
  const bool writing = writer || model_writer || renderer || (has_out_dir && scene.output.render_png);
  if (writing) {
    write_state_frame(state, options.out_dir, 0, 0.0, outputs);
    ++summary.frames_written;
  }
  if (options.on_frame) options.on_frame(state, 0, 0.0);
  if (options.progress)
    std::fprintf(stderr, "[ipg] %s: %d particles, %s integrator, dt %.3g s (CFL estimate %.3g s), %d frames\n",
                 scene.name.c_str(), state.particles.count, summary.integrator.c_str(), scene.substep_dt,
                 integrator->cfl_dt(), scene.frame_num);

  const ImplicitSettings& control = scene.implicit;
  double dt = scene.substep_dt, t = 0;
  int easy_steps = 0, halvings = 0, rejected_since_accept = 0;
  double last_report = -1;
  const double t_final = scene.frame_num * scene.frame_dt;
  for (int frame = 1; frame <= scene.frame_num && !summary.diverged && !summary.timed_out; ++frame) {
    const double t_frame = frame * scene.frame_dt;
    while (t < t_frame - 1e-9 * scene.frame_dt) {
      if (options.wall_limit_seconds > 0 && elapsed() > options.wall_limit_seconds) {
        summary.timed_out = true;
        summary.failure = "stopped at the wall-time limit of " + std::to_string(options.wall_limit_seconds) + " s";
        break;
      }
      const double step_dt = std::min(dt, t_frame - t);
      const auto step_start = std::chrono::steady_clock::now();
      StepOutcome outcome = integrator->step(t, step_dt);
      if (!outcome.converged) {
        const bool can_retry = summary.integrator != "explicit" && halvings < control.max_step_halvings;
        if (!can_retry) {
          summary.failure = "step at t = " + std::to_string(t) + " s failed: " + outcome.failure;
          if (summary.integrator != "explicit")
            summary.failure += " (after " + std::to_string(halvings) + " step halvings)";
          summary.diverged = true;
          break;
        } else {
          ++summary.rejected_steps;
          ++rejected_since_accept;
          ++halvings;
          dt = 0.5 * step_dt;
          summary.min_dt = std::min(summary.min_dt, dt);
          easy_steps = 0;
          if (options.progress)
            std::fprintf(stderr, "[ipg] step rejected at t = %.6g s (%s); retrying with dt = %.3g s\n", t,
                         outcome.failure.c_str(), dt);
          continue;
        }
      }
      t += step_dt;
      ++summary.steps;
      StepRecord record;
      record.step = summary.steps;
      record.time = t;
      record.dt = step_dt;
      record.bmf = outcome.clamped_mass / mass_total;
      record.newton_iterations = outcome.newton_iterations;
      record.linear_iterations = outcome.linear_iterations;
      record.unknowns = outcome.unknowns;
      record.backtracks = outcome.line_search_backtracks;
      record.rejected_before = rejected_since_accept;
      record.residual_ratio = outcome.residual_ratio;
      record.wall_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - step_start).count();
      summary.records.push_back(record);
      summary.total_newton += outcome.newton_iterations;
      summary.total_linear += outcome.linear_iterations;
      summary.total_unknowns += outcome.unknowns;
      rejected_since_accept = 0;
      if (options.on_step) options.on_step(state, t);
      // Grow a reduced step back after a run of easy steps.
      if (dt < scene.substep_dt && ++easy_steps >= control.easy_steps_to_grow) {
        dt = std::min(scene.substep_dt, 2.0 * dt);
        halvings = std::max(0, halvings - 1);
        easy_steps = 0;
      }
      const double now = elapsed();
      if (options.progress && now - last_report >= 2.0) {
        last_report = now;
        const double eta = t > 0 ? now * (t_final - t) / t : 0.0;
        std::fprintf(stderr, "[ipg] frame %d/%d  step %d  t = %.4f s  dt = %.3g s  %.1f steps/s  ETA %s\n", frame,
                     scene.frame_num, summary.steps, t, step_dt, summary.steps / std::max(now, 1e-9),
                     format_seconds(eta).c_str());
      }
    }
    if (summary.diverged || summary.timed_out) break;
    if (options.on_frame) options.on_frame(state, frame, t);
    if (writing) {
      auto timer = integrator->timers().scope("output");
      write_state_frame(state, options.out_dir, frame, t, outputs);
      ++summary.frames_written;
    }
  }
  summary.simulated_time = t;
  summary.wall_seconds = elapsed();
  summary.phase_seconds = integrator->timers().seconds();
  if (!options.out_dir.empty()) {
    std::filesystem::create_directories(options.out_dir);
    write_step_csv(options.out_dir + "/steps.csv", summary.records);
    write_json_atomically(options.out_dir + "/summary.json", summary_json(scene, summary));
  }
  if (options.progress) {
    std::fprintf(stderr, "[ipg] %s after %d steps (%d rejected), t = %.4f s, %.2f s wall\n",
                 summary.diverged || summary.timed_out ? "STOPPED" : "done", summary.steps, summary.rejected_steps,
                 t, summary.wall_seconds);
    if (!summary.failure.empty()) std::fprintf(stderr, "[ipg] %s\n", summary.failure.c_str());
    if (renderer)
      std::fprintf(stderr, "[ipg] rendered %d images in %.2f s\n", summary.frames_written, renderer->seconds());
  }
  if (renderer && scene.output.compile_video) {
    renderer->compile_video(scene.frame_dt);
    if (options.progress) std::fprintf(stderr, "[ipg] video: %s/video.mp4\n", options.out_dir.c_str());
  }
  return summary;
}

} // namespace ipg

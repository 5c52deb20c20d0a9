#include "solvers/simulation.hpp"
#include "core/frame_writer.hpp"
#include "core/png_writer.hpp"
#include "core/splat_preview.hpp"
#include "core/summary_writer.hpp"
#include "solvers/frame_renderer.hpp"
#include "solvers/integrator_factory.hpp"
#include "solvers/model_input.hpp"
#include "solvers/simulation_state.hpp"
#include "solvers/state_checkpoint.hpp"
#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <optional>
#include <stdexcept>
#include <type_traits>

namespace ipg {
namespace {

double total_mass(const SimulationState& state) {
  auto mass = state.particles.mass;
  double sum = 0;
  Kokkos::parallel_reduce(
      "ipg::total_mass", Kokkos::RangePolicy<ExecSpace>(0, state.particles.count),
      KOKKOS_LAMBDA(const int p, double& s) { s += mass(p); }, sum);
  return state.domain ? state.domain->sum(sum) : sum;
}

// The ranks of MPI_COMM_WORLD, which a run is spread over (1 without MPI).
int world_size() {
  int ready = 0, size = 1;
  MPI_Initialized(&ready);
  if (ready) MPI_Comm_size(MPI_COMM_WORLD, &size);
  return size;
}
bool world_root() {
  int rank = 0;
  if (world_size() > 1) MPI_Comm_rank(MPI_COMM_WORLD, &rank);
  return rank == 0;
}

// Runs `work` on rank 0 only (the rank that prints and writes); its error, if any, is
// thrown on every rank, so that all stop together.
template <class Work> void on_root(const Work& work) {
  std::string error;
  if (world_root()) {
    try {
      work();
    } catch (const std::exception& e) {
      error = e.what();
      if (error.empty()) error = "unknown error";
    }
  }
  if (world_size() > 1) {
    int length = static_cast<int>(error.size());
    MPI_Bcast(&length, 1, MPI_INT, 0, MPI_COMM_WORLD);
    error.resize(length);
    MPI_Bcast(error.data(), length, MPI_CHAR, 0, MPI_COMM_WORLD);
  }
  if (!error.empty()) throw std::runtime_error(error);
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
                     "rejected_before,residual_ratio,wall_seconds,unknowns,krylov_fallbacks,jacobian_builds\n";
  char line[256];
  for (const StepRecord& r : records) {
    std::snprintf(line, sizeof line, "%d,%.9g,%.6g,%.6g,%d,%d,%d,%d,%.9e,%.6f,%lld,%d,%d\n", r.step, r.time, r.dt,
                  r.bmf, r.newton_iterations, r.linear_iterations, r.backtracks, r.rejected_before,
                  r.residual_ratio, r.wall_seconds, r.unknowns, r.krylov_fallbacks, r.jacobian_builds);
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
  int krylov_fallbacks = 0, jacobian_builds = 0;
  for (const StepRecord& r : s.records) {
    krylov_fallbacks += r.krylov_fallbacks;
    jacobian_builds += r.jacobian_builds;
  }
  j["krylov_fallbacks"] = krylov_fallbacks;
  j["jacobian_builds"] = jacobian_builds;
  if (mean_unknowns(s) > 0) j["mean_unknowns"] = mean_unknowns(s);
  j["diverged"] = s.diverged;
  j["timed_out"] = s.timed_out;
  if (!s.failure.empty()) j["failure"] = s.failure;
  if (s.resumed_from_frame >= 0) j["resumed_from_frame"] = s.resumed_from_frame;
  j["checkpoints_written"] = s.checkpoints_written;
  j["output_failed"] = s.output_failed;
  if (s.ranks > 1)
    j["mpi"] = {{"ranks", s.ranks},
                {"migrated_particles", s.migrated_particles},
                {"migration_bytes", s.migration_bytes},
                {"shared_node_bytes", s.shared_node_bytes},
                {"repartitions", s.repartitions},
                {"particle_imbalance", s.final_imbalance}};
  if (s.output_failed) j["output_failure"] = s.output_failure;
  return j;
}

// A frame's host arrays (FrameData's), from particles in input order or as stored.
struct FrameArrays {
  std::vector<double> x, v, F, cov, mass, volume;
  std::vector<int> material;
  FrameData data(int index, double time) const {
    FrameData frame;
    frame.count = mass.size();
    frame.time = time;
    frame.frame_index = index;
    frame.x = x.data();
    frame.v = v.data();
    frame.F = F.data();
    frame.cov = cov.data();
    frame.mass = mass.data();
    frame.volume = volume.data();
    frame.material = material.data();
    return frame;
  }
};

template <class Ids> FrameArrays frame_arrays(const Particles& p, const Ids& id, bool input_order) {
  FrameArrays a;
  a.x = host_rows(p.x, id, input_order);
  a.v = host_rows(p.v, id, input_order);
  a.F = host_rows(p.F, id, input_order);
  a.mass = host_rows(p.mass, id, input_order);
  a.material = host_rows(p.material, id, input_order);
  const std::vector<double> cov0 = host_rows(p.cov0, id, input_order);
  const std::vector<double> volume0 = host_rows(p.volume0, id, input_order);
  // The Gaussian's covariance follows the deformation, cov = F cov0 F^T; the current
  // volume is J V0.
  a.cov.resize(9 * a.mass.size());
  a.volume.resize(a.mass.size());
  for (std::size_t i = 0; i < a.mass.size(); ++i) {
    Mat3 fm, c0;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) {
        fm(r, c) = a.F[9 * i + 3 * r + c];
        c0(r, c) = cov0[9 * i + 3 * r + c];
      }
    const Mat3 cov = fm * c0 * transpose(fm);
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c)
        a.cov[9 * i + 3 * r + c] = cov(r, c);
    a.volume[i] = determinant(fm) * volume0[i];
  }
  return a;
}

} // namespace

void write_state_frame(const SimulationState& state, const Particles& p, const std::string& out_dir, int index,
                       double time, const FrameOutputs& outputs) {
  if (outputs.model) {
    outputs.model->update(p, index);
    if (outputs.write_ply) outputs.model->write_ply(index);
  }
  if (outputs.renderer && outputs.model) outputs.renderer->render(outputs.model->model(), index);
  FrameWriter* frames = outputs.frames;
  // The particles' own Gaussians, for the preview and for a render without a model.
  const bool particle_render = outputs.renderer && !outputs.model;
  if (!frames && !state.scene.output.render_png && !particle_render) return;
  const auto id = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p.id);
  const FrameArrays arrays = frame_arrays(p, id, true);
  if (frames) frames->write(arrays.data(index, time));
  if (!state.scene.output.render_png && !particle_render) return;
  const auto colour = host_rows(p.colour, id, true);
  const auto opacity = host_rows(p.opacity, id, true);
  SplatInput splats;
  splats.count = p.count;
  splats.x = arrays.x.data();
  splats.cov = arrays.cov.data();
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

void write_state_frame_parallel(const SimulationState& state, FrameWriter& frames, int index, double time) {
  const auto id = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), state.particles.id);
  const FrameArrays arrays = frame_arrays(state.particles, id, false);
  frames.write_parallel(state.domain->comm(), arrays.data(index, time), id.data(),
                        static_cast<std::size_t>(state.global_particle_count));
}

namespace {

// What the time loop carries from step to step besides the particles.
struct StepControl {
  double t = 0, dt = 0;
  int easy_steps = 0, halvings = 0, rejected_since_accept = 0;
};

// StepRecord's fields, by name, for checkpoints.
template <class Record, class Visit> void for_each_record_field(Record& r, const Visit& visit) {
  visit("step", r.step);
  visit("time", r.time);
  visit("dt", r.dt);
  visit("bmf", r.bmf);
  visit("newton_iterations", r.newton_iterations);
  visit("linear_iterations", r.linear_iterations);
  visit("backtracks", r.backtracks);
  visit("rejected_before", r.rejected_before);
  visit("residual_ratio", r.residual_ratio);
  visit("wall_seconds", r.wall_seconds);
  visit("unknowns", r.unknowns);
  visit("krylov_fallbacks", r.krylov_fallbacks);
  visit("jacobian_builds", r.jacobian_builds);
}

Checkpoint make_checkpoint(const Particles& in_input_order, const TimeIntegrator& integrator,
                           const std::string& signature, int frame, const StepControl& control,
                           const RunSummary& summary, double wall_seconds) {
  Checkpoint c;
  c.frame = frame;
  c.signature = signature;
  save_particle_state(in_input_order, c);
  c.scalars = {{"time", control.t},
               {"dt", control.dt},
               {"easy_steps", control.easy_steps},
               {"halvings", control.halvings},
               {"rejected_since_accept", control.rejected_since_accept},
               {"steps", summary.steps},
               {"rejected_steps", summary.rejected_steps},
               {"min_dt", summary.min_dt},
               {"frames_written", summary.frames_written},
               {"total_newton", static_cast<double>(summary.total_newton)},
               {"total_linear", static_cast<double>(summary.total_linear)},
               {"total_unknowns", static_cast<double>(summary.total_unknowns)},
               {"wall_seconds", wall_seconds}};
  for (const auto& [name, value] : integrator.carried_state())
    c.scalars["integrator." + name] = value;
  for (const StepRecord& r : summary.records)
    for_each_record_field(r, [&](const char* name, auto value) {
      c.real_arrays[std::string("record.") + name].push_back(static_cast<double>(value));
    });
  return c;
}

double scalar(const Checkpoint& c, const std::string& name) {
  const auto it = c.scalars.find(name);
  if (it == c.scalars.end()) throw std::runtime_error("checkpoint lacks '" + name + "'");
  return it->second;
}

// Restores what make_checkpoint saved; returns the wall seconds the run had taken.
double restore_checkpoint(const Checkpoint& c, SimulationState& state, TimeIntegrator& integrator,
                          StepControl& control, RunSummary& summary) {
  restore_particle_state(c, state);
  control.t = scalar(c, "time");
  control.dt = scalar(c, "dt");
  control.easy_steps = static_cast<int>(scalar(c, "easy_steps"));
  control.halvings = static_cast<int>(scalar(c, "halvings"));
  control.rejected_since_accept = static_cast<int>(scalar(c, "rejected_since_accept"));
  summary.steps = static_cast<int>(scalar(c, "steps"));
  summary.rejected_steps = static_cast<int>(scalar(c, "rejected_steps"));
  summary.min_dt = scalar(c, "min_dt");
  summary.frames_written = static_cast<int>(scalar(c, "frames_written"));
  summary.total_newton = static_cast<long long>(scalar(c, "total_newton"));
  summary.total_linear = static_cast<long long>(scalar(c, "total_linear"));
  summary.total_unknowns = static_cast<long long>(scalar(c, "total_unknowns"));
  std::map<std::string, double> carried;
  const std::string prefix = "integrator.";
  for (const auto& [name, value] : c.scalars)
    if (name.compare(0, prefix.size(), prefix) == 0) carried[name.substr(prefix.size())] = value;
  integrator.restore_carried_state(carried);
  const auto steps = c.real_arrays.find("record.step");
  const std::size_t records = steps == c.real_arrays.end() ? 0 : steps->second.size();
  summary.records.assign(records, StepRecord{});
  StepRecord probe;
  for_each_record_field(probe, [&](const char* name, auto) {
    const auto it = c.real_arrays.find(std::string("record.") + name);
    if (records > 0 && (it == c.real_arrays.end() || it->second.size() != records))
      throw std::runtime_error(std::string("checkpoint's step records lack '") + name + "'");
  });
  for (std::size_t i = 0; i < records; ++i)
    for_each_record_field(summary.records[i], [&](const char* name, auto& field) {
      field = static_cast<std::remove_reference_t<decltype(field)>>(
          c.real_arrays.at(std::string("record.") + name)[i]);
    });
  summary.resumed_from_frame = c.frame;
  return scalar(c, "wall_seconds");
}

// The newest checkpoint in out_dir that reads back intact; torn or corrupt ones are
// skipped with a message. Throws when the newest intact one belongs to another run.
std::optional<Checkpoint> newest_checkpoint(const std::string& out_dir, const std::string& signature,
                                            bool verbose) {
  for (const std::string& path : checkpoint_files(out_dir)) {
    Checkpoint c;
    try {
      c = read_checkpoint(path);
    } catch (const std::exception& e) {
      if (verbose) std::fprintf(stderr, "[ipg] skipping checkpoint %s: %s\n", path.c_str(), e.what());
      continue;
    }
    if (c.signature != signature)
      throw std::runtime_error("checkpoint '" + path + "' belongs to another run (" + c.signature +
                               "), not this one (" + signature + "); use another --out directory");
    return c;
  }
  return std::nullopt;
}

// Temporaries a killed run left in out_dir (never complete files): removed.
int remove_stale_temporaries(const std::string& out_dir) {
  int removed = 0;
  std::error_code ec;
  for (auto it = std::filesystem::recursive_directory_iterator(out_dir, ec);
       !ec && it != std::filesystem::recursive_directory_iterator(); it.increment(ec)) {
    const auto& path = it->path();
    if (it->is_regular_file(ec) && path.extension() == ".tmp" && std::filesystem::remove(path, ec)) ++removed;
  }
  return removed;
}

// Keeps the newest two checkpoints: one to resume from, one in case that one is lost.
void prune_checkpoints(const std::string& out_dir) {
  const std::vector<std::string> files = checkpoint_files(out_dir);
  std::error_code ignored;
  for (std::size_t i = 2; i < files.size(); ++i)
    std::filesystem::remove(files[i], ignored);
}

// Fails early, before any work, when out_dir cannot hold files.
void require_writable_directory(const std::string& out_dir) {
  std::error_code ec;
  std::filesystem::create_directories(out_dir, ec);
  if (ec) throw std::runtime_error("cannot create output directory '" + out_dir + "': " + ec.message());
  const std::string probe = out_dir + "/.ipg_write_probe";
  std::FILE* file = std::fopen(probe.c_str(), "wb");
  if (!file)
    throw std::runtime_error("cannot write to output directory '" + out_dir + "': " + std::strerror(errno));
  std::fclose(file);
  std::filesystem::remove(probe, ec);
}

} // namespace

RunSummary run_simulation(const SceneDescription& scene, const RunOptions& options) {
  const auto wall_start = std::chrono::steady_clock::now();
  double wall_before = 0; // a resumed run's earlier wall time
  auto elapsed = [&] {
    return wall_before + std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start).count();
  };
  const bool has_out_dir = !options.out_dir.empty();
  if (has_out_dir) on_root([&] { require_writable_directory(options.out_dir); });
  // On several MPI ranks each simulates its slab; rank 0 prints and writes.
  const bool root = world_root();
  const bool progress = options.progress && root;
  SimulationState state(scene, progress);
  if (options.initialise) options.initialise(state);
  std::unique_ptr<TimeIntegrator> integrator = make_integrator(state);
  RunSummary summary;
  summary.integrator = integrator->name();
  summary.base_dt = scene.substep_dt;
  summary.min_dt = scene.substep_dt;
  summary.particle_count = static_cast<int>(state.global_particle_count);
  summary.cfl_dt = integrator->cfl_dt();
  const double mass_total = total_mass(state);
  bool checkpointing = has_out_dir && scene.output.checkpoint_every > 0;
  const std::string signature = checkpointing || options.resume ? run_signature(state, summary.integrator) : "";
  StepControl control;
  control.dt = scene.substep_dt;
  int first_frame = 1;
  if (options.resume && has_out_dir) {
    on_root([&] {
      const int removed = remove_stale_temporaries(options.out_dir);
      if (removed > 0 && progress)
        std::fprintf(stderr, "[ipg] removed %d unfinished temporary file(s) in %s\n", removed,
                     options.out_dir.c_str());
    });
    // Every rank reads the checkpoint and takes its own particles' rows (whatever the
    // number of ranks that wrote it); the first step moves them to their owners.
    if (const std::optional<Checkpoint> c = newest_checkpoint(options.out_dir, signature, progress)) {
      wall_before = restore_checkpoint(*c, state, *integrator, control, summary);
      first_frame = c->frame + 1;
      if (progress)
        std::fprintf(stderr, "[ipg] resuming from frame %d (t = %.6g s, step %d)\n", c->frame, control.t,
                     summary.steps);
    } else if (progress) {
      std::fprintf(stderr, "[ipg] no intact checkpoint in %s: starting from frame 0\n", options.out_dir.c_str());
    }
  }
  const bool resumed = summary.resumed_from_frame >= 0;

  std::unique_ptr<FrameWriter> writer;
  std::unique_ptr<ModelFrameWriter> model_writer;
  std::unique_ptr<FrameRenderer> renderer;
  const bool rendering = has_out_dir && scene.output.render_img;
  // (Only rank 0 holds the model.)
  const bool model_output = has_out_dir && !scene.model_path.empty() && (scene.output.write_ply || rendering);
  on_root([&] {
    if (has_out_dir && scene.output.write_frames) {
      writer = std::make_unique<FrameWriter>(options.out_dir, scene.output.write_xdmf);
      if (resumed) writer->adopt_existing(summary.resumed_from_frame);
    }
    if (model_output)
      model_writer =
          std::make_unique<ModelFrameWriter>(state.model, options.out_dir, ply_format(scene.output.ply_format));
    if (rendering) renderer = std::make_unique<FrameRenderer>(scene, state.model.get(), options.out_dir, progress);
  });
  FrameOutputs outputs;
  outputs.frames = writer.get();
  outputs.model = model_writer.get();
  outputs.write_ply = scene.output.write_ply;
  outputs.renderer = renderer.get();
  // On several ranks the HDF5 frames are written by all ranks together (MPI-IO): every
  // rank has a writer for them, rank 0's keeping the XDMF index.
  std::unique_ptr<FrameWriter> rank_frames;
  FrameWriter* parallel_frames = nullptr;
  if (state.domain && has_out_dir && scene.output.write_frames) {
    if (!root) rank_frames = std::make_unique<FrameWriter>(options.out_dir, false);
    parallel_frames = root ? writer.get() : rank_frames.get();
    outputs.frames = nullptr;
  }
  // The same on every rank (rank 0 alone holds the other writers).
  bool writing = (has_out_dir && scene.output.write_frames) || model_output || rendering ||
                 (has_out_dir && scene.output.render_png);
  const bool root_outputs = model_output || rendering || (has_out_dir && scene.output.render_png);
  // Frame outputs, then the checkpoint (so a checkpoint's frame is always complete).
  // A failed write stops the run, or with on_write_error "continue" only the output.
  // On several ranks the particles are gathered to rank 0 for what it writes alone
  // (the 3DGS model, images, checkpoints).
  auto write_frame = [&](int frame) {
    const bool checkpoint_due = checkpointing && frame > 0 && frame % scene.output.checkpoint_every == 0;
    if (!writing && !checkpoint_due) return true;
    const bool gather = checkpoint_due || (state.domain && writing && root_outputs);
    const Particles gathered = gather ? state.particles_in_input_order() : Particles{};
    const Particles& all = gather ? gathered : state.particles;
    int status = 0; // 0: written, 1: stop the run, 2: go on without output
    int frame_written = 0;
    const auto failed = [&](const std::exception& e) {
      summary.output_failure = "frame " + std::to_string(frame) + " could not be written: " + e.what();
      if (progress) std::fprintf(stderr, "[ipg] %s\n", summary.output_failure.c_str());
      status = scene.output.on_write_error == "continue" ? 2 : 1;
    };
    if (writing && parallel_frames) try { // collective: it fails on every rank or on none
        write_state_frame_parallel(state, *parallel_frames, frame, control.t);
        frame_written = 1;
      } catch (const std::exception& e) {
        failed(e);
      }
    if (root && status == 0) {
      try {
        if (writing && (!parallel_frames || root_outputs)) {
          write_state_frame(state, all, options.out_dir, frame, control.t, outputs);
          frame_written = 1;
        }
        if (checkpoint_due) {
          write_checkpoint(options.out_dir,
                           make_checkpoint(all, *integrator, signature, frame, control, summary, elapsed()));
          prune_checkpoints(options.out_dir);
        }
      } catch (const std::exception& e) {
        failed(e);
      }
    }
    if (state.domain) {
      status = static_cast<int>(state.domain->max(status));
      frame_written = static_cast<int>(state.domain->max(frame_written));
    }
    summary.frames_written += frame_written;
    if (status == 0) {
      if (checkpoint_due) ++summary.checkpoints_written;
      return true;
    }
    summary.output_failed = true;
    if (status == 1) return false;
    writing = checkpointing = false;
    if (progress) std::fprintf(stderr, "[ipg] continuing without output (on_write_error: continue)\n");
    return true;
  };
  bool stop = false;
  if (!resumed) {
    stop = !write_frame(0);
    if (options.on_frame) options.on_frame(state, 0, 0.0);
  }
  const double cfl_now = integrator->cfl_dt();
  if (progress) {
    std::fprintf(stderr, "[ipg] %s: %d particles, %s integrator, dt %.3g s (CFL estimate %.3g s), %d frames\n",
                 scene.name.c_str(), summary.particle_count, summary.integrator.c_str(), scene.substep_dt, cfl_now,
                 scene.frame_num);
    if (state.domain)
      std::fprintf(stderr, "[ipg] %d MPI ranks, slabs of cell layers along x, %d particles on rank 0\n",
                   state.domain->size(), state.particles.count);
  }

  const ImplicitSettings& settings = scene.implicit;
  double& t = control.t;
  double last_report = -1;
  const double t_final = scene.frame_num * scene.frame_dt;
  const double t_start = t, wall_at_start = elapsed();
  for (int frame = first_frame; frame <= scene.frame_num && !stop; ++frame) {
    const double t_frame = frame * scene.frame_dt;
    while (t < t_frame - 1e-9 * scene.frame_dt) {
      if (options.wall_limit_seconds > 0 &&
          (state.domain ? state.domain->max(elapsed()) : elapsed()) > options.wall_limit_seconds) {
        summary.timed_out = true;
        summary.failure = "stopped at the wall-time limit of " + std::to_string(options.wall_limit_seconds) + " s";
        break;
      }
      const double step_dt = std::min(control.dt, t_frame - t);
      const auto step_start = std::chrono::steady_clock::now();
      StepOutcome outcome = integrator->step(t, step_dt);
      if (!outcome.converged) {
        const bool can_retry = summary.integrator != "explicit" && control.halvings < settings.max_step_halvings;
        if (!can_retry) {
          summary.failure = "step at t = " + std::to_string(t) + " s failed: " + outcome.failure;
          if (summary.integrator != "explicit")
            summary.failure += " (after " + std::to_string(control.halvings) + " step halvings)";
          summary.diverged = true;
          break;
        }
        ++summary.rejected_steps;
        ++control.rejected_since_accept;
        ++control.halvings;
        control.dt = 0.5 * step_dt;
        summary.min_dt = std::min(summary.min_dt, control.dt);
        control.easy_steps = 0;
        if (progress)
          std::fprintf(stderr, "[ipg] step rejected at t = %.6g s (%s); retrying with dt = %.3g s\n", t,
                       outcome.failure.c_str(), control.dt);
        continue;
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
      record.krylov_fallbacks = outcome.krylov_fallbacks;
      record.jacobian_builds = outcome.jacobian_builds;
      record.backtracks = outcome.line_search_backtracks;
      record.rejected_before = control.rejected_since_accept;
      record.residual_ratio = outcome.residual_ratio;
      record.wall_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - step_start).count();
      summary.records.push_back(record);
      summary.total_newton += outcome.newton_iterations;
      summary.total_linear += outcome.linear_iterations;
      summary.total_unknowns += outcome.unknowns;
      control.rejected_since_accept = 0;
      if (options.on_step) options.on_step(state, t);
      // Grow a reduced step back after a run of easy steps.
      if (control.dt < scene.substep_dt && ++control.easy_steps >= settings.easy_steps_to_grow) {
        control.dt = std::min(scene.substep_dt, 2.0 * control.dt);
        control.halvings = std::max(0, control.halvings - 1);
        control.easy_steps = 0;
      }
      const double now = elapsed();
      if (progress && now - last_report >= 2.0) {
        last_report = now;
        const double rate = (t - t_start) / std::max(now - wall_at_start, 1e-9);
        const double eta = rate > 0 ? (t_final - t) / rate : 0.0;
        std::fprintf(stderr, "[ipg] frame %d/%d  step %d  t = %.4f s  dt = %.3g s  %.1f steps/s  ETA %s\n", frame,
                     scene.frame_num, summary.steps, t, step_dt, summary.steps / std::max(now, 1e-9),
                     format_seconds(eta).c_str());
      }
    }
    if (summary.diverged || summary.timed_out) break;
    if (options.on_frame) options.on_frame(state, frame, t);
    auto timer = integrator->timers().scope("output");
    stop = !write_frame(frame);
  }
  summary.simulated_time = t;
  summary.wall_seconds = elapsed();
  summary.phase_seconds = integrator->timers().seconds();
  if (state.domain) {
    const DomainDecomposition& d = *state.domain;
    const DomainDecomposition::Traffic traffic = d.traffic();
    summary.ranks = d.size();
    summary.migrated_particles = d.sum(traffic.migrated_particles);
    summary.migration_bytes = d.sum(traffic.migration_bytes);
    summary.shared_node_bytes = d.sum(traffic.shared_node_bytes);
    summary.repartitions = traffic.repartitions;
    summary.final_imbalance = d.imbalance();
  }
  if (has_out_dir && root) {
    try {
      write_step_csv(options.out_dir + "/steps.csv", summary.records);
      write_json_atomically(options.out_dir + "/summary.json", summary_json(scene, summary));
    } catch (const std::exception& e) {
      if (!summary.output_failed) {
        summary.output_failed = true;
        summary.output_failure = std::string("the run summary could not be written: ") + e.what();
      }
    }
  }
  if (progress) {
    const bool stopped = summary.diverged || summary.timed_out || summary.output_failed;
    std::fprintf(stderr, "[ipg] %s after %d steps (%d rejected), t = %.4f s, %.2f s wall\n",
                 stopped ? "STOPPED" : "done", summary.steps, summary.rejected_steps, t, summary.wall_seconds);
    if (!summary.failure.empty()) std::fprintf(stderr, "[ipg] %s\n", summary.failure.c_str());
    if (summary.output_failed) std::fprintf(stderr, "[ipg] output: %s\n", summary.output_failure.c_str());
    if (renderer)
      std::fprintf(stderr, "[ipg] rendered %d images in %.2f s\n", summary.frames_written, renderer->seconds());
  }
  if (renderer && scene.output.compile_video && !summary.output_failed) {
    renderer->compile_video(scene.frame_dt);
    if (progress) std::fprintf(stderr, "[ipg] video: %s/video.mp4\n", options.out_dir.c_str());
  }
  return summary;
}

} // namespace ipg

#pragma once
// The time loop: steps an integrator frame by frame with step control (a rejected
// step is halved and retried, and grown back after easy steps), writes frames,
// per-step telemetry and summary.json, and shows progress with an ETA.
#include "core/particles.hpp"
#include "core/scene.hpp"
#include "solvers/time_integrator.hpp"
#include <functional>
#include <map>
#include <string>
#include <vector>

namespace ipg {

struct SimulationState;

struct RunOptions {
  std::string out_dir;  // empty: write nothing
  bool progress = true; // progress lines on stderr
  // Called once before the first step, before the integrator sees the state (a
  // benchmark sets an initial velocity field here).
  std::function<void(SimulationState&)> initialise;
  // Called after every accepted step, and at every frame time (frame 0 included); on
  // several MPI ranks each rank sees its own particles.
  std::function<void(const SimulationState&, double t)> on_step;
  std::function<void(const SimulationState&, int frame, double t)> on_frame;
  // Stop (summary.timed_out) once a run has taken this many wall seconds; 0: no limit.
  double wall_limit_seconds = 0;
  // Continue from the newest intact checkpoint in out_dir (from frame 0 when there is
  // none); the frames it writes are those of the uninterrupted run.
  bool resume = false;
};

struct StepRecord {
  int step = 0;
  double time = 0, dt = 0;
  double bmf = 0; // mass clamped this step / total mass
  int newton_iterations = 0, linear_iterations = 0, backtracks = 0, rejected_before = 0;
  double residual_ratio = 0, wall_seconds = 0;
  long long unknowns = 0;   // implicit: free DOFs
  int krylov_fallbacks = 0; // implicit: CG solves that broke down and were re-solved by GMRES
  int jacobian_builds = 0;  // implicit: Newton matrices built (fewer than Newton iterations when kept)
};

struct RunSummary {
  std::string integrator;
  double base_dt = 0, min_dt = 0, simulated_time = 0, wall_seconds = 0;
  double cfl_dt = 0; // the explicit CFL step estimate of the initial state
  int steps = 0, rejected_steps = 0, frames_written = 0;
  int resumed_from_frame = -1; // the checkpoint's frame, when the run resumed
  int checkpoints_written = 0;
  bool output_failed = false; // an output could not be written (output_failure says why)
  std::string output_failure;
  bool diverged = false;  // a step failed for good: the run stopped early
  bool timed_out = false; // stopped at RunOptions::wall_limit_seconds
  std::string failure;
  std::map<std::string, double> phase_seconds;
  std::vector<StepRecord> records;
  long long total_newton = 0, total_linear = 0, total_unknowns = 0; // unknowns: summed over steps
  int particle_count = 0;
  // Over MPI ranks: what crossed between them (bytes sent, summed over ranks and steps),
  // and max |count - mean| / mean of the ranks' particle counts at the last step.
  int ranks = 1, repartitions = 0;
  long long migrated_particles = 0, migration_bytes = 0, shared_node_bytes = 0;
  double final_imbalance = 0;
};

// Mean free DOFs per step of an implicit run; 0 for explicit runs or no steps.
inline double mean_unknowns(const RunSummary& s) {
  return s.steps > 0 ? static_cast<double>(s.total_unknowns) / s.steps : 0.0;
}

RunSummary run_simulation(const SceneDescription& scene, const RunOptions& options);

// A frame's writers; each may be absent.
struct FrameOutputs {
  class FrameWriter* frames = nullptr;     // HDF5
  class ModelFrameWriter* model = nullptr; // the moved 3DGS model
  bool write_ply = false;                  // ... written as PLY
  class FrameRenderer* renderer = nullptr; // images/frame_NNNNNN.png
};

// Writes frame `index` of the state to out_dir from `particles` (all of the run's, in
// any order; written in input order): HDF5, the moved 3DGS model as PLY, the splat
// render, and the side-view preview when asked.
void write_state_frame(const SimulationState& state, const Particles& particles, const std::string& out_dir,
                       int index, double time, const FrameOutputs& outputs);
// On several ranks: frame `index`'s HDF5 file written by every rank at once from its own
// particles, in input order (collective; FrameWriter::write_parallel).
void write_state_frame_parallel(const SimulationState& state, FrameWriter& frames, int index, double time);

} // namespace ipg

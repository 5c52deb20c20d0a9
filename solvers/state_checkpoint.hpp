#pragma once
// The particle half of a checkpoint (core/checkpoint.hpp): what the particles carry
// from step to step, in input order (row i is the particle with id i, so a run on any
// number of ranks resumes it), and the signature that ties a checkpoint to the run it
// came from. The time loop adds its own step control and counters.
#include "core/checkpoint.hpp"
#include "solvers/simulation_state.hpp"
#include <string>

namespace ipg {

// Adds x, v, a, C, F, the plastic state (when allocated) and the ids of every particle
// of the run, given in input order (SimulationState::particles_in_input_order).
void save_particle_state(const Particles& in_input_order, Checkpoint& checkpoint);
// Overwrites the evolving arrays of this rank's particles with the checkpoint's rows of
// their ids. Throws std::runtime_error when the checkpoint's particles are not this
// run's (count, order or array sizes differ).
void restore_particle_state(const Checkpoint& checkpoint, SimulationState& state);

// Scene name, integrator, step sizes, grid and a hash of the initial particles (mass,
// position, Lame parameters, material, id; independent of their order and of how they
// are spread over ranks): a checkpoint is resumed only by the run that wrote it.
// Collective; call before the first step.
std::string run_signature(const SimulationState& state, const std::string& integrator);

} // namespace ipg

#pragma once
// The particle half of a checkpoint (core/checkpoint.hpp): what the particles carry
// from step to step, in their stored order, and the signature that ties a checkpoint
// to the run it came from. The time loop adds its own step control and counters.
#include "core/checkpoint.hpp"
#include "solvers/simulation_state.hpp"
#include <string>

namespace ipg {

// Adds x, v, a, C, F, the plastic state (when allocated) and the particle ids.
void save_particle_state(const SimulationState& state, Checkpoint& checkpoint);
// Overwrites the state's evolving particle arrays with the checkpoint's. Throws
// std::runtime_error when the checkpoint's particles are not this state's (count,
// ids or array sizes differ).
void restore_particle_state(const Checkpoint& checkpoint, SimulationState& state);

// Scene name, integrator, step sizes, grid and a hash of the initial particles (mass,
// position, Lame parameters, material, id): a checkpoint is resumed only by the run
// that wrote it. Call before the first step.
std::string run_signature(const SimulationState& state, const std::string& integrator);

} // namespace ipg

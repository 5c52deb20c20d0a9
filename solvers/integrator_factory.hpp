#pragma once
#include "solvers/time_integrator.hpp"
#include <memory>

namespace ipg {
struct SimulationState;
// The scene's integrator: explicit APIC or implicit Newmark.
std::unique_ptr<TimeIntegrator> make_integrator(SimulationState& state);
} // namespace ipg

#pragma once
// The implicit Newmark MPM step (METHOD.md section 3): NOX drives the solve of the
// within-step momentum residual, Belos GMRES solves each Newton system, Ifpack2
// preconditions it.
#include "solvers/time_integrator.hpp"
#include <memory>

namespace ipg {
struct SimulationState;
std::unique_ptr<TimeIntegrator> make_implicit_solver(SimulationState& state);
} // namespace ipg

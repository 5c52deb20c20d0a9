#include "solvers/integrator_factory.hpp"
#include "solvers/explicit_solver.hpp"
#include "solvers/implicit_solver.hpp"

namespace ipg {

std::unique_ptr<TimeIntegrator> make_integrator(SimulationState& state) {
  if (state.scene.integrator == Integrator::Implicit) return make_implicit_solver(state);
  return std::make_unique<ExplicitSolver>(state);
}

} // namespace ipg

#pragma once
// The physics of one implicit step as the nonlinear solver sees it: the gradient
// G(du) = -R(du), its Jacobian action and the preconditioner data, all through
// kernels. No Trilinos types here; implicit_solver.cpp wraps these calls in
// Tpetra vectors and operators for NOX and Belos.
#include "kernels/implicit_kernels.hpp"
#include "solvers/simulation_state.hpp"
#include "solvers/time_integrator.hpp"

namespace ipg {

class NewmarkProblem {
public:
  NewmarkProblem(SimulationState& state, PhaseTimers& timers);

  // P2G at t_n, Newmark predictors, DOF classification. Returns true when the
  // free-DOF layout changed since the previous step.
  bool begin_step(double t, double dt);
  int free_dofs() const { return grid_.free_dofs; }

  void predictor(const FreeVector& x) const;
  // g = G(x); also leaves F_trial at x on the particles' trial state.
  InternalForceResult gradient(const ConstFreeVector& x, const FreeVector& g, bool want_energy);
  double potential(const ConstFreeVector& x, double elastic_energy) const;

  // Linearises at x: tangents (and the FD base point), preconditioner diagonals.
  void setup_jacobian(const ConstFreeVector& x, const std::string& preconditioner);
  void apply_jacobian(const ConstFreeVector& p, const FreeVector& y);
  void apply_diagonal_preconditioner(const std::string& kind, const ConstFreeVector& x, const FreeVector& y) const;
  TangentPattern tangent_pattern() const;
  // The assembled tangent for Ifpack2, from the positive-definite projection.
  void assemble(const TangentPattern& pattern, const DeviceView<double*>& values) const;
  static bool is_assembled_preconditioner(const std::string& kind) {
    return kind == "jacobi" || kind == "ilu" || kind == "chebyshev" || kind == "schwarz";
  }

  // G2P with the converged increment (recomputes F_trial at x first).
  void commit(const ConstFreeVector& x);

private:
  SimulationState& state_;
  PhaseTimers& timers_;
  const ImplicitSettings& settings_;
  NewmarkParameters newmark_;
  ImplicitGrid grid_;
  ImplicitParticles particles_;
  FreeVector fd_base_, fd_plus_, fd_minus_, scratch_;
  FreeVector trial_x_; // the x that the particles' F_trial belongs to
  bool trial_valid_ = false;
  bool trial_state_is(const ConstFreeVector& x) const;
  bool acceleration_initialised_ = false;
};

} // namespace ipg

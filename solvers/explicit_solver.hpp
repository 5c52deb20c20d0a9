#pragma once
// The explicit APIC MPM step (METHOD.md section 2), PhysGaussian's baseline.
#include "solvers/simulation_state.hpp"
#include "solvers/time_integrator.hpp"

namespace ipg {

class ExplicitSolver : public TimeIntegrator {
public:
  explicit ExplicitSolver(SimulationState& state) : state_(state), initial_cfl_dt_(state.cfl_dt()) {}
  std::string name() const override { return "explicit"; }
  // One step of size dt; with scene.auto_substep it sub-steps to a CFL-safe size. A
  // step that ends non-finite fails and leaves the particles as they were at t.
  StepOutcome step(double t, double dt) override;
  double cfl_dt() const override { return state_.cfl_dt(); }
  int substeps_taken() const { return substeps_; }

private:
  StepOutcome single_step(double t, double dt);
  // The particle state a step changes (x, v, C, F, plastic state), copied before each
  // step so that a failed one leaves the state at t, as the contract says.
  void save_state();
  void restore_state();
  SimulationState& state_;
  DeviceView<double*[3]> saved_x_, saved_v_;
  DeviceView<double*[3][3]> saved_C_, saved_F_;
  DeviceView<double*> saved_plastic_;
  double initial_cfl_dt_; // for messages: a diverged state has no CFL estimate
  int substeps_ = 0;
};

} // namespace ipg

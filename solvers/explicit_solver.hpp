#pragma once
// The explicit APIC MPM step (METHOD.md section 2), PhysGaussian's baseline.
#include "kernels/transfers.hpp"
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
  // A failed step leaves the state at t, as the contract says. G2P writes x, v, C and F
  // into spare_, which then trades places with the particles' arrays: the state at t
  // stays in spare_ until the next step, so a single step keeps it without a copy.
  // Sub-steps copy it (with the plastic state, which the return map changes in place).
  void save_state(bool kinematics);
  void restore_state(bool kinematics);
  void swap_kinematics();
  SimulationState& state_;
  ParticleKinematics spare_;
  DeviceView<double*[3]> saved_x_, saved_v_;
  DeviceView<double*[3][3]> saved_C_, saved_F_;
  DeviceView<double*> saved_plastic_;
  DeviceView<double* [6]> saved_plastic_stress_;
  double initial_cfl_dt_; // for messages: a diverged state has no CFL estimate
  int substeps_ = 0;
};

} // namespace ipg

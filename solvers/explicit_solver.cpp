#include "solvers/explicit_solver.hpp"
#include <cmath>
#include <string>
#include <type_traits>

namespace ipg {

StepOutcome ExplicitSolver::step(double t, double dt) {
  int pieces = 1;
  if (state_.scene.auto_substep) {
    const double safe = cfl_dt();
    if (safe > 0 && dt > safe) pieces = static_cast<int>(std::ceil(dt / safe));
  }
  StepOutcome total;
  const double sub = dt / pieces;
  if (state_.domain) {
    auto timer = timers_.scope("migration");
    state_.distribute();
  }
  save_state();
  for (int i = 0; i < pieces; ++i) {
    StepOutcome one = single_step(t + i * sub, sub);
    total.clamped_mass += one.clamped_mass;
    if (!one.converged) {
      restore_state();
      total.converged = false;
      total.failure = one.failure;
      break;
    }
  }
  return total;
}

void ExplicitSolver::save_state() {
  auto timer = timers_.scope("particle_ops");
  const Particles& p = state_.particles;
  const auto copy = [](auto& saved, const auto& live, const char* label) {
    if (saved.extent(0) != live.extent(0))
      saved = std::decay_t<decltype(saved)>(Kokkos::view_alloc(Kokkos::WithoutInitializing, std::string(label)),
                                            live.extent(0));
    Kokkos::deep_copy(saved, live);
  };
  copy(saved_x_, p.x, "explicit.saved_x");
  copy(saved_v_, p.v, "explicit.saved_v");
  copy(saved_C_, p.C, "explicit.saved_C");
  copy(saved_F_, p.F, "explicit.saved_F");
  copy(saved_plastic_, p.plastic, "explicit.saved_plastic");
}

void ExplicitSolver::restore_state() {
  Particles& p = state_.particles;
  Kokkos::deep_copy(p.x, saved_x_);
  Kokkos::deep_copy(p.v, saved_v_);
  Kokkos::deep_copy(p.C, saved_C_);
  Kokkos::deep_copy(p.F, saved_F_);
  Kokkos::deep_copy(p.plastic, saved_plastic_);
}

StepOutcome ExplicitSolver::single_step(double t, double dt) {
  SimulationState& s = state_;
  ++substeps_;
  BoundaryRuntime::ParticleState particle_state;
  {
    auto timer = timers_.scope("particle_ops");
    particle_state = s.boundaries->prepare_particles(s.particles, t, dt);
    Kokkos::fence();
  }
  P2GOptions options;
  options.stress_force = true;
  options.external_force = particle_state.impulse;
  options.prescribed = particle_state.prescribed;
  options.scatter_view = s.scene.scatter == "scatter_view";
  options.set_transfer(s.scene.rpic_damping);
  const ParticleBins* bins;
  {
    auto timer = timers_.scope("grid_fit");
    bins = s.fit_grid();
    Kokkos::fence();
  }
  {
    auto timer = timers_.scope("p2g");
    clear_grid(s.fields, options);
    p2g_apic(s.grid, s.scene.shape_function, s.particles, s.materials, s.fields, options, bins);
    Kokkos::fence();
  }
  if (s.domain) {
    auto timer = timers_.scope("shared_nodes");
    GridFields& f = s.fields;
    if (particle_state.prescribed)
      s.domain->sum_shared_nodes(s.grid,
                                 {{f.mass, f.prescribed_mass}, {f.momentum, f.force, f.prescribed_momentum}, {}});
    else
      s.domain->sum_shared_nodes(s.grid, {{f.mass}, {f.momentum, f.force}, {}});
  }
  {
    auto timer = timers_.scope("grid_update");
    int boundary_count = 0;
    const GridBoundaryList& boundaries = s.boundaries->grid_boundaries(t, boundary_count);
    grid_update_explicit(s.grid, s.fields, dt, s.gravity, s.scene.grid_v_damping_scale, particle_state.prescribed,
                         boundaries, boundary_count);
    Kokkos::fence();
  }
  StepOutcome outcome;
  {
    auto timer = timers_.scope("g2p");
    G2POptions g2p;
    g2p.position_scale = dt;
    g2p.deformation_scale = dt;
    g2p_apic(s.grid, s.scene.shape_function, s.particles, s.fields.momentum, s.fields.momentum, s.fields.momentum,
             s.fields.acceleration, g2p);
    apply_return_map(s.particles, s.materials, dt);
    outcome.clamped_mass = clamp_particles_to_grid(s.grid, s.particles);
    Kokkos::fence();
  }
  // Every rank decides alike: the sums and maxima are over all ranks.
  double vmax = max_particle_speed(s.particles);
  if (s.domain) {
    outcome.clamped_mass = s.domain->sum(outcome.clamped_mass);
    vmax = s.domain->all(std::isfinite(vmax)) ? s.domain->max(vmax) : std::nan("");
  }
  if (!std::isfinite(vmax)) {
    outcome.converged = false;
    outcome.failure = "explicit step produced non-finite velocities (dt = " + std::to_string(dt) +
                      " s exceeds the stable step; initial CFL estimate " + std::to_string(initial_cfl_dt_) +
                      " s)";
  } else if (vmax * dt > s.grid.h) {
    // Explicit MPM needs |v| dt < h (a particle stays within its stencil's reach);
    // past it the state is exploding even while it is still finite.
    outcome.converged = false;
    outcome.failure = "explicit step exploded: the fastest particle (|v| = " + std::to_string(vmax) +
                      " m/s) moved " + std::to_string(vmax * dt / s.grid.h) +
                      " cells in one step of dt = " + std::to_string(dt) + " s (initial CFL estimate " +
                      std::to_string(initial_cfl_dt_) + " s)";
  }
  return outcome;
}

} // namespace ipg

#include "solvers/explicit_solver.hpp"
#include <cmath>
#include <string>
#include <type_traits>
#include <utility>

namespace ipg {

StepOutcome ExplicitSolver::step(double t, double dt) {
  int pieces = 1;
  if (state_.scene.auto_substep) {
    const double safe = cfl_dt();
    if (safe > 0 && dt > safe) pieces = static_cast<int>(std::ceil(dt / safe));
  }
  StepOutcome total;
  const double sub = dt / pieces;
  {
    auto timer = timers_.scope("migration_sort");
    state_.begin_step();
  }
  const bool copy_kinematics = pieces > 1;
  save_state(copy_kinematics);
  for (int i = 0; i < pieces; ++i) {
    StepOutcome one = single_step(t + i * sub, sub);
    total.clamped_mass += one.clamped_mass;
    if (!one.converged) {
      if (!copy_kinematics) swap_kinematics(); // back to the state at t
      restore_state(copy_kinematics);
      total.converged = false;
      total.failure = one.failure;
      break;
    }
  }
  return total;
}

namespace {
template <class View> void size_like(View& spare, const View& live, const char* label) {
  if (spare.extent(0) != live.extent(0))
    spare = View(Kokkos::view_alloc(Kokkos::WithoutInitializing, std::string(label)), live.extent(0));
}
template <class View> void copy_into(View& saved, const View& live, const char* label) {
  size_like(saved, live, label);
  Kokkos::deep_copy(saved, live);
}
} // namespace

void ExplicitSolver::save_state(bool kinematics) {
  auto timer = timers_.scope("particle_ops");
  const Particles& p = state_.particles;
  if (kinematics) {
    copy_into(saved_x_, p.x, "explicit.saved_x");
    copy_into(saved_v_, p.v, "explicit.saved_v");
    copy_into(saved_C_, p.C, "explicit.saved_C");
    copy_into(saved_F_, p.F, "explicit.saved_F");
  }
  if (p.has_plastic_state) {
    copy_into(saved_plastic_, p.plastic, "explicit.saved_plastic");
    copy_into(saved_plastic_stress_, p.plastic_stress, "explicit.saved_plastic_stress");
  }
}

void ExplicitSolver::restore_state(bool kinematics) {
  Particles& p = state_.particles;
  if (kinematics) {
    Kokkos::deep_copy(p.x, saved_x_);
    Kokkos::deep_copy(p.v, saved_v_);
    Kokkos::deep_copy(p.C, saved_C_);
    Kokkos::deep_copy(p.F, saved_F_);
  }
  if (p.has_plastic_state) {
    Kokkos::deep_copy(p.plastic, saved_plastic_);
    Kokkos::deep_copy(p.plastic_stress, saved_plastic_stress_);
  }
}

void ExplicitSolver::swap_kinematics() {
  Particles& p = state_.particles;
  std::swap(p.x, spare_.x);
  std::swap(p.v, spare_.v);
  std::swap(p.C, spare_.C);
  std::swap(p.F, spare_.F);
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
  options.force_in_momentum = dt; // the grid update needs p + dt f only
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
      s.domain->sum_shared_nodes(s.grid, {{f.mass, f.prescribed_mass}, {f.momentum, f.prescribed_momentum}, {}});
    else
      s.domain->sum_shared_nodes(s.grid, {{f.mass}, {f.momentum}, {}});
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
    size_like(spare_.x, s.particles.x, "explicit.spare_x");
    size_like(spare_.v, s.particles.v, "explicit.spare_v");
    size_like(spare_.C, s.particles.C, "explicit.spare_C");
    size_like(spare_.F, s.particles.F, "explicit.spare_F");
    g2p_apic(s.grid, s.scene.shape_function, s.particles, s.fields.momentum, s.fields.momentum,
             s.fields.acceleration, g2p, bins, &spare_);
    swap_kinematics();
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

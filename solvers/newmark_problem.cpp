#include "solvers/newmark_problem.hpp"
#include <cmath>
#include <limits>

namespace ipg {

NewmarkProblem::NewmarkProblem(SimulationState& state, PhaseTimers& timers)
    : state_(state), timers_(timers), settings_(state.scene.implicit) {
  particles_.allocate(state.particles.count);
  newmark_.beta = settings_.beta;
  newmark_.gamma = settings_.gamma;
  newmark_.velocity_kinematics = settings_.kinematics == "velocity";
  newmark_.recompute_acceleration = settings_.acceleration == "recompute";
  newmark_.carry_acceleration = settings_.acceleration == "carried";
  newmark_.predictor_acceleration = settings_.predictor == "acceleration";
  auto mass = state.particles.mass;
  double lightest = 0;
  Kokkos::parallel_reduce(
      "ipg::lightest_particle", Kokkos::RangePolicy<ExecSpace>(0, state.particles.count),
      KOKKOS_LAMBDA(const int p, double& m) { m = kmath::fmin(m, mass(p)); }, Kokkos::Min<double>(lightest));
  // Every rank the same floor, whichever particles it holds now.
  const double mine = state.particles.count > 0 ? lightest : std::numeric_limits<double>::infinity();
  const double everywhere = state.domain ? state.domain->min(mine) : mine;
  newmark_.mass_floor = std::isfinite(everywhere) ? 1e-12 * everywhere : 0.0;
  if (state.domain) share_slab_edges();
}

void NewmarkProblem::share_slab_edges() {
  DomainDecomposition* domain = state_.domain.get();
  const Grid* grid = &state_.grid;
  grid_.shared.scalars = [domain, grid](const DeviceView<double*>& field) {
    domain->sum_shared_nodes(*grid, {{field}, {}, {}});
  };
  grid_.shared.vectors = [domain, grid](const DeviceView<double* [3]>& field) {
    domain->sum_shared_nodes(*grid, {{}, {field}, {}});
  };
  grid_.shared.tensors = [domain, grid](const DeviceView<double* [3][3]>& field) {
    domain->sum_shared_nodes(*grid, {{}, {}, {field}});
  };
}

void NewmarkProblem::sum_shared(const SharedFields& fields) {
  if (!state_.domain) return;
  auto timer = timers_.scope("shared_nodes");
  state_.domain->sum_shared_nodes(state_.grid, fields);
}

bool NewmarkProblem::any_rank(bool value) const {
  return state_.domain ? !state_.domain->all(!value) : value;
}

bool NewmarkProblem::begin_step(double t, double dt) {
  SimulationState& s = state_;
  newmark_.dt = dt;
  {
    auto timer = timers_.scope("migration_sort");
    s.begin_step();
    if (static_cast<int>(particles_.F_trial.extent(0)) != s.particles.count)
      particles_.allocate(s.particles.count);
  }
  BoundaryRuntime::ParticleState particle_state;
  {
    auto timer = timers_.scope("particle_ops");
    particle_state = s.boundaries->prepare_particles(s.particles, t, dt);
  }
  newmark_.impulse_lever = particle_state.impulse_lever;
  {
    auto timer = timers_.scope("grid_fit");
    bins_ = s.fit_grid(); // the positions stay put until the step is committed
    grid_.fit(s.grid);
    Kokkos::fence();
  }
  if (newmark_.carry_acceleration && !acceleration_initialised_) {
    // Start Newmark from the acceleration the initial state really has, a = f / m + g
    // (with a^0 = 0 the first step would lag by dt a / 2 for ever, e.g. in free fall);
    // impulses are velocity jumps, not part of it.
    auto timer = timers_.scope("p2g");
    P2GOptions forces;
    forces.stress_force = true;
    clear_grid(s.fields, forces);
    p2g_apic(s.grid, s.scene.shape_function, s.particles, s.materials, s.fields, forces, bins_);
    sum_shared({{s.fields.mass}, {s.fields.momentum, s.fields.force}, {}});
    grid_acceleration(s.grid, s.fields, s.gravity);
    G2POptions gather;
    gather.acceleration_only = true;
    gather.store_acceleration = true;
    g2p_apic(s.grid, s.scene.shape_function, s.particles, s.fields.momentum, s.fields.momentum,
             s.fields.acceleration, gather);
    acceleration_initialised_ = true;
  }
  if (newmark_.recompute_acceleration) {
    // f_int at t_n into fields.acceleration (the main P2G below leaves it alone).
    auto timer = timers_.scope("p2g");
    P2GOptions internal;
    internal.stress_force = true;
    clear_grid(s.fields, internal);
    p2g_apic(s.grid, s.scene.shape_function, s.particles, s.materials, s.fields, internal, bins_);
    sum_shared({{}, {s.fields.force}, {}});
    Kokkos::deep_copy(s.fields.acceleration, s.fields.force);
  }
  P2GOptions options;
  options.stress_force = false; // stresses live in the residual
  options.external_force = particle_state.impulse;
  options.acceleration = newmark_.carry_acceleration;
  options.prescribed = particle_state.prescribed;
  options.set_transfer(s.scene.rpic_damping);
  {
    auto timer = timers_.scope("p2g");
    clear_grid(s.fields, options);
    if (!particle_state.impulse) Kokkos::deep_copy(s.fields.force, 0.0);
    p2g_apic(s.grid, s.scene.shape_function, s.particles, s.materials, s.fields, options, bins_);
    if (s.domain) {
      // Each field once: the ones this P2G wrote.
      GridFields& f = s.fields;
      SharedFields wrote{{f.mass}, {f.momentum, f.force}, {}};
      if (options.acceleration) wrote.vectors.push_back(f.acceleration);
      if (options.prescribed) {
        wrote.scalars.push_back(f.prescribed_mass);
        wrote.vectors.push_back(f.prescribed_momentum);
      }
      sum_shared(wrote);
    }
    implicit_prepare_grid(s.grid, s.fields, grid_, newmark_, s.gravity);
    Kokkos::fence();
  }
  step_time_ = t;
  prescribed_ = particle_state.prescribed;
  if (has_contact_rules()) reset_contacts(grid_); // else no node ever leaves kContactRule
  const bool changed = classify();
  if (newmark_.velocity_kinematics) {
    auto timer = timers_.scope("dof_setup");
    compute_base_gradient(s.grid, s.scene.shape_function, s.particles, grid_, particles_, dt);
  }
  return changed;
}

bool NewmarkProblem::classify() {
  SimulationState& s = state_;
  auto timer = timers_.scope("dof_setup");
  int boundary_count = 0;
  const GridBoundaryList& boundaries = s.boundaries->grid_boundaries(step_time_, boundary_count);
  // The layout is rebuilt on every rank when it changed on any (the maps are collective).
  const bool changed =
      any_rank(classify_dofs(s.grid, s.fields, grid_, newmark_, boundaries, boundary_count, prescribed_));
  if (static_cast<int>(scratch_.extent(0)) != grid_.free_dofs) {
    fd_base_ = FreeVector("implicit.fd_base", grid_.free_dofs);
    fd_plus_ = FreeVector("implicit.fd_plus", grid_.free_dofs);
    fd_minus_ = FreeVector("implicit.fd_minus", grid_.free_dofs);
    scratch_ = FreeVector("implicit.scratch", grid_.free_dofs);
    trial_x_ = FreeVector("implicit.trial_x", grid_.free_dofs);
  }
  Kokkos::fence();
  trial_valid_ = false;
  return changed;
}

bool NewmarkProblem::has_contact_rules() const {
  for (const BoundaryCondition& bc : state_.scene.boundary_conditions)
    if (bc.kind == BoundaryKind::SurfaceCollider &&
        (bc.surface == SurfaceType::Separate || (bc.surface == SurfaceType::Slip && bc.friction > 0)))
      return true;
  return false;
}

bool NewmarkProblem::has_friction() const {
  for (const BoundaryCondition& bc : state_.scene.boundary_conditions)
    if (bc.kind == BoundaryKind::SurfaceCollider && bc.friction > 0) return true;
  return false;
}

int NewmarkProblem::update_contact_set(const ConstFreeVector& x) {
  {
    auto timer = timers_.scope("residual");
    implicit_gradient(state_.grid, state_.scene.shape_function, state_.particles, state_.materials, bins_, grid_,
                      particles_, newmark_, x, scratch_, false, true);
    Kokkos::deep_copy(trial_x_, x);
    trial_valid_ = true;
    trial_from_gradient_ = false;
  }
  auto timer = timers_.scope("dof_setup");
  const int changed = update_contacts(grid_, newmark_, x, 1e-3);
  Kokkos::fence();
  return state_.domain ? static_cast<int>(state_.domain->sum(static_cast<long long>(changed))) : changed;
}

void NewmarkProblem::predictor(const FreeVector& x) const {
  implicit_predictor(grid_, newmark_, x);
}

InternalForceResult NewmarkProblem::gradient(const ConstFreeVector& x, const FreeVector& g, bool want_energy) {
  auto timer = timers_.scope("residual");
  InternalForceResult r =
      implicit_gradient(state_.grid, state_.scene.shape_function, state_.particles, state_.materials, bins_, grid_,
                        particles_, newmark_, x, g, want_energy);
  Kokkos::deep_copy(trial_x_, x);
  trial_valid_ = true;
  Kokkos::fence();
  if (state_.domain) {
    r.min_J = state_.domain->min(r.min_J);
    r.finite = state_.domain->all(r.finite);
  }
  trial_result_ = r;
  trial_from_gradient_ = true;
  return r;
}

InternalForceResult NewmarkProblem::trial_check(const ConstFreeVector& x) {
  if (trial_from_gradient_ && trial_state_is(x)) return trial_result_;
  return gradient(x, scratch_, false);
}

double NewmarkProblem::potential(const ConstFreeVector& x, double elastic_energy,
                                 const DeviceView<const int*>* counted) const {
  const double local = incremental_potential(grid_, newmark_, x, elastic_energy, counted);
  return state_.domain ? state_.domain->sum(local) : local;
}

void NewmarkProblem::setup_jacobian(const ConstFreeVector& x, const std::string& preconditioner) {
  auto timer = timers_.scope("jacobian_setup");
  const bool exact = settings_.jvp == "exact";
  const bool needs_tangent = exact || (preconditioner != "paper_diagonal" && preconditioner != "none");
  if (!exact) Kokkos::deep_copy(fd_base_, x);
  if (needs_tangent) {
    // F_trial may belong to another point (a line-search trial, an FD product).
    if (!trial_state_is(x)) gradient(x, scratch_, false);
    const PreconditionerInfo* info = find_preconditioner(preconditioner);
    compute_tangents(state_.particles, state_.materials, particles_, newmark_.dt, settings_.project_spd,
                     info && info->assembled && !settings_.project_spd);
  }
  if (preconditioner == "paper_diagonal")
    compute_paper_diagonal(state_.grid, state_.scene.shape_function, state_.particles, state_.materials, bins_,
                           grid_, newmark_);
  if (preconditioner == "block_jacobi")
    compute_block_diagonal_inverse(state_.grid, state_.scene.shape_function, state_.particles, state_.materials,
                                   bins_, grid_, particles_, newmark_);
  Kokkos::fence();
}

void NewmarkProblem::apply_jacobian(const ConstFreeVector& p, const FreeVector& y) {
  auto timer = timers_.scope("jacobian_products");
  if (settings_.jvp == "exact") {
    apply_hessian(state_.grid, state_.scene.shape_function, state_.particles, state_.materials, bins_, grid_,
                  particles_, newmark_, p, y);
    Kokkos::fence();
    return;
  }
  // Central differences, eps chosen so that |eps p|_inf = fd_scale (the paper's 1e-4).
  double p_max = 0;
  Kokkos::parallel_reduce(
      "ipg::fd_norm", Kokkos::RangePolicy<ExecSpace>(0, grid_.free_dofs),
      KOKKOS_LAMBDA(const int i, double& m) { m = kmath::fmax(m, kmath::fabs(p(i))); },
      Kokkos::Max<double>(p_max));
  if (state_.domain) p_max = state_.domain->max(p_max); // one eps on every rank
  if (p_max == 0) {
    Kokkos::deep_copy(y, 0.0);
    return;
  }
  const double eps = settings_.fd_scale / p_max;
  auto base = fd_base_, plus = fd_plus_, minus = fd_minus_;
  Kokkos::parallel_for(
      "ipg::fd_points", Kokkos::RangePolicy<ExecSpace>(0, grid_.free_dofs), KOKKOS_LAMBDA(const int i) {
        plus(i) = base(i) + eps * p(i);
        minus(i) = base(i) - eps * p(i);
      });
  implicit_gradient(state_.grid, state_.scene.shape_function, state_.particles, state_.materials, bins_, grid_,
                    particles_, newmark_, plus, y, false);
  implicit_gradient(state_.grid, state_.scene.shape_function, state_.particles, state_.materials, bins_, grid_,
                    particles_, newmark_, minus, scratch_, false);
  trial_valid_ = false;
  auto g_minus = scratch_;
  Kokkos::parallel_for(
      "ipg::fd_difference", Kokkos::RangePolicy<ExecSpace>(0, grid_.free_dofs),
      KOKKOS_LAMBDA(const int i) { y(i) = (y(i) - g_minus(i)) / (2.0 * eps); });
  Kokkos::fence();
}

void NewmarkProblem::apply_diagonal_preconditioner(const std::string& kind, const ConstFreeVector& x,
                                                   const FreeVector& y) const {
  if (kind == "paper_diagonal")
    apply_paper_diagonal_inverse(grid_, x, y);
  else if (kind == "patch_jacobi")
    for (int shift = 0; shift < 2; ++shift)
      apply_patch_inverses(patches_[shift], x, y, 0.5, shift > 0);
  else
    apply_block_diagonal_inverse(grid_, x, y);
}

TangentPattern NewmarkProblem::tangent_pattern(MatrixLayout layout, bool interleaved) const {
  return build_tangent_pattern(state_.grid, state_.scene.shape_function, grid_, layout, interleaved);
}

void NewmarkProblem::assemble(const TangentPattern& pattern, const DeviceView<double*>& values, bool projected,
                              const DeviceView<const int*>* mass_nodes) const {
  const auto& tangent = projected && !settings_.project_spd ? particles_.projected_tangent : particles_.tangent;
  assemble_hessian(state_.grid, state_.scene.shape_function, state_.particles, state_.materials, bins_, grid_,
                   tangent, newmark_, pattern, values, mass_nodes, projected || settings_.project_spd);
  Kokkos::fence();
}

void NewmarkProblem::block_diagonal_from_tangent(const TangentPattern& pattern,
                                                 const DeviceView<const double*>& values) {
  block_diagonal_inverse_from_tangent(grid_, pattern, values);
  Kokkos::fence();
}

void NewmarkProblem::patch_inverses_from_tangent(const TangentPattern& pattern,
                                                 const DeviceView<const double*>& values, bool new_layout) {
  if (new_layout || patches_[0].count == 0) {
    const std::vector<NodeIndex3> nodes = free_node_coordinates();
    for (int shift = 0; shift < 2; ++shift)
      patches_[shift] = build_node_patches(grid_, nodes, shift);
  }
  for (const NodePatches& patches : patches_)
    ipg::patch_inverses_from_tangent(grid_, pattern, values, patches);
  Kokkos::fence();
}

void NewmarkProblem::to_node_blocks(const ConstFreeVector& x, const FreeVector& blocks) const {
  free_to_node_blocks(grid_, x, blocks);
}

void NewmarkProblem::from_node_blocks(const ConstFreeVector& blocks, const FreeVector& x) const {
  node_blocks_to_free(grid_, blocks, x);
}

std::vector<NodeIndex3> NewmarkProblem::free_node_coordinates() const {
  return free_node_indices(state_.grid, grid_);
}

std::vector<char> NewmarkProblem::fixed_components() const {
  auto dof = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), grid_.dof);
  auto nodes = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), grid_.free_nodes);
  std::vector<char> fixed(3 * static_cast<std::size_t>(grid_.free_node_count));
  for (int fi = 0; fi < grid_.free_node_count; ++fi)
    for (int a = 0; a < 3; ++a)
      fixed[3 * fi + a] = dof(nodes(fi), a) < 0;
  return fixed;
}

void NewmarkProblem::apply_tangent_matrix(const TangentPattern& pattern, const DeviceView<const double*>& values,
                                          const ConstFreeVector& p, const FreeVector& y) const {
  ipg::apply_tangent_matrix(grid_, pattern, values, p, y);
  Kokkos::fence();
}

double NewmarkProblem::grid_spacing() const {
  return state_.grid.h;
}

bool NewmarkProblem::trial_state_is(const ConstFreeVector& x) const {
  int differ = 1;
  if (trial_valid_) {
    auto last = trial_x_;
    differ = 0;
    Kokkos::parallel_reduce(
        "ipg::compare_trial_state", Kokkos::RangePolicy<ExecSpace>(0, grid_.free_dofs),
        KOKKOS_LAMBDA(const int i, int& n) { n += x(i) != last(i); }, differ);
  }
  // Decided alike on every rank: the recomputation it saves is collective.
  return !any_rank(differ != 0);
}

std::vector<long long> NewmarkProblem::global_ids(MatrixLayout layout) const {
  const auto coords = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), state_.grid.node_coords);
  const auto free_nodes = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), grid_.free_nodes);
  const auto node = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), grid_.free_dof_node);
  const auto comp = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), grid_.free_dof_component);
  const long long side = state_.grid.n + 1;
  const auto global_node = [&](int n) { return (coords(n, 0) * side + coords(n, 1)) * side + coords(n, 2); };
  std::vector<long long> ids(unknowns(layout));
  for (std::size_t u = 0; u < ids.size(); ++u)
    ids[u] = layout == MatrixLayout::FreeDofs ? 3 * global_node(node(u)) + comp(u)
                                              : 3 * global_node(free_nodes(u / 3)) + u % 3;
  return ids;
}

std::vector<int> NewmarkProblem::unknown_nodes(MatrixLayout layout) const {
  const auto node = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), grid_.free_dof_node);
  const auto free_index = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), grid_.free_node_index);
  std::vector<int> nodes(unknowns(layout));
  for (std::size_t u = 0; u < nodes.size(); ++u)
    nodes[u] = layout == MatrixLayout::FreeDofs ? free_index(node(u)) : static_cast<int>(u / 3);
  return nodes;
}

void NewmarkProblem::commit(const ConstFreeVector& x) {
  if (!trial_state_is(x)) gradient(x, scratch_, false);
  auto timer = timers_.scope("g2p");
  implicit_commit(state_.grid, state_.scene.shape_function, state_.particles, state_.materials, grid_, particles_,
                  newmark_, state_.scene.grid_v_damping_scale, x);
  Kokkos::fence();
}

} // namespace ipg

#pragma once
// The physics of one implicit step as the nonlinear solver sees it: the gradient
// G(du) = -R(du), its Jacobian action and the preconditioner data, all through
// kernels. No Trilinos types here; implicit_solver.cpp wraps these calls in
// Tpetra vectors and operators for NOX and Belos.
#include "kernels/grid_hierarchy.hpp"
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
  // Contact with separate or frictional colliders is an active set: after a converged
  // solve, update_contact_set(x) re-checks it at x (returns how many nodes changed),
  // classify() re-numbers the DOFs for it (true when the layout changed).
  bool has_contact_rules() const;
  bool has_friction() const;
  int update_contact_set(const ConstFreeVector& x);
  bool classify();
  int free_dofs() const { return grid_.free_dofs; }
  // Free nodes on an oblique slip plane (the assembled product does not carry their projection).
  int oblique_constraints() const { return grid_.oblique_count; }

  void predictor(const FreeVector& x) const;
  // g = G(x); also leaves F_trial at x on the particles' trial state.
  InternalForceResult gradient(const ConstFreeVector& x, const FreeVector& g, bool want_energy);
  // min det F_trial and finiteness at x: the last gradient()'s when it was at x (a
  // converged Newton solve's last residual), else from a new residual pass.
  InternalForceResult trial_check(const ConstFreeVector& x);
  // Over all ranks; `counted`: the DOFs this rank owns (null on one rank: all).
  double potential(const ConstFreeVector& x, double elastic_energy,
                   const DeviceView<const int*>* counted = nullptr) const;

  // Linearises at x: tangents (and the FD base point), preconditioner diagonals.
  // `preconditioner` is the one to prepare now ("none" while it is lagged).
  void setup_jacobian(const ConstFreeVector& x, const std::string& preconditioner);
  void apply_jacobian(const ConstFreeVector& p, const FreeVector& y);
  void apply_diagonal_preconditioner(const std::string& kind, const ConstFreeVector& x, const FreeVector& y) const;
  // `interleaved`: values in the order our kernels read fastest, not CSR (see TangentPattern).
  TangentPattern tangent_pattern(MatrixLayout layout = MatrixLayout::FreeDofs, bool interleaved = false) const;
  // H assembled from the tangents at the last setup_jacobian: the SPD-projected
  // ones (for preconditioners) or the exact ones (for the assembled product).
  // `mass_nodes`: the free nodes whose rows get the mass term (see assemble_hessian).
  void assemble(const TangentPattern& pattern, const DeviceView<double*>& values, bool projected = true,
                const DeviceView<const int*>* mass_nodes = nullptr) const;
  // The block-Jacobi inverse read from an assembled exact H (free-DOF layout, one
  // rank, no oblique slip nodes) instead of setup_jacobian's particle pass.
  void block_diagonal_from_tangent(const TangentPattern& pattern, const DeviceView<const double*>& values);
  // patch_jacobi: the inverses of two partitions into 2 x 2 x 2 node patches, staggered
  // by one node, read from an assembled exact H (free-DOF layout, one rank); applied
  // as their mean. `new_layout` regroups the patches first.
  void patch_inverses_from_tangent(const TangentPattern& pattern, const DeviceView<const double*>& values,
                                   bool new_layout);
  // y = H p with an assembled H (free-DOF layout, one rank).
  void apply_tangent_matrix(const TangentPattern& pattern, const DeviceView<const double*>& values,
                            const ConstFreeVector& p, const FreeVector& y) const;
  // Free-DOF vectors <-> the node-block layout (3 per free node) multigrid works in.
  void to_node_blocks(const ConstFreeVector& x, const FreeVector& blocks) const;
  void from_node_blocks(const ConstFreeVector& blocks, const FreeVector& x) const;
  int free_nodes() const { return grid_.free_node_count; }
  std::vector<NodeIndex3> free_node_coordinates() const; // integer (i, j, k) per free node
  std::vector<char> fixed_components() const;            // 3 per free node
  double grid_spacing() const;
  double time_step() const { return newmark_.dt; }
  int stencil_reach() const { return tangent_reach(state_.scene.shape_function); }
  int particle_count() const { return state_.particles.count; }
  // For the distributed maps, per unknown of a layout (free DOFs, or 3 per free node):
  // its global id, 3 node + component with nodes numbered over the whole (n + 1)^3
  // grid, and its free node (index among free nodes).
  int unknowns(MatrixLayout layout) const {
    return layout == MatrixLayout::FreeDofs ? grid_.free_dofs : 3 * grid_.free_node_count;
  }
  std::vector<long long> global_ids(MatrixLayout layout) const;
  std::vector<int> unknown_nodes(MatrixLayout layout) const;

  // G2P with the converged increment (recomputes F_trial at x first).
  void commit(const ConstFreeVector& x);

  // With carried accelerations: whether a^0 has been computed (checkpointed, so that
  // a resumed run keeps the carried a instead of starting Newmark afresh).
  bool acceleration_initialised() const { return acceleration_initialised_; }
  void set_acceleration_initialised(bool done) { acceleration_initialised_ = done; }

private:
  SimulationState& state_;
  PhaseTimers& timers_;
  const ImplicitSettings& settings_;
  NewmarkParameters newmark_;
  ImplicitGrid grid_;
  ImplicitParticles particles_;
  NodePatches patches_[2]; // patch_jacobi: the two staggered partitions
  FreeVector fd_base_, fd_plus_, fd_minus_, scratch_;
  FreeVector trial_x_; // the x that the particles' F_trial belongs to
  bool trial_valid_ = false;
  InternalForceResult trial_result_; // gradient()'s result at trial_x_ (when trial_from_gradient_)
  bool trial_from_gradient_ = false;
  double step_time_ = 0;
  bool prescribed_ = false;
  bool trial_state_is(const ConstFreeVector& x) const;
  // Several ranks: the kernels' slab-edge sums, the P2G fields' sums, and a flag true
  // on any rank (no-ops and the flag itself on one rank).
  void share_slab_edges();
  void sum_shared(const SharedFields& fields);
  bool any_rank(bool value) const;
  bool acceleration_initialised_ = false;
  const ParticleBins* bins_ = nullptr; // this step's, for the coloured scatters (null: atomics)
};

} // namespace ipg

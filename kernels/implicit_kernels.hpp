#pragma once
// Kokkos kernels of the implicit Newmark step (METHOD.md section 3). They work on
// raw Views of the free degrees of freedom; the solver layer wraps those in Tpetra
// vectors. Sign convention: the solver sees G(du) = -R(du) = grad E(du), the
// gradient of the incremental potential, so that its Jacobian H = -dR/ddu is the
// (symmetric, for hyperelastic materials) Hessian that preconditioners expect.
#include "core/grid.hpp"
#include "core/math3.hpp"
#include "core/particles.hpp"
#include "core/scene.hpp"
#include "kernels/transfers.hpp"
#include <array>
#include <functional>
#include <vector>

namespace ipg {

using FreeVector = Kokkos::View<double*, Kokkos::LayoutLeft, MemSpace>;
using ConstFreeVector = Kokkos::View<const double*, Kokkos::LayoutLeft, MemSpace>;

struct NewmarkParameters {
  double beta = 0.25, gamma = 0.5, dt = 1e-3;
  bool velocity_kinematics = false; // F from (I + dt grad v^{n+1}) F^n
  bool carry_acceleration = false;
  // The P2G acceleration field holds f_int (a^n = (f_int + f_ext) / m), not m a.
  bool recompute_acceleration = true;
  // Newton's first iterate: dt v^n + dt^2 / 2 a^n (true) or dt v^n (false).
  bool predictor_acceleration = false;
  // The P2G force field holds impulses (mean force over the step), delivered as a
  // velocity jump at the impulse's centroid, impulse_lever * dt before the step's
  // end: exact for free motion however short the impulse is against the step.
  double impulse_lever = 1.0;
  // Nodes below this mass are inactive: a particle's quadratic B-spline weight on a
  // node 1.5 cells away is zero up to round-off (1e-30 relative at one particle per
  // cell, at cell centres), and such a node would be a free DOF with neither mass nor
  // stiffness. Set from the lightest particle.
  double mass_floor = 0;
  // d F_trial / d(grad du): 1 (newmark kinematics) or gamma / beta (velocity).
  double deformation_scale() const { return velocity_kinematics ? gamma / beta : 1.0; }
  double mass_scale() const { return 1.0 / (beta * dt * dt); }  // m / (beta dt^2)
  double velocity_scale() const { return gamma / (beta * dt); } // S
};

// A contact node's state in the active set: as the rule says (kContactRule), let go
// (the wall pulled), stuck (friction holds it: all components at rest) or held in
// contact (a separate wall the node moved into).
enum ContactState { kContactRule = 0, kContactReleased = 1, kContactStuck = 2, kContactHeld = 3 };

// Degree-of-freedom states per node component.
constexpr int kInactiveDof = -2;
constexpr int kFixedDof = -1;

// A run spread over MPI ranks: nodes at a slab edge hold only this rank's particles'
// share after a scatter. These sum such a node field over the ranks (every rank
// holding a node gets the total); the kernels call them between their particle
// scatter and their node loop. Empty on one rank.
struct SharedNodeSums {
  std::function<void(const DeviceView<double*>&)> scalars;
  std::function<void(const DeviceView<double* [3]>&)> vectors;
  std::function<void(const DeviceView<double* [3][3]>&)> tensors;
};

// The grid side of one implicit step; node-indexed fields span the grid's active
// nodes (at least; fit() sizes them).
struct ImplicitGrid {
  DeviceView<double*> mass; // the P2G node mass (shared with GridFields)
  DeviceView<double*[3]> v_n, a_n, f_ext, du_star, v_hist;
  DeviceView<double* [3]> du; // current trial increment (fixed DOFs prescribed)
  // A Krylov direction scattered to nodes; zero off the free DOFs (set per step).
  DeviceView<double* [3]> direction;
  // Scatter target: -f_int or its differential; only free-DOF entries are read.
  DeviceView<double* [3]> force;
  DeviceView<int* [3]> dof;                           // free index, kFixedDof or kInactiveDof
  DeviceView<int* [3]> previous_dof;                  // the previous step's, to detect layout changes
  DeviceView<int*> free_node_index;                   // node -> index among nodes with a free DOF, or -1
  DeviceView<int*> free_dof_node, free_dof_component; // free DOF -> (node, component)
  DeviceView<int*> free_nodes;                        // nodes with at least one free DOF
  DeviceView<double* [3][3]> block_inverse;           // per free node (preconditioner)
  // Slip constraints whose normal is not a coordinate axis: all three components stay
  // free, and the residual and Jacobian are projected (P = I - n n^T) with the normal
  // component held at its target by a mass-scaled row (oblique_nodes lists them).
  DeviceView<double* [3]> slip_normal; // per node: the unit normal, or 0
  DeviceView<int*> oblique_nodes;
  int oblique_count = 0;
  // Contact with slip / separate colliders, as an active set re-checked after each
  // solve (update_contacts): per node the collider's normal (0: none), kind (1 slip,
  // 2 separate), Coulomb coefficient, state (ContactState) and the lagged friction
  // force on it.
  DeviceView<double*[3]> contact_normal, friction_force;
  DeviceView<int*> contact_kind, contact_state;
  DeviceView<double*> contact_friction;
  DeviceView<double*> paper_diagonal; // per node (preconditioner)
  int free_dofs = 0, free_node_count = 0;
  long long grid_layout_version = -1; // the grid layout `previous_dof` refers to
  SharedNodeSums shared;              // set when the run is spread over ranks

  // Sizes the fields for the grid's active nodes (reallocating only to grow).
  void fit(const Grid& grid);
};

// Per-particle state of the trial deformation.
struct ImplicitParticles {
  DeviceView<double* [3][3]> F_trial;
  DeviceView<double* [3][3]> base_gradient; // velocity kinematics: dt sum v_hist grad w^T
  DeviceView<double* [9][9]> tangent;       // dP/dF at F_trial
  // Positive-definite projection of `tangent`, for the assembled preconditioners
  // (incomplete factorisations break down on an indefinite tangent); allocated on use.
  DeviceView<double* [9][9]> projected_tangent;
  void allocate(int count);
};

// From the P2G fields (mass, momentum, force = particle forces, acceleration = m a):
// v^n, a^n (or 0), f^ext = sum w f_p + m g, du* and v_hist.
void implicit_prepare_grid(const Grid& grid, const GridFields& fields, ImplicitGrid& ig,
                           const NewmarkParameters& newmark, const Vec3& gravity);

// Classifies every node component: inactive (massless), fixed (Dirichlet, with its
// du set so that v^{n+1} equals the target), or free; then numbers the free DOFs
// node by node. Returns true when the free-DOF layout differs from the previous
// call's (the map, matrix graph and preconditioner structure must be rebuilt).
// What a condition does at a node is kernels/boundary_rules.hpp's node_constraint
// (the explicit solver's rule too), probed with the predicted velocity
// v^n + dt f^ext / m: prescribed velocities fix all components, bounding-box walls and
// axis-aligned slip planes the normal one, oblique slip planes become projected
// constraints (slip_normal); enforce_particle_translation: nodes where the prescribed
// particles carry at least half the mass (the explicit solver uses the same rule).
bool classify_dofs(const Grid& grid, const GridFields& fields, ImplicitGrid& ig, const NewmarkParameters& newmark,
                   const GridBoundaryList& boundaries, int boundary_count, bool prescribed);

// Starts a step's active set: every contact node as its rule says, no friction.
void reset_contacts(ImplicitGrid& ig);

// The active-set update after a converged solve at du (F_trial and the internal
// forces at every node must be those of du: call implicit_gradient with
// `all_nodes`). From the wall force w = G at each contact node and the end-of-step
// velocity: a separate wall that pulls (w.n < 0) lets go, a free node behind it
// that moves in is held; with friction mu, a node sticks when the tangential force
// that stops it is at most mu w.n, else it slides under the friction force
// mu w.n against its motion. Returns the number of nodes whose state changed or
// whose friction force moved by more than `tolerance` of mu w.n.
int update_contacts(const ImplicitGrid& ig, const NewmarkParameters& newmark, const ConstFreeVector& du,
                    double tolerance);

// Oblique slip constraints: a displacement's normal component set to its target
// (zero normal velocity), x <- P x + target n; a Jacobian product's normal row,
// y <- P y + m / (beta dt^2) (n . p) n.
void constrain_oblique(const ImplicitGrid& ig, const NewmarkParameters& newmark, const FreeVector& x);
void constrain_oblique_product(const ImplicitGrid& ig, const NewmarkParameters& newmark, const ConstFreeVector& p,
                               const FreeVector& y);

// x_free = du^(0) = dt v^n (+ dt^2 / 2 a^n with predictor_acceleration) on free DOFs.
void implicit_predictor(const ImplicitGrid& ig, const NewmarkParameters& newmark, const FreeVector& x);

// Velocity kinematics: per-particle dt sum_I v_hist_I grad w^T (fixed per step).
void compute_base_gradient(const Grid& grid, ShapeFunction shape, const Particles& particles,
                           const ImplicitGrid& ig, ImplicitParticles& ip, double dt);

struct InternalForceResult {
  double elastic_energy = 0; // sum V0 Psi(F_trial)
  double min_J = 1;          // smallest det F_trial
  bool finite = true;
};

// G(du) = m (du - du*) / (beta dt^2) - f_int(du) - f_ext on the free DOFs, and
// F_trial on the particles. `bins` (or null: atomics) as for p2g_apic.
// With `all_nodes` the internal forces are left valid at every node, fixed ones too
// (for update_contacts), at the cost of clearing the whole force field.
InternalForceResult implicit_gradient(const Grid& grid, ShapeFunction shape, const Particles& particles,
                                      const std::vector<MaterialRange>& materials, const ParticleBins* bins,
                                      ImplicitGrid& ig, ImplicitParticles& ip, const NewmarkParameters& newmark,
                                      const ConstFreeVector& du, const FreeVector& gradient, bool want_energy,
                                      bool all_nodes = false);

// The incremental potential E(du) given the elastic energy from implicit_gradient.
// `counted`: the free DOFs whose nodal terms this rank adds (on several ranks, the
// ones it owns, so that a shared node counts once); null: all.
double incremental_potential(const ImplicitGrid& ig, const NewmarkParameters& newmark, const ConstFreeVector& du,
                             double elastic_energy, const DeviceView<const int*>* counted = nullptr);

// dP/dF at each particle's F_trial, through the return map of plastic materials
// (optionally projected to positive definite), and with `also_projected` its
// projection into ip.projected_tangent. dt: the step, for rate-dependent laws.
void compute_tangents(const Particles& particles, const std::vector<MaterialRange>& materials,
                      ImplicitParticles& ip, double dt, bool project_spd, bool also_projected);

// y = H p using the stored tangents (one particle pass; `bins` as for p2g_apic).
void apply_hessian(const Grid& grid, ShapeFunction shape, const Particles& particles,
                   const std::vector<MaterialRange>& materials, const ParticleBins* bins, ImplicitGrid& ig,
                   const ImplicitParticles& ip, const NewmarkParameters& newmark, const ConstFreeVector& p,
                   const FreeVector& y);

// The paper's diagonal W_I = m_I / (beta dt^2) + c sum V0 (lambda + 2 mu) |F^T grad w|^2
// and the exact 3x3 node-block diagonal of H (inverted), both from the stored state.
// `bins` as for p2g_apic.
void compute_paper_diagonal(const Grid& grid, ShapeFunction shape, const Particles& particles,
                            const std::vector<MaterialRange>& materials, const ParticleBins* bins,
                            ImplicitGrid& ig, const NewmarkParameters& newmark);
void compute_block_diagonal_inverse(const Grid& grid, ShapeFunction shape, const Particles& particles,
                                    const std::vector<MaterialRange>& materials, const ParticleBins* bins,
                                    ImplicitGrid& ig, const ImplicitParticles& ip,
                                    const NewmarkParameters& newmark);
void apply_paper_diagonal_inverse(const ImplicitGrid& ig, const ConstFreeVector& x, const FreeVector& y);
void apply_block_diagonal_inverse(const ImplicitGrid& ig, const ConstFreeVector& x, const FreeVector& y);

// How rows and columns of an assembled H are numbered.
//  - FreeDofs: one per free DOF (the Krylov space; Ifpack2 and the assembled product).
//  - NodeBlocks: three per node with a free DOF (3 fi + component), fixed components
//    decoupled with the node's mass term on the diagonal, so that multigrid sees
//    a constant block size of 3 and rigid-body modes per node.
enum class MatrixLayout { FreeDofs, NodeBlocks };

// Sparse pattern of H (CSR, columns sorted); neighbours are the nodes within
// support - 1 cells, the nodes two stencils can share. A node's rows are consecutive
// and share one column list.
struct TangentPattern {
  MatrixLayout layout = MatrixLayout::FreeDofs;
  DeviceView<std::size_t*> row_offsets;
  DeviceView<int*> columns;
  DeviceView<int**> neighbour_offset; // (free node, neighbour slot) -> column position or -1
  int reach = 2;
  int rows = 0;
  std::size_t nonzeros = 0;
  // The order of the values. CSR (false; what Tpetra and Ifpack2 read): a node's rows
  // one after the other. Interleaved (true; our kernels only): a node's rows column by
  // column, the entry of its r-th row and m-th column at row_offsets(first row) +
  // m * rows of the node + r, so that a neighbour's 3 x 3 block is 9 consecutive
  // values as in block CSR (the one-rank product then reads one stream, not three).
  bool interleaved = false;
  // Interleaved only, per free node: every column node has three free components, so
  // the node's columns come in triples of consecutive DOFs (one gather per triple).
  DeviceView<char*> column_triples;
  // The neighbour slot of the row node itself (slots run z fastest over the
  // (2 reach + 1)^3 box).
  int centre_slot() const {
    const int width = 2 * reach + 1;
    return (reach * width + reach) * width + reach;
  }
};
// Node distance over which two nodes share a particle (couple in H).
inline int tangent_reach(ShapeFunction shape) {
  return shape == ShapeFunction::CubicBSpline ? 3 : 2;
}
TangentPattern build_tangent_pattern(const Grid& grid, ShapeFunction shape, const ImplicitGrid& ig,
                                     MatrixLayout layout = MatrixLayout::FreeDofs, bool interleaved = false);
// Fills `values` (in the pattern's order) with H built from `tangent` (`bins` as for
// p2g_apic): this rank's particles' share of every row, and the mass term on the rows
// of the free nodes in `mass_nodes` (free-node indices; null: all), so that on
// several ranks the rows' sums over ranks count each node's mass once.
// `projected_tangent`: `tangent` is PSD-projected, so symmetric for every material
// (an elastic material's always is): the binned kernel then sums half the node blocks.
void assemble_hessian(const Grid& grid, ShapeFunction shape, const Particles& particles,
                      const std::vector<MaterialRange>& materials, const ParticleBins* bins,
                      const ImplicitGrid& ig, const DeviceView<double* [9][9]>& tangent,
                      const NewmarkParameters& newmark, const TangentPattern& pattern,
                      const DeviceView<double*>& values, const DeviceView<const int*>* mass_nodes = nullptr,
                      bool projected_tangent = false);

// compute_block_diagonal_inverse's result read from an assembled H (free-DOF layout,
// the mass term on every row, one rank, no oblique slip nodes): one pass over the
// nodes instead of one over the particles.
void block_diagonal_inverse_from_tangent(const ImplicitGrid& ig, const TangentPattern& pattern,
                                         const DeviceView<const double*>& values);
// y = H p for an assembled H in the free-DOF layout (one rank: columns are free DOFs).
// A node's rows share one column list, so each node reads it and gathers p once for
// all its rows (Tpetra's CSR product reads both per row); fastest on an interleaved
// pattern, whose values it reads as one stream.
void apply_tangent_matrix(const ImplicitGrid& ig, const TangentPattern& pattern,
                          const DeviceView<const double*>& values, const ConstFreeVector& p, const FreeVector& y);

// Block Jacobi over patches of 2 x 2 x 2 grid nodes (patch_jacobi): the free DOFs of
// up to 8 neighbouring nodes inverted together, so that the couplings between them,
// which node blocks leave to the Krylov method, are solved exactly. A partition groups
// the free nodes by (i + shift, j + shift, k + shift) / 2; built once per DOF layout,
// the inverses (dense, row-major, up to 24 x 24) from an assembled H per Newton matrix.
struct NodePatches {
  int count = 0;
  DeviceView<int*> member_offsets; // patch p's members: members(member_offsets(p) ...)
  DeviceView<int*> members;        // free-node indices, ascending within a patch
  DeviceView<int* [3]> corner;     // per member: its position in the patch (0 or 1 per axis)
  DeviceView<int*> dof_offsets;    // patch p's DOFs: dofs(dof_offsets(p) ...), members' in order
  DeviceView<int*> dofs;
  DeviceView<std::size_t*> inverse_offsets;
  DeviceView<double*> inverses;
};
// `free_node_ijk`: each free node's grid index (free-node order, host).
NodePatches build_node_patches(const ImplicitGrid& ig, const std::vector<std::array<int, 3>>& free_node_ijk,
                               int shift);
// Inverts each patch's block of an assembled H (free-DOF layout, one rank).
void patch_inverses_from_tangent(const ImplicitGrid& ig, const TangentPattern& pattern,
                                 const DeviceView<const double*>& values, const NodePatches& patches);
// y = scale (patch-block diagonal of H)^-1 x, or y += that when `add`.
void apply_patch_inverses(const NodePatches& patches, const ConstFreeVector& x, const FreeVector& y, double scale,
                          bool add);

// Free-DOF vector <-> node-block vector (3 per free node, zero on fixed components).
void free_to_node_blocks(const ImplicitGrid& ig, const ConstFreeVector& x, const FreeVector& blocks);
void node_blocks_to_free(const ImplicitGrid& ig, const ConstFreeVector& blocks, const FreeVector& x);

// Commits the converged step: grid v^{n+1}, a^{n+1}; G2P (v, C, a, x, F = F_trial,
// then the return map of plastic materials, which advances their plastic state).
void implicit_commit(const Grid& grid, ShapeFunction shape, Particles& particles,
                     const std::vector<MaterialRange>& materials, ImplicitGrid& ig, const ImplicitParticles& ip,
                     const NewmarkParameters& newmark, double damping, const ConstFreeVector& du);

} // namespace ipg

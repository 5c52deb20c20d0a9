#pragma once
// Particle <-> grid transfers (APIC) and the explicit grid update. The public
// functions take the shape function and materials at run time and dispatch to one
// kernel instantiation per (shape, material model) outside the particle loop.
#include "core/grid.hpp"
#include "core/math3.hpp"
#include "core/particles.hpp"
#include "core/scene.hpp"
#include <type_traits>
#include <vector>

namespace ipg {

struct P2GOptions {
  bool stress_force = true;    // explicit: f_I -= V0 tau grad w
  bool external_force = false; // particles carry forces (impulses)
  bool acceleration = false;   // implicit: m_I a_I = sum w m_p a_p
  bool prescribed = false;     // enforce_particle_translation is active
  bool apic = true;            // false: PIC (C ignored)
  // PhysGaussian's rpic_damping r: P2G uses (1 - r) C + r/2 (C - C^T), damping C's
  // non-rigid part toward the rigid rotation (RPIC); r < -0.001 means PIC.
  double rpic_damping = 0.0;
  void set_transfer(double rpic) {
    rpic_damping = rpic;
    apic = rpic >= -0.001;
  }
  // Without bins: Kokkos' ScatterView (a private copy of the node fields per thread,
  // summed afterwards) instead of atomics; kept for comparison.
  bool scatter_view = false;
};

// Activates exactly the grid blocks that the particles' stencils reach at their
// current positions (particles must be in the grid). Returns true when the set of
// active blocks changed: node ids then name other nodes than before.
bool fit_grid_to_particles(Grid& grid, ShapeFunction shape, const Particles& particles);

// Particles grouped by the grid block of their cell (block b holds cells 4 b .. 4 b + 3
// along each axis), per material range so that kernels stay one instantiation per
// material, in index order within a block. A stencil reaches one cell back and two
// ahead, so blocks two apart along every axis never write the same node: P2G scatters
// the 8 block colours (parities of the block coordinates) one after another without
// atomics, and sums in the same order whatever the thread count. Rebuilt whenever
// particles move.
struct ParticleBins {
  int active_blocks = 0;
  int colour_begin[9] = {0}; // the blocks of colour c have ranks [colour_begin[c], colour_begin[c + 1])
  long long layout_version = -1;
  DeviceView<int*> slot_rank; // grid block slot -> rank in colour order
  // Particles of key (range * active_blocks + rank) are order[offsets(key), offsets(key + 1)).
  DeviceView<int*> offsets, order;
  DeviceView<int*> key;             // scratch: each particle's key
  DeviceView<int**> chunk_position; // scratch: (thread chunk, key) slice cursors
};

// Bins the particles at their current positions into the blocks of a grid fitted to
// them.
void bin_particles(const Grid& grid, const Particles& particles, const std::vector<MaterialRange>& materials,
                   ParticleBins& bins);

// Adds v into a node field entry (or a ScatterView's proxy for it), atomically when
// other threads may write it.
template <bool Atomic, class Target> KOKKOS_INLINE_FUNCTION void scatter_add(Target&& target, double v) {
  if constexpr (Atomic)
    Kokkos::atomic_add(&target, v);
  else
    target += v;
}

// The blocks of one colour (parity per axis) of one material range: two blocks apart,
// so their stencils never share a node. count() of them; key(w) is the w-th one's bin key.
struct BlockColour {
  int first, blocks;
  BlockColour(const ParticleBins& bins, int range_index, int colour)
      : first(range_index * bins.active_blocks + bins.colour_begin[colour]),
        blocks(bins.colour_begin[colour + 1] - bins.colour_begin[colour]) {}
  int count() const { return blocks; }
  KOKKOS_INLINE_FUNCTION int key(int w) const { return first + w; }
};
using ColourPolicy = Kokkos::RangePolicy<ExecSpace, Kokkos::Schedule<Kokkos::Dynamic>>;

// Calls body(atomic, p) for the particles of materials[range_index], atomic a
// std::integral_constant<bool, ...> telling the body how to scatter: without bins all
// at once with atomics, else block colour by colour without them.
template <class Body>
void for_each_scattering(const char* label, const ParticleBins* bins, int range_index, const MaterialRange& range,
                         const Body& body) {
  if (!bins) {
    Kokkos::parallel_for(
        label, Kokkos::RangePolicy<ExecSpace>(range.begin, range.end),
        KOKKOS_LAMBDA(const int p) { body(std::true_type{}, p); });
    return;
  }
  auto offsets = bins->offsets, order = bins->order;
  for (int colour = 0; colour < 8; ++colour) {
    const BlockColour blocks(*bins, range_index, colour);
    Kokkos::parallel_for(
        label, ColourPolicy(0, blocks.count()), KOKKOS_LAMBDA(const int w) {
          const int key = blocks.key(w);
          for (int q = offsets(key); q < offsets(key + 1); ++q)
            body(std::false_type{}, order(q));
        });
  }
}

// for_each_scattering over every material range, for bodies that need no material model.
template <class Body>
void for_all_scattering(const char* label, const ParticleBins* bins, const std::vector<MaterialRange>& materials,
                        const Body& body) {
  for (std::size_t m = 0; m < materials.size(); ++m)
    for_each_scattering(label, bins, static_cast<int>(m), materials[m], body);
}

// for_each_scattering with a minimum and a sum reduced over the particles:
// body(atomic, p, min, sum).
template <class Body>
void reduce_each_scattering(const char* label, const ParticleBins* bins, int range_index,
                            const MaterialRange& range, const Body& body, double& min_value, double& sum) {
  auto add = [&](double m, double s) {
    min_value = m < min_value ? m : min_value;
    sum += s;
  };
  if (!bins) {
    double m = min_value, s = 0;
    Kokkos::parallel_reduce(
        label, Kokkos::RangePolicy<ExecSpace>(range.begin, range.end),
        KOKKOS_LAMBDA(const int p, double& lm, double& ls) { body(std::true_type{}, p, lm, ls); },
        Kokkos::Min<double>(m), s);
    add(m, s);
    return;
  }
  // Each block reduces its particles on its own, then a static-schedule pass sums
  // the blocks: the sum's rounding is then the same on every run at a thread count
  // (a reduction over the dynamic schedule would depend on which thread took which
  // block, and so would a line search deciding by it).
  auto offsets = bins->offsets, order = bins->order;
  for (int colour = 0; colour < 8; ++colour) {
    const BlockColour blocks(*bins, range_index, colour);
    if (blocks.count() == 0) continue;
    DeviceView<double* [2]> partial(Kokkos::view_alloc(Kokkos::WithoutInitializing, "ipg::block_partials"),
                                    blocks.count());
    Kokkos::parallel_for(
        label, ColourPolicy(0, blocks.count()), KOKKOS_LAMBDA(const int w) {
          const int key = blocks.key(w);
          double lm = Kokkos::reduction_identity<double>::min(), ls = 0;
          for (int q = offsets(key); q < offsets(key + 1); ++q)
            body(std::false_type{}, order(q), lm, ls);
          partial(w, 0) = lm;
          partial(w, 1) = ls;
        });
    double m = min_value, s = 0;
    Kokkos::parallel_reduce(
        label, Kokkos::RangePolicy<ExecSpace>(0, blocks.count()),
        KOKKOS_LAMBDA(const int w, double& lm, double& ls) {
          lm = partial(w, 0) < lm ? partial(w, 0) : lm;
          ls += partial(w, 1);
        },
        Kokkos::Min<double>(m), s);
    add(m, s);
  }
}

// Zeroes the grid fields P2G accumulates into (their first fields.nodes entries).
void clear_grid(GridFields& fields, const P2GOptions& options);

// Scatters mass, momentum (APIC), and per options stress and external forces,
// accelerations and prescribed-particle masses. Leaves momentum (not velocity).
// With `bins` (built at the particles' current positions) the scatter is coloured and
// atomic-free, else atomic in particle order.
void p2g_apic(const Grid& grid, ShapeFunction shape, const Particles& particles,
              const std::vector<MaterialRange>& materials, GridFields& fields, const P2GOptions& options,
              const ParticleBins* bins = nullptr);

// Grid boundary conditions in a kernel-friendly form (only those active now).
struct GridBoundary {
  int kind = 0; // BoundaryKind as int
  double point[3] = {0, 0, 0}, size[3] = {0, 0, 0}, normal[3] = {0, 0, 1};
  double velocity[3] = {0, 0, 0};
  int surface = 0; // SurfaceType as int
  double friction = 0;
  int layer_cells = 3;
};
using GridBoundaryList = DeviceView<GridBoundary*>;

// Explicit grid update: v = (p + dt f) / m + dt g, damping, prescribed-particle
// nodes, boundary conditions. Overwrites `momentum` with velocity.
void grid_update_explicit(const Grid& grid, GridFields& fields, double dt, const Vec3& gravity, double damping,
                          bool prescribed, const GridBoundaryList& boundaries, int boundary_count);

// Applies the boundary conditions to a grid velocity field in place (shared by both
// integrators' G2P paths).
void apply_grid_boundaries(const Grid& grid, const DeviceView<double*>& mass,
                           const DeviceView<double* [3]>& velocity, const GridBoundaryList& boundaries,
                           int boundary_count);

struct G2POptions {
  // Particle position advances by position_scale * sum w field_x; F by
  // (I + deformation_scale * sum field_F grad w^T) F.
  double position_scale = 1.0;
  double deformation_scale = 1.0;
  bool apic = true;
  bool store_acceleration = false; // a_p = sum w a_I (implicit)
  bool update_F = true;
  bool acceleration_only = false; // gather a_p only (consistent initial acceleration)
};

// Gathers grid velocity (and optional acceleration) to particles, updates C, F, x.
// `position_field` and `deformation_field` may alias `velocity` (explicit: dt v).
void g2p_apic(const Grid& grid, ShapeFunction shape, Particles& particles, const DeviceView<double* [3]>& velocity,
              const DeviceView<double* [3]>& position_field, const DeviceView<double* [3]>& deformation_field,
              const DeviceView<double* [3]>& acceleration, const G2POptions& options);

// Grid acceleration f / m + g from P2G's mass and force (into fields.acceleration).
void grid_acceleration(const Grid& grid, GridFields& fields, const Vec3& gravity);

// Clamps particles back into [h, lim - h]^3 (where the stencil fits); returns the
// clamped mass (the paper's BMF numerator). Non-finite positions count as clamped.
double clamp_particles_to_grid(const Grid& grid, Particles& particles);

// Diagnostics.
struct MomentumTotals {
  double mass = 0;
  Vec3 linear{{0, 0, 0}};
  Vec3 angular{{0, 0, 0}};
};
// Grid totals from momentum (is_velocity = false) or velocity (true) fields.
MomentumTotals grid_momentum(const Grid& grid, const GridFields& fields, bool is_velocity);
// Particle totals; APIC's angular momentum includes m_p eps : (C_p D_p)^T.
MomentumTotals particle_momentum(const Particles& particles, ShapeFunction shape, double h);
double max_particle_speed(const Particles& particles);

} // namespace ipg

namespace ipg {
// The plastic return map of every plastic material's particles: F becomes F_E and
// the plastic state advances (after the explicit G2P, or when an implicit step is
// committed). Elastic materials are skipped.
void apply_return_map(Particles& particles, const std::vector<MaterialRange>& materials, double dt);
bool has_plastic_material(const std::vector<MaterialRange>& materials);

// Total elastic energy sum V0 Psi(F) and kinetic energy (translational plus APIC's
// affine part 1/2 m tr(C D C^T)).
double elastic_energy(const Particles& particles, const std::vector<MaterialRange>& materials);
double kinetic_energy(const Particles& particles, ShapeFunction shape, double h);
} // namespace ipg

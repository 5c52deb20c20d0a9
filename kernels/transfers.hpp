#pragma once
// Particle <-> grid transfers (APIC) and the explicit grid update. The public
// functions take the shape function and materials at run time and dispatch to one
// kernel instantiation per (shape, material model) outside the particle loop.
#include "core/grid.hpp"
#include "core/math3.hpp"
#include "core/particles.hpp"
#include "core/scene.hpp"
#include "kernels/bspline.hpp"
#include <type_traits>
#include <vector>

namespace ipg {

struct P2GOptions {
  bool stress_force = true;    // explicit: f_I -= V0 tau grad w
  bool external_force = false; // particles carry forces (impulses)
  bool acceleration = false;   // implicit: m_I a_I = sum w m_p a_p
  bool prescribed = false;     // enforce_particle_translation is active
  bool apic = true;            // false: PIC (C ignored)
  // > 0: the forces are added to the momentum times this (the explicit step's dt,
  // which needs only p + dt f) instead of into the force field.
  double force_in_momentum = 0;
  KOKKOS_INLINE_FUNCTION bool forces() const { return stress_force || external_force; }
  // Whether P2G writes the force field.
  KOKKOS_INLINE_FUNCTION bool separate_force() const { return forces() && !(force_in_momentum > 0); }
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
  DeviceView<int*> rank_slot; // and back
  // Particles of key (range * active_blocks + rank) are order[offsets(key), offsets(key + 1)).
  DeviceView<int*> offsets, order;
  DeviceView<int*> key;             // scratch: each particle's key
  DeviceView<int**> chunk_position; // scratch: (thread chunk, key) slice cursors
  // Places q where order(q + 1) != order(q) + 1: 0 when the particles are stored in
  // bin order, growing as they move across blocks (each break is a jump in memory).
  int order_breaks = 0;
};

// Bins the particles at their current positions into the blocks of a grid fitted to
// them. Within a bin the particles are in the order of `visit` (a permutation of the
// stored particles; empty: as stored): in ascending id, every sum over a bin comes out
// the same whatever order the particles are stored in.
void bin_particles(const Grid& grid, const Particles& particles, const std::vector<MaterialRange>& materials,
                   ParticleBins& bins, const DeviceView<int*>& visit = {});
// The stored particles in ascending id (ids below total; on one rank all of [0, total)).
// `at_id` is scratch of `total` entries (unused when the particles are all of them).
void particles_by_id(const Particles& particles, long long total, DeviceView<int*>& at_id,
                     DeviceView<int*>& by_id);

// The nodes within reach of the particles of one grid block: a stencil reaches one node
// back and two ahead of its particle's cell (either B-spline), so (kBlock + 3)^3 nodes
// from node kBlock b - 1 on along each axis. The block's particles scatter into (or
// gather from) a copy of them in a small array, with plain index arithmetic on
// cache-resident memory, and the copy meets the grid once per block.
struct BlockTile {
  static constexpr int side = Grid::kBlock + 3, nodes = side * side * side;
  int origin[3]; // grid node of tile node 0
  KOKKOS_INLINE_FUNCTION BlockTile(const Grid& grid, int slot) {
    const int b = grid.slot_block(slot), nb = grid.blocks_per_axis;
    origin[0] = b / (nb * nb) * Grid::kBlock - 1;
    origin[1] = b / nb % nb * Grid::kBlock - 1;
    origin[2] = b % nb * Grid::kBlock - 1;
  }
  // As Grid::stencil_lines, in tile indices.
  template <int S> KOKKOS_FORCEINLINE_FUNCTION void stencil_lines(const int base[3], int line[S][S]) const {
    const int first = ((base[0] - origin[0]) * side + base[1] - origin[1]) * side + base[2] - origin[2];
    for (int i = 0; i < S; ++i)
      for (int j = 0; j < S; ++j)
        line[i][j] = first + (i * side + j) * side;
  }
  // data[t * stride + offset + d] = field(node, d) (one component for a scalar field)
  // at the tile nodes t that are grid nodes.
  template <class View>
  KOKKOS_INLINE_FUNCTION void load(const Grid& grid, const View& field, double* data, int stride,
                                   int offset) const {
    for_each_run(grid, [&](int first, int node, int count) {
      for (int n = 0; n < count; ++n)
        for (int d = 0; d < components<View>(); ++d)
          data[(first + n) * stride + offset + d] = entry(field, node + n, d);
    });
  }
  // field(node, d) += data[t * stride + offset + d] at the same nodes.
  template <class View>
  KOKKOS_INLINE_FUNCTION void add_into(const Grid& grid, const double* data, int stride, int offset,
                                       const View& field) const {
    for_each_run(grid, [&](int first, int node, int count) {
      for (int n = 0; n < count; ++n)
        for (int d = 0; d < components<View>(); ++d)
          entry(field, node + n, d) += data[(first + n) * stride + offset + d];
    });
  }
  template <class View> static constexpr int components() { return View::rank == 1 ? 1 : 3; }
  template <class View> KOKKOS_FORCEINLINE_FUNCTION static auto& entry(const View& field, int node, int d) {
    if constexpr (View::rank == 1)
      return field(node);
    else
      return field(node, d);
  }
  // Calls f(tile_node, grid_node, count) for each run of count tile nodes along z that
  // lie in one active block (consecutive ids in both numberings). Nodes outside them
  // are in no stencil.
  template <class F> KOKKOS_INLINE_FUNCTION void for_each_run(const Grid& grid, const F& f) const {
    for (int a = 0; a < side; ++a)
      for (int b = 0; b < side; ++b) {
        const int i = origin[0] + a, j = origin[1] + b;
        if (i < 0 || j < 0 || i > grid.n || j > grid.n) continue;
        const int last = origin[2] + side - 1 < grid.n ? origin[2] + side - 1 : grid.n;
        for (int k = origin[2] < 0 ? 0 : origin[2]; k <= last;) {
          const int block_end = (k / Grid::kBlock + 1) * Grid::kBlock - 1,
                    end = block_end < last ? block_end : last;
          if (grid.block_slot(grid.block_id(i / Grid::kBlock, j / Grid::kBlock, k / Grid::kBlock)) >= 0)
            f((a * side + b) * side + k - origin[2], grid.node_index(i, j, k), end - k + 1);
          k = end + 1;
        }
      }
  }
};

// Calls body(tile, q_begin, q_end, w) per non-empty block w of `bins`' keys [first_key,
// first_key + count) (one material's), blocks in parallel; q indexes bins.order.
template <class Body>
void for_each_tile(const char* label, const Grid& grid, const ParticleBins& bins, int first_key, int count,
                   const Body& body) {
  auto offsets = bins.offsets, rank_slot = bins.rank_slot;
  const int blocks = bins.active_blocks;
  Kokkos::parallel_for(
      label, Kokkos::RangePolicy<ExecSpace, Kokkos::Schedule<Kokkos::Dynamic>>(0, count),
      KOKKOS_LAMBDA(const int w) {
        const int key = first_key + w;
        if (offsets(key) == offsets(key + 1)) return;
        body(BlockTile(grid, rank_slot(key % blocks)), offsets(key), offsets(key + 1), w);
      });
}

// Adds v into a node field entry (or a ScatterView's proxy for it), atomically when
// other threads may write it.
template <bool Atomic, class Target> KOKKOS_INLINE_FUNCTION void scatter_add(Target&& target, double v) {
  if constexpr (Atomic)
    Kokkos::atomic_add(&target, v);
  else
    target += v;
}

// A tile's 3-vector node field, as a (node, component) accessor.
struct TileVectors {
  double* data;
  KOKKOS_FORCEINLINE_FUNCTION double& operator()(int n, int d) const { return data[3 * n + d]; }
};

// sum over the stencil nodes n of u_n grad w_n^T, factored along the axes: each z-line
// first sums u weighted by wz and dwz (two multiply-adds per node and component), then
// takes its x and y factors. line: the stencil's z-line starts (Grid or BlockTile
// stencil_lines).
template <class Shape, class Field>
KOKKOS_FORCEINLINE_FUNCTION Mat3 stencil_gradient(const Stencil<Shape>& st,
                                                  const int (&line)[Shape::support][Shape::support],
                                                  const Field& u) {
  constexpr int S = Shape::support;
  Mat3 g = zero_mat3();
  for (int i = 0; i < S; ++i)
    for (int j = 0; j < S; ++j) {
      double along_w[3] = {0, 0, 0}, along_dw[3] = {0, 0, 0};
      for (int k = 0; k < S; ++k)
        for (int d = 0; d < 3; ++d) {
          const double value = u(line[i][j] + k, d);
          along_w[d] += st.w[2][k] * value;
          along_dw[d] += st.dw[2][k] * value;
        }
      const double gx = st.dw[0][i] * st.w[1][j], gy = st.w[0][i] * st.dw[1][j], wxy = st.w[0][i] * st.w[1][j];
      for (int d = 0; d < 3; ++d) {
        g(d, 0) += gx * along_w[d];
        g(d, 1) += gy * along_w[d];
        g(d, 2) += wxy * along_dw[d];
      }
    }
  return g;
}

// field_n += M grad w_n over the stencil nodes: M grad w = wz (dwx wy M_0 + wx dwy M_1) +
// dwz wx wy M_2 (M_c: column c), the bracket once per z-line.
template <bool Atomic, class Shape, class Field>
KOKKOS_FORCEINLINE_FUNCTION void scatter_stencil_divergence(const Stencil<Shape>& st,
                                                            const int (&line)[Shape::support][Shape::support],
                                                            const Mat3& m, const Field& field) {
  constexpr int S = Shape::support;
  for (int i = 0; i < S; ++i)
    for (int j = 0; j < S; ++j) {
      const double gx = st.dw[0][i] * st.w[1][j], gy = st.w[0][i] * st.dw[1][j], wxy = st.w[0][i] * st.w[1][j];
      double in_plane[3], along[3];
      for (int d = 0; d < 3; ++d) {
        in_plane[d] = gx * m(d, 0) + gy * m(d, 1);
        along[d] = wxy * m(d, 2);
      }
      for (int k = 0; k < S; ++k)
        for (int d = 0; d < 3; ++d)
          scatter_add<Atomic>(field(line[i][j] + k, d), st.w[2][k] * in_plane[d] + st.dw[2][k] * along[d]);
    }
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
// nodes, boundary conditions. `momentum` holds p + dt f (P2G with force_in_momentum =
// dt) and is overwritten with the velocity.
void grid_update_explicit(const Grid& grid, GridFields& fields, double dt, const Vec3& gravity, double damping,
                          bool prescribed, const GridBoundaryList& boundaries, int boundary_count);

// Applies the boundary conditions to a grid velocity field in place (shared by both
// integrators' G2P paths).
void apply_grid_boundaries(const Grid& grid, const DeviceView<double*>& mass,
                           const DeviceView<double* [3]>& velocity, const GridBoundaryList& boundaries,
                           int boundary_count);

struct G2POptions {
  // Particle position advances by position_scale * sum w motion_I; F by
  // (I + deformation_scale * sum motion_I grad w^T) F.
  double position_scale = 1.0;
  double deformation_scale = 1.0;
  bool apic = true;
  bool store_acceleration = false; // a_p = sum w a_I (implicit)
  bool update_F = true;
  bool acceleration_only = false; // gather a_p only (consistent initial acceleration)
};

// Where G2P writes x, v, C and F: arrays other than the particles' own (G2P reads x and
// F from the particles) keep the state at t without a copy of it.
struct ParticleKinematics {
  DeviceView<double*[3]> x, v;
  DeviceView<double*[3][3]> C, F;
  explicit ParticleKinematics(const Particles& p) : x(p.x), v(p.v), C(p.C), F(p.F) {}
  ParticleKinematics() = default;
};

// Gathers grid velocity (and optional acceleration) to particles, updates C, F, x from
// `motion`, which may alias `velocity` (explicit: dt v; implicit: du or dt v). With
// `bins` (built at the particles' current positions) block by block through tiles.
// Writes into `into` (sized like the particles) when given, else in place.
void g2p_apic(const Grid& grid, ShapeFunction shape, Particles& particles, const DeviceView<double* [3]>& velocity,
              const DeviceView<double* [3]>& motion, const DeviceView<double* [3]>& acceleration,
              const G2POptions& options, const ParticleBins* bins = nullptr,
              const ParticleKinematics* into = nullptr);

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
// committed), and F_E's stress is stored for the next P2G. Elastic materials are skipped.
void apply_return_map(Particles& particles, const std::vector<MaterialRange>& materials, double dt);
// The stored stress of plastic particles recomputed from F (for an F set otherwise).
void refresh_plastic_stress(Particles& particles, const std::vector<MaterialRange>& materials);
bool has_plastic_material(const std::vector<MaterialRange>& materials);

// Total elastic energy sum V0 Psi(F) and kinetic energy (translational plus APIC's
// affine part 1/2 m tr(C D C^T)).
double elastic_energy(const Particles& particles, const std::vector<MaterialRange>& materials);
double kinetic_energy(const Particles& particles, ShapeFunction shape, double h);
} // namespace ipg

#include "kernels/transfers.hpp"
#include "kernels/boundary_rules.hpp"
#include "kernels/bspline.hpp"
#include "kernels/material_point.hpp"
#include "kernels/view_access.hpp"
#include <Kokkos_ScatterView.hpp>
#include <stdexcept>

namespace ipg {
namespace {

// The material point of grids without stress.
struct NoStress {};

// A node field of one particle's stencil in tensor-product form: node (i, j, k) holds
// X[i] wy_j wz_k + wx_i Y[j] wz_k + wx_i wy_j Z[k] (wx, wy, wz: the B-spline weights).
template <int S> struct AxisTerms {
  Vec3 x[S], y[S], z[S];
  // X[i] = wx_i u + scale[0][i] M_0, Y[j] = scale[1][j] M_1, Z[k] = scale[2][k] M_2 (M_c:
  // column c of m).
  KOKKOS_FORCEINLINE_FUNCTION void set(const double (&wx)[S], const Vec3& u, const double (&scale)[3][S],
                                       const Mat3& m) {
    for (int a = 0; a < S; ++a)
      for (int d = 0; d < 3; ++d) {
        x[a][d] = wx[a] * u[d] + scale[0][a] * m(d, 0);
        y[a][d] = scale[1][a] * m(d, 1);
        z[a][d] = scale[2][a] * m(d, 2);
      }
  }
  KOKKOS_FORCEINLINE_FUNCTION void add(const AxisTerms& o, double s) {
    for (int a = 0; a < S; ++a)
      for (int d = 0; d < 3; ++d) {
        x[a][d] += s * o.x[a][d];
        y[a][d] += s * o.y[a][d];
        z[a][d] += s * o.z[a][d];
      }
  }
  // X[i] wy_j + wx_i Y[j]: the part of z-line (i, j) that scales with wz_k.
  KOKKOS_FORCEINLINE_FUNCTION Vec3 line(int i, int j, double wx, double wy) const {
    return vec3(wy * x[i][0] + wx * y[j][0], wy * x[i][1] + wx * y[j][1], wy * x[i][2] + wx * y[j][2]);
  }
};

// One particle's P2G contributions (mass, APIC momentum, forces, ...); Point: the
// material's kernels/material_point.hpp object, or NoStress.
template <class Shape, class Point> struct P2GParticle {
  static constexpr int S = Shape::support;
  Grid grid;
  P2GOptions options;
  Point point;
  DeviceView<double*[3]> x, v, a, pv, fext;
  DeviceView<double*[3][3]> c_apic, f_def;
  DeviceView<double*> mass, volume0;
  DeviceView<int*> prescribed;
  DeviceView<double*> gm, gpm;
  DeviceView<double*[3]> gp, gf, ga, gpp;

  P2GParticle(const Grid& g, const Particles& particles, const GridFields& fields, const P2GOptions& o,
              const Point& material)
      : grid(g), options(o), point(material), x(particles.x), v(particles.v), a(particles.a),
        pv(particles.prescribed_velocity), fext(particles.external_force), c_apic(particles.C), f_def(particles.F),
        mass(particles.mass), volume0(particles.volume0), prescribed(particles.prescribed), gm(fields.mass),
        gpm(fields.prescribed_mass), gp(fields.momentum), gf(fields.force), ga(fields.acceleration),
        gpp(fields.prescribed_momentum) {}

  template <bool Atomic> KOKKOS_INLINE_FUNCTION void scatter(const int p) const {
    scatter<Atomic>(p, *this, grid);
  }

  // Scatters into t.gm, t.gp, ... (this particle's own fields, ScatterView accessors or a
  // tile's) at the node ids lines.stencil_lines gives (the grid's or a tile's).
  // Every vector field is factored along the axes (AxisTerms): node (i, j, k) of the
  // stencil receives X[i] wy_j wz_k + wx_i Y[j] wz_k + wx_i wy_j Z[k], two multiply-adds
  // per component and node instead of the affine velocity and the stress times the
  // weight gradient.
  template <bool Atomic, class Targets, class Lines>
  KOKKOS_INLINE_FUNCTION void scatter(const int p, const Targets& t, const Lines& lines) const {
    const Vec3 xp = row3(x, p);
    const Stencil<Shape> st(xp, grid.inv_h);
    const double mp = mass(p);
    const Vec3 mv = mp * row3(v, p);
    Mat3 cp = options.apic ? mat3_at(c_apic, p) : zero_mat3();
    if (options.rpic_damping > 0 && options.apic)
      cp = (1.0 - options.rpic_damping) * cp + (0.5 * options.rpic_damping) * (cp - transpose(cp));
    const Mat3 mc = mp * cp;
    // The stencil's weights times the node offsets x_i - x_p, per axis.
    double wdx[3][S];
    for (int d = 0; d < 3; ++d)
      for (int a = 0; a < S; ++a)
        wdx[d][a] = st.w[d][a] * ((st.base[d] + a) * grid.h - xp[d]);
    // Momentum m_p (v_p + C_p (x_i - x_p)): X[i] = wx_i m v + wdx_i (m C)_0, Y[j] = wdy_j
    // (m C)_1, Z[k] = wdz_k (m C)_2 (subscript: column).
    AxisTerms<S> momentum;
    momentum.set(st.w[0], mv, wdx, mc);
    // Force -V0 tau grad w + w f_ext: X[i] = dwx_i s_0 + wx_i f_ext, Y[j] = dwy_j s_1, Z[k]
    // = dwz_k s_2 (s = -V0 tau); added to the momentum times force_in_momentum, or apart.
    const bool separate_force = options.separate_force();
    AxisTerms<S> force, scattered = momentum;
    if (options.forces()) {
      Mat3 stress_term = zero_mat3(); // -V0 tau
      if constexpr (!std::is_same<Point, NoStress>::value) {
        if (options.stress_force) stress_term = (-volume0(p)) * point.kirchhoff(p, mat3_at(f_def, p));
      }
      const Vec3 fe = options.external_force ? row3(fext, p) : zero_vec3();
      force.set(st.w[0], fe, st.dw, stress_term);
      if (!separate_force) scattered.add(force, options.force_in_momentum);
    }
    const Vec3 ma = options.acceleration ? mp * row3(a, p) : zero_vec3();
    const bool is_prescribed = options.prescribed && prescribed(p) != 0;
    // Prescribed momentum m_p (v_prescribed + C_p (x_i - x_p)): the momentum's Y and Z.
    Vec3 prescribed_x[S];
    if (is_prescribed) {
      const Vec3 mpv = mp * row3(pv, p);
      for (int a = 0; a < S; ++a)
        for (int d = 0; d < 3; ++d)
          prescribed_x[a][d] = st.w[0][a] * mpv[d] + wdx[0][a] * mc(d, 0);
    }
    int line[S][S];
    lines.template stencil_lines<S>(st.base, line);
    for (int i = 0; i < S; ++i)
      for (int j = 0; j < S; ++j) {
        const double wx = st.w[0][i], wy = st.w[1][j], wxy = wx * wy, mxy = mp * wxy;
        const Vec3 momentum_line = scattered.line(i, j, wx, wy);
        const Vec3 force_line = separate_force ? force.line(i, j, wx, wy) : zero_vec3();
        Vec3 prescribed_line = zero_vec3();
        if (is_prescribed)
          for (int d = 0; d < 3; ++d)
            prescribed_line[d] = wy * prescribed_x[i][d] + wx * momentum.y[j][d];
        for (int k = 0; k < S; ++k) {
          const int node = line[i][j] + k;
          const double wz = st.w[2][k];
          scatter_add<Atomic>(t.gm(node), mxy * wz);
          for (int d = 0; d < 3; ++d)
            scatter_add<Atomic>(t.gp(node, d), wz * momentum_line[d] + wxy * scattered.z[k][d]);
          if (separate_force)
            for (int d = 0; d < 3; ++d)
              scatter_add<Atomic>(t.gf(node, d), wz * force_line[d] + wxy * force.z[k][d]);
          if (options.acceleration)
            for (int d = 0; d < 3; ++d)
              scatter_add<Atomic>(t.ga(node, d), (wxy * wz) * ma[d]);
          if (is_prescribed) {
            scatter_add<Atomic>(t.gpm(node), mxy * wz);
            for (int d = 0; d < 3; ++d)
              scatter_add<Atomic>(t.gpp(node, d), wz * prescribed_line[d] + wxy * momentum.z[k][d]);
          }
        }
      }
  }
};

template <class M, class V> struct P2GTargets {
  M gm, gpm;
  V gp, gf, ga, gpp;
};

// The first `count` entries of a node field, as a View ScatterView accepts.
template <class T> auto leading(const DeviceView<T>& view, int count) {
  return Kokkos::View<T, Kokkos::LayoutRight, MemSpace, Kokkos::MemoryUnmanaged>(view.data(), count);
}

template <class Shape, class Point>
void p2g_scatter_view(const P2GParticle<Shape, Point>& body, const MaterialRange& range, GridFields& fields,
                      const P2GOptions& options) {
  using namespace Kokkos::Experimental;
  const int n = fields.nodes, forces = options.separate_force() ? n : 0;
  const int accelerations = options.acceleration ? n : 0, prescribed = options.prescribed ? n : 0;
  auto mass = leading(fields.mass, n), pmass = leading(fields.prescribed_mass, prescribed);
  auto momentum = leading(fields.momentum, n), force = leading(fields.force, forces);
  auto acceleration = leading(fields.acceleration, accelerations);
  auto pmomentum = leading(fields.prescribed_momentum, prescribed);
  auto s_gm = create_scatter_view(mass), s_gpm = create_scatter_view(pmass);
  auto s_gp = create_scatter_view(momentum), s_gf = create_scatter_view(force);
  auto s_ga = create_scatter_view(acceleration), s_gpp = create_scatter_view(pmomentum);
  Kokkos::parallel_for(
      "ipg::p2g_apic_scatter_view", Kokkos::RangePolicy<ExecSpace>(range.begin, range.end),
      KOKKOS_LAMBDA(const int p) {
        const P2GTargets<decltype(s_gm.access()), decltype(s_gp.access())> t{
            s_gm.access(), s_gpm.access(), s_gp.access(), s_gf.access(), s_ga.access(), s_gpp.access()};
        body.template scatter<false>(p, t, body.grid);
      });
  contribute(mass, s_gm);
  contribute(pmass, s_gpm);
  contribute(momentum, s_gp);
  contribute(force, s_gf);
  contribute(acceleration, s_ga);
  contribute(pmomentum, s_gpp);
}

// A tile's node fields, C per node: mass, momentum and (C = 14) force, acceleration,
// prescribed mass and prescribed momentum.
template <int C> struct TileTargets {
  double* data;
  KOKKOS_INLINE_FUNCTION double& gm(int n) const { return data[n * C]; }
  KOKKOS_INLINE_FUNCTION double& gp(int n, int d) const { return data[n * C + 1 + d]; }
  KOKKOS_INLINE_FUNCTION double& gf(int n, int d) const { return data[n * C + 4 + d]; }
  KOKKOS_INLINE_FUNCTION double& ga(int n, int d) const { return data[n * C + 7 + d]; }
  KOKKOS_INLINE_FUNCTION double& gpm(int n) const { return data[n * C + 10]; }
  KOKKOS_INLINE_FUNCTION double& gpp(int n, int d) const { return data[n * C + 11 + d]; }
};

// P2G block by block: each block's particles scatter into a zeroed tile, which is then
// added to the grid; blocks of one colour share no node, so without atomics.
template <int C, class Shape, class Point>
void p2g_tiles(const P2GParticle<Shape, Point>& body, const ParticleBins& bins, int range_index) {
  const P2GOptions options = body.options;
  const bool force = options.separate_force();
  auto order = bins.order;
  for (int colour = 0; colour < 8; ++colour) {
    const BlockColour blocks(bins, range_index, colour);
    for_each_tile(
        "ipg::p2g_apic", body.grid, bins, blocks.key(0), blocks.count(),
        KOKKOS_LAMBDA(const BlockTile& tile, int q_begin, int q_end, int) {
          double data[BlockTile::nodes * C];
          for (int n = 0; n < BlockTile::nodes * C; ++n)
            data[n] = 0;
          const TileTargets<C> t{data};
          for (int q = q_begin; q < q_end; ++q)
            body.template scatter<false>(order(q), t, tile);
          const Grid& grid = body.grid;
          tile.add_into(grid, data, C, 0, body.gm);
          tile.add_into(grid, data, C, 1, body.gp);
          if (C == 4) return;
          if (force) tile.add_into(grid, data, C, 4, body.gf);
          if (options.acceleration) tile.add_into(grid, data, C, 7, body.ga);
          if (options.prescribed) {
            tile.add_into(grid, data, C, 10, body.gpm);
            tile.add_into(grid, data, C, 11, body.gpp);
          }
        });
  }
}

template <class Shape, class Point>
void p2g_range(const Grid grid, const Particles& particles, int range_index, const MaterialRange& range,
               GridFields& fields, const P2GOptions options, const ParticleBins* bins, const Point& point) {
  const P2GParticle<Shape, Point> body(grid, particles, fields, options, point);
  if (!bins && options.scatter_view) {
    p2g_scatter_view(body, range, fields, options);
    return;
  }
  if (bins) {
    if (options.separate_force() || options.acceleration || options.prescribed)
      p2g_tiles<14>(body, *bins, range_index);
    else
      p2g_tiles<4>(body, *bins, range_index);
    return;
  }
  for_each_scattering(
      "ipg::p2g_apic", bins, range_index, range,
      KOKKOS_LAMBDA(auto atomic, const int p) { body.template scatter<decltype(atomic)::value>(p); });
}

template <class Shape>
void p2g_shape(const Grid& grid, const Particles& particles, const std::vector<MaterialRange>& materials,
               GridFields& fields, const P2GOptions& options, const ParticleBins* bins) {
  for (std::size_t r = 0; r < materials.size(); ++r) {
    const MaterialRange& range = materials[r];
    const int index = static_cast<int>(r);
    if (!options.stress_force) {
      p2g_range<Shape>(grid, particles, index, range, fields, options, bins, NoStress{});
      continue;
    }
    // The stress of a committed F needs no step length.
    with_material_point(particles, range, 0.0, [&](const auto& point) {
      p2g_range<Shape>(grid, particles, index, range, fields, options, bins, point);
    });
  }
}

// The boundary conditions at one node, in order; v is the node's velocity.
KOKKOS_INLINE_FUNCTION void apply_boundaries_at_node(const Grid& grid, int i, int j, int k,
                                                     const GridBoundaryList& boundaries, int count, double v[3]) {
  ConstraintMix mix;
  for (int b = 0; b < count; ++b) {
    const NodeConstraint c = node_constraint(grid, i, j, k, boundaries(b), v);
    mix.add(c);
    constrain_velocity(c, v);
  }
  if (mix.hold())
    for (int d = 0; d < 3; ++d)
      v[d] = 0;
}

} // namespace

void clear_grid(GridFields& fields, const P2GOptions& options) {
  const auto used = std::make_pair(0, fields.nodes);
  auto clear = [&](const auto& view) { Kokkos::deep_copy(Kokkos::subview(view, used, Kokkos::ALL), 0.0); };
  Kokkos::deep_copy(Kokkos::subview(fields.mass, used), 0.0);
  clear(fields.momentum);
  if (options.separate_force()) clear(fields.force);
  if (options.acceleration) clear(fields.acceleration);
  if (options.prescribed) {
    Kokkos::deep_copy(Kokkos::subview(fields.prescribed_mass, used), 0.0);
    clear(fields.prescribed_momentum);
  }
}

void p2g_apic(const Grid& grid, ShapeFunction shape, const Particles& particles,
              const std::vector<MaterialRange>& materials, GridFields& fields, const P2GOptions& options,
              const ParticleBins* bins) {
  if (shape == ShapeFunction::CubicBSpline)
    p2g_shape<CubicBSpline>(grid, particles, materials, fields, options, bins);
  else
    p2g_shape<QuadraticBSpline>(grid, particles, materials, fields, options, bins);
}

namespace {
template <class Shape> void mark_stencil_blocks(const Grid& grid, const Particles& particles) {
  auto x = particles.x;
  auto table = grid.block_slot;
  const double inv_h = grid.inv_h;
  const int last = grid.blocks_per_axis - 1;
  Kokkos::parallel_for(
      "ipg::mark_stencil_blocks", Kokkos::RangePolicy<ExecSpace>(0, particles.count), KOKKOS_LAMBDA(const int p) {
        int lo[3], hi[3];
        for (int d = 0; d < 3; ++d) {
          const int base = Shape::base_node(x(p, d) * inv_h);
          lo[d] = base < 0 ? 0 : base / Grid::kBlock;
          hi[d] = (base + Shape::support - 1) / Grid::kBlock;
          hi[d] = hi[d] > last ? last : hi[d];
          lo[d] = lo[d] > hi[d] ? hi[d] : lo[d];
        }
        for (int bi = lo[0]; bi <= hi[0]; ++bi)
          for (int bj = lo[1]; bj <= hi[1]; ++bj)
            for (int bk = lo[2]; bk <= hi[2]; ++bk) {
              int& entry = table(grid.block_id(bi, bj, bk));
              if (entry != Grid::kMarked) Kokkos::atomic_exchange(&entry, static_cast<int>(Grid::kMarked));
            }
      });
}
} // namespace

bool fit_grid_to_particles(Grid& grid, ShapeFunction shape, const Particles& particles) {
  grid.begin_marking();
  if (shape == ShapeFunction::CubicBSpline)
    mark_stencil_blocks<CubicBSpline>(grid, particles);
  else
    mark_stencil_blocks<QuadraticBSpline>(grid, particles);
  return grid.end_marking();
}

namespace {
// Ranks the grid's active blocks colour by colour (ascending slot within a colour).
void rank_blocks_by_colour(const Grid& grid, ParticleBins& bins) {
  const int count = grid.active_blocks, nb = grid.blocks_per_axis;
  auto blocks = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(),
                                                    Kokkos::subview(grid.slot_block, std::make_pair(0, count)));
  if (static_cast<int>(bins.slot_rank.extent(0)) < count) {
    bins.slot_rank = DeviceView<int*>("bins.slot_rank", grid.slot_block.extent(0));
    bins.rank_slot = DeviceView<int*>("bins.rank_slot", grid.slot_block.extent(0));
  }
  auto rank = Kokkos::create_mirror_view(bins.slot_rank);
  auto slot_of = Kokkos::create_mirror_view(bins.rank_slot);
  auto colour_of = [&](int s) {
    const int b = blocks(s);
    return ((b / (nb * nb)) & 1) | (((b / nb) % nb & 1) << 1) | ((b % nb & 1) << 2);
  };
  int next = 0;
  for (int colour = 0; colour < 8; ++colour) {
    bins.colour_begin[colour] = next;
    for (int s = 0; s < count; ++s)
      if (colour_of(s) == colour) {
        slot_of(next) = s;
        rank(s) = next++;
      }
  }
  bins.colour_begin[8] = next;
  Kokkos::deep_copy(bins.slot_rank, rank);
  Kokkos::deep_copy(bins.rank_slot, slot_of);
  bins.active_blocks = count;
  bins.layout_version = grid.layout_version;
}
} // namespace

void particles_by_id(const Particles& particles, long long total, DeviceView<int*>& at_id,
                     DeviceView<int*>& by_id) {
  const int n = particles.count;
  if (static_cast<int>(by_id.extent(0)) != n)
    by_id = DeviceView<int*>(Kokkos::view_alloc(Kokkos::WithoutInitializing, "ipg::particles_by_id"), n);
  auto id = particles.id;
  auto out = by_id;
  if (total == n) { // the ids are a permutation of [0, n)
    Kokkos::parallel_for(
        "ipg::particles_by_id", Kokkos::RangePolicy<ExecSpace>(0, n),
        KOKKOS_LAMBDA(const int p) { out(id(p)) = p; });
    return;
  }
  if (static_cast<long long>(at_id.extent(0)) != total)
    at_id = DeviceView<int*>(Kokkos::view_alloc(Kokkos::WithoutInitializing, "ipg::particle_at_id"), total);
  auto at = at_id;
  Kokkos::deep_copy(at, -1);
  Kokkos::parallel_for(
      "ipg::particle_at_id", Kokkos::RangePolicy<ExecSpace>(0, n), KOKKOS_LAMBDA(const int p) { at(id(p)) = p; });
  Kokkos::parallel_scan(
      "ipg::particles_by_id", Kokkos::RangePolicy<ExecSpace, Kokkos::IndexType<long long>>(0, total),
      KOKKOS_LAMBDA(const long long i, int& running, const bool final) {
        if (at(i) < 0) return;
        if (final) out(running) = at(i);
        ++running;
      });
}

void bin_particles(const Grid& grid, const Particles& particles, const std::vector<MaterialRange>& materials,
                   ParticleBins& bins, const DeviceView<int*>& visit) {
  if (bins.layout_version != grid.layout_version) rank_blocks_by_colour(grid, bins);
  const int blocks = grid.active_blocks, keys = blocks * static_cast<int>(materials.size());
  const int chunks = ExecSpace().concurrency(), n = particles.count;
  if (static_cast<int>(bins.offsets.extent(0)) != keys + 1)
    bins.offsets = DeviceView<int*>("bins.offsets", keys + 1);
  if (static_cast<int>(bins.order.extent(0)) != n) {
    bins.order = DeviceView<int*>("bins.order", n);
    bins.key = DeviceView<int*>("bins.key", n);
  }
  if (static_cast<int>(bins.chunk_position.extent(0)) != chunks ||
      static_cast<int>(bins.chunk_position.extent(1)) != keys)
    bins.chunk_position = DeviceView<int**>("bins.chunk_position", chunks, keys);
  auto key = bins.key, order = bins.order, offsets = bins.offsets;
  auto position = bins.chunk_position;
  auto x = particles.x;
  auto table = grid.block_slot, rank = bins.slot_rank;
  for (std::size_t r = 0; r < materials.size(); ++r) {
    const int first = static_cast<int>(r) * blocks, last_cell = grid.n - 1;
    const double inv_h = grid.inv_h;
    Kokkos::parallel_for(
        "ipg::bin_keys", Kokkos::RangePolicy<ExecSpace>(materials[r].begin, materials[r].end),
        KOKKOS_LAMBDA(const int p) {
          int b[3];
          for (int d = 0; d < 3; ++d) {
            const int cell = static_cast<int>(kmath::floor(x(p, d) * inv_h));
            b[d] = (cell < 0 ? 0 : cell > last_cell ? last_cell : cell) / Grid::kBlock;
          }
          // Node `cell` is in the particle's stencil, so its block is active.
          key(p) = first + rank(table(grid.block_id(b[0], b[1], b[2])));
        });
  }
  // A stable counting sort: each chunk of consecutive particles (in visiting order)
  // counts its keys, every (key, chunk) gets its slice, each chunk fills its slices in
  // visiting order.
  auto chunk_begin = KOKKOS_LAMBDA(const int c) {
    return static_cast<int>((static_cast<long long>(n) * c) / chunks);
  };
  if (visit.extent(0) != 0 && static_cast<int>(visit.extent(0)) != n)
    throw std::logic_error("bin_particles: the visiting order is not of these particles");
  const bool as_stored = visit.extent(0) == 0;
  auto visited = KOKKOS_LAMBDA(const int i) {
    return as_stored ? i : visit(i);
  };
  Kokkos::deep_copy(position, 0);
  Kokkos::parallel_for(
      "ipg::bin_count", Kokkos::RangePolicy<ExecSpace>(0, chunks), KOKKOS_LAMBDA(const int c) {
        for (int i = chunk_begin(c); i < chunk_begin(c + 1); ++i)
          position(c, key(visited(i))) += 1;
      });
  Kokkos::parallel_scan(
      "ipg::bin_offsets", Kokkos::RangePolicy<ExecSpace>(0, keys),
      KOKKOS_LAMBDA(const int k, int& running, const bool final) {
        int sum = 0;
        for (int c = 0; c < chunks; ++c) {
          const int count = position(c, k);
          if (final) position(c, k) = running + sum;
          sum += count;
        }
        if (final) offsets(k) = running;
        running += sum;
        if (final && k == keys - 1) offsets(keys) = running;
      });
  Kokkos::parallel_for(
      "ipg::bin_fill", Kokkos::RangePolicy<ExecSpace>(0, chunks), KOKKOS_LAMBDA(const int c) {
        for (int i = chunk_begin(c); i < chunk_begin(c + 1); ++i) {
          const int p = visited(i);
          order(position(c, key(p))++) = p;
        }
      });
  int breaks = 0;
  Kokkos::parallel_reduce(
      "ipg::bin_order_breaks", Kokkos::RangePolicy<ExecSpace>(0, n > 0 ? n - 1 : 0),
      KOKKOS_LAMBDA(const int q, int& sum) { sum += order(q + 1) != order(q) + 1; }, breaks);
  bins.order_breaks = breaks;
}

void apply_grid_boundaries(const Grid& grid, const DeviceView<double*>& mass,
                           const DeviceView<double* [3]>& velocity, const GridBoundaryList& boundaries,
                           int boundary_count) {
  if (boundary_count == 0) return;
  Kokkos::parallel_for(
      "ipg::apply_grid_boundaries", Kokkos::RangePolicy<ExecSpace>(0, grid.node_count()),
      KOKKOS_LAMBDA(const int node) {
        if (mass(node) <= 0) return;
        int i, j, k;
        grid.node_ijk(node, i, j, k);
        double vel[3] = {velocity(node, 0), velocity(node, 1), velocity(node, 2)};
        apply_boundaries_at_node(grid, i, j, k, boundaries, boundary_count, vel);
        for (int d = 0; d < 3; ++d)
          velocity(node, d) = vel[d];
      });
}

void grid_update_explicit(const Grid& grid, GridFields& fields, double dt, const Vec3& gravity, double damping,
                          bool prescribed, const GridBoundaryList& boundaries, int boundary_count) {
  auto gm = fields.mass, gpm = fields.prescribed_mass;
  auto gp = fields.momentum, gpp = fields.prescribed_momentum;
  const double damp = damping < 1.0 ? damping : 1.0;
  Kokkos::parallel_for(
      "ipg::grid_update_explicit", Kokkos::RangePolicy<ExecSpace>(0, grid.node_count()),
      KOKKOS_LAMBDA(const int node) {
        const double m = gm(node);
        if (m <= 0) {
          for (int d = 0; d < 3; ++d)
            gp(node, d) = 0;
          return;
        }
        double vel[3];
        for (int d = 0; d < 3; ++d)
          vel[d] = damp * (gp(node, d) / m + dt * gravity[d]);
        // A node governed by prescribed particles (they carry at least half its
        // mass) moves with them; the same rule makes it Dirichlet in the implicit solver.
        if (prescribed && gpm(node) >= 0.5 * m)
          for (int d = 0; d < 3; ++d)
            vel[d] = gpp(node, d) / gpm(node);
        int i, j, k;
        grid.node_ijk(node, i, j, k);
        apply_boundaries_at_node(grid, i, j, k, boundaries, boundary_count, vel);
        for (int d = 0; d < 3; ++d)
          gp(node, d) = vel[d];
      });
}

namespace {
// The node fields G2P reads, at grid node ids.
struct GridSource {
  DeviceView<double*[3]> velocity, motion, acceleration;
  KOKKOS_INLINE_FUNCTION double vel(int n, int d) const { return velocity(n, d); }
  KOKKOS_INLINE_FUNCTION double mot(int n, int d) const { return motion(n, d); }
  KOKKOS_INLINE_FUNCTION double acc(int n, int d) const { return acceleration(n, d); }
};

// The same in a tile, C per node: velocity, and (C = 9) motion and acceleration.
template <int C> struct TileSource {
  double* data;
  KOKKOS_INLINE_FUNCTION double vel(int n, int d) const { return data[n * C + d]; }
  KOKKOS_INLINE_FUNCTION double mot(int n, int d) const { return data[n * C + (C == 9 ? 3 : 0) + d]; }
  KOKKOS_INLINE_FUNCTION double acc(int n, int d) const { return data[n * C + (C == 9 ? 6 : 0) + d]; }
};

// One particle's gather, factored along the axes: each stencil z-line (i, j) first sums
// its nodes' values weighted by wz_k, wz_k (z_k - z_p) and dwz_k, then the line's sums
// enter v_p, B_p = sum w v (x_i - x_p)^T and grad = sum v grad w^T with the x and y
// factors: three multiply-adds per node and component instead of seven.
// Aliased: the motion field is the velocity (the explicit step), read once per node.
template <class Shape, bool Aliased> struct G2PParticle {
  static constexpr int S = Shape::support;
  Grid grid;
  G2POptions options;
  DeviceView<double*[3]> x, a;      // read (a: written with store_acceleration)
  DeviceView<double* [3][3]> f_def; // read
  ParticleKinematics out;           // written

  template <class Source, class Lines>
  KOKKOS_INLINE_FUNCTION void gather(const int p, const Source& source, const Lines& lines) const {
    const double c_factor = Shape::inverse_D_factor * grid.inv_h * grid.inv_h;
    const Vec3 xp = row3(x, p);
    const Stencil<Shape> st(xp, grid.inv_h);
    double wdx[3][S];
    for (int d = 0; d < 3; ++d)
      for (int n = 0; n < S; ++n)
        wdx[d][n] = st.w[d][n] * ((st.base[d] + n) * grid.h - xp[d]);
    Vec3 vp = zero_vec3(), dxp = zero_vec3(), ap = zero_vec3();
    Mat3 b = zero_mat3(), grad = zero_mat3();
    int line[S][S];
    lines.template stencil_lines<S>(st.base, line);
    for (int i = 0; i < S; ++i)
      for (int j = 0; j < S; ++j) {
        // Sums along the z-line: of the velocity (weights wz, wz dz), of the motion
        // (wz, dwz) and of the acceleration (wz).
        Vec3 v_w = zero_vec3(), v_wd = zero_vec3(), u_w = zero_vec3(), u_dw = zero_vec3(), a_w = zero_vec3();
        for (int k = 0; k < S; ++k) {
          const int node = line[i][j] + k;
          const double wz = st.w[2][k], wdz = wdx[2][k], dwz = st.dw[2][k];
          for (int d = 0; d < 3; ++d) {
            const double vi = source.vel(node, d);
            v_w[d] += wz * vi;
            v_wd[d] += wdz * vi;
            const double ui = Aliased ? vi : source.mot(node, d);
            if (!Aliased) u_w[d] += wz * ui;
            if (options.update_F) u_dw[d] += dwz * ui;
            if (options.store_acceleration) a_w[d] += wz * source.acc(node, d);
          }
        }
        if (Aliased) u_w = v_w;
        const double wx = st.w[0][i], wy = st.w[1][j], wxy = wx * wy;
        const double bx = wdx[0][i] * wy, by = wx * wdx[1][j];
        const double gx = st.dw[0][i] * wy, gy = wx * st.dw[1][j];
        for (int d = 0; d < 3; ++d) {
          vp[d] += wxy * v_w[d];
          b(d, 0) += bx * v_w[d];
          b(d, 1) += by * v_w[d];
          b(d, 2) += wxy * v_wd[d];
          if (!Aliased) dxp[d] += wxy * u_w[d];
          if (options.update_F) {
            grad(d, 0) += gx * u_w[d];
            grad(d, 1) += gy * u_w[d];
            grad(d, 2) += wxy * u_dw[d];
          }
          if (options.store_acceleration) ap[d] += wxy * a_w[d];
        }
      }
    if (options.acceleration_only) {
      for (int d = 0; d < 3; ++d)
        a(p, d) = ap[d];
      return;
    }
    if (Aliased) dxp = vp;
    for (int d = 0; d < 3; ++d) {
      out.v(p, d) = vp[d];
      out.x(p, d) = x(p, d) + options.position_scale * dxp[d];
      if (options.store_acceleration) a(p, d) = ap[d];
    }
    store_mat3(out.C, p, options.apic ? c_factor * b : zero_mat3());
    if (options.update_F)
      store_mat3(out.F, p, (identity_mat3() + options.deformation_scale * grad) * mat3_at(f_def, p));
    else if (out.F.data() != f_def.data())
      store_mat3(out.F, p, mat3_at(f_def, p));
  }
};

// G2P block by block: each block copies the node fields its particles read into a
// tile (blocks in any order: a gather writes particle data only).
template <int C, class Shape, bool Aliased>
void g2p_tiles(const G2PParticle<Shape, Aliased>& body, const GridSource& source, const ParticleBins& bins) {
  auto order = bins.order;
  const Grid grid = body.grid;
  const bool store_acceleration = body.options.store_acceleration;
  for_each_tile(
      "ipg::g2p_apic", grid, bins, 0, static_cast<int>(bins.offsets.extent(0)) - 1,
      KOKKOS_LAMBDA(const BlockTile& tile, int q_begin, int q_end, int) {
        double data[BlockTile::nodes * C];
        for (int n = 0; n < BlockTile::nodes * C; ++n)
          data[n] = 0;
        tile.load(grid, source.velocity, data, C, 0);
        if (C == 9 && !Aliased) tile.load(grid, source.motion, data, C, 3);
        if (C == 9 && store_acceleration) tile.load(grid, source.acceleration, data, C, 6);
        const TileSource<C> t{data};
        for (int q = q_begin; q < q_end; ++q)
          body.gather(order(q), t, tile);
      });
}

template <class Shape, bool Aliased>
void g2p_shape(const Grid& grid, Particles& particles, const GridSource& source, const G2POptions& options,
               const ParticleBins* bins, const ParticleKinematics& out) {
  const G2PParticle<Shape, Aliased> body{grid, options, particles.x, particles.a, particles.F, out};
  if (bins) {
    if (Aliased && !options.store_acceleration)
      g2p_tiles<3>(body, source, *bins);
    else
      g2p_tiles<9>(body, source, *bins);
    return;
  }
  Kokkos::parallel_for(
      "ipg::g2p_apic", Kokkos::RangePolicy<ExecSpace>(0, particles.count),
      KOKKOS_LAMBDA(const int p) { body.gather(p, source, body.grid); });
}
} // namespace

void g2p_apic(const Grid& grid, ShapeFunction shape, Particles& particles, const DeviceView<double* [3]>& velocity,
              const DeviceView<double* [3]>& motion, const DeviceView<double* [3]>& acceleration,
              const G2POptions& options, const ParticleBins* bins, const ParticleKinematics* into) {
  const GridSource source{velocity, motion, acceleration};
  const bool aliased = motion.data() == velocity.data();
  const ParticleKinematics out = into ? *into : ParticleKinematics(particles);
  auto run = [&](auto shape_tag, auto aliased_tag) {
    g2p_shape<decltype(shape_tag), decltype(aliased_tag)::value>(grid, particles, source, options, bins, out);
  };
  if (shape == ShapeFunction::CubicBSpline)
    aliased ? run(CubicBSpline{}, std::true_type{}) : run(CubicBSpline{}, std::false_type{});
  else
    aliased ? run(QuadraticBSpline{}, std::true_type{}) : run(QuadraticBSpline{}, std::false_type{});
}

void grid_acceleration(const Grid& grid, GridFields& fields, const Vec3& gravity) {
  auto gm = fields.mass;
  auto gf = fields.force, ga = fields.acceleration;
  Kokkos::parallel_for(
      "ipg::grid_acceleration", Kokkos::RangePolicy<ExecSpace>(0, grid.node_count()),
      KOKKOS_LAMBDA(const int node) {
        const double m = gm(node);
        for (int d = 0; d < 3; ++d)
          ga(node, d) = m > 0 ? gf(node, d) / m + gravity[d] : 0.0;
      });
}

double clamp_particles_to_grid(const Grid& grid, Particles& particles) {
  auto x = particles.x;
  auto mass = particles.mass;
  const double lo = grid.safe_lo(), hi = grid.safe_hi() - 1e-9 * grid.h;
  double clamped_mass = 0;
  Kokkos::parallel_reduce(
      "ipg::clamp_particles_to_grid", Kokkos::RangePolicy<ExecSpace>(0, particles.count),
      KOKKOS_LAMBDA(const int p, double& sum) {
        bool clamped = false;
        for (int d = 0; d < 3; ++d) {
          const double xd = x(p, d);
          if (!(xd >= lo)) { // also catches NaN
            x(p, d) = lo;
            clamped = true;
          } else if (xd > hi) {
            x(p, d) = hi;
            clamped = true;
          }
        }
        if (clamped) sum += mass(p);
      },
      clamped_mass);
  return clamped_mass;
}

namespace {
struct Totals {
  double v[7];
  KOKKOS_INLINE_FUNCTION Totals() {
    for (int i = 0; i < 7; ++i)
      v[i] = 0;
  }
  KOKKOS_INLINE_FUNCTION Totals& operator+=(const Totals& o) {
    for (int i = 0; i < 7; ++i)
      v[i] += o.v[i];
    return *this;
  }
  // Kokkos 3.4 joins reduction values through volatile references.
  KOKKOS_INLINE_FUNCTION void operator+=(const volatile Totals& o) volatile {
    for (int i = 0; i < 7; ++i)
      v[i] += o.v[i];
  }
};
MomentumTotals to_totals(const Totals& t) {
  MomentumTotals r;
  r.mass = t.v[0];
  r.linear = vec3(t.v[1], t.v[2], t.v[3]);
  r.angular = vec3(t.v[4], t.v[5], t.v[6]);
  return r;
}
} // namespace
} // namespace ipg

namespace Kokkos {
template <> struct reduction_identity<ipg::Totals> {
  KOKKOS_FORCEINLINE_FUNCTION static ipg::Totals sum() { return ipg::Totals(); }
};
} // namespace Kokkos

namespace ipg {

MomentumTotals grid_momentum(const Grid& grid, const GridFields& fields, bool is_velocity) {
  auto gm = fields.mass;
  auto gp = fields.momentum;
  Totals totals;
  Kokkos::parallel_reduce(
      "ipg::grid_momentum", Kokkos::RangePolicy<ExecSpace>(0, grid.node_count()),
      KOKKOS_LAMBDA(const int node, Totals& t) {
        const double m = gm(node);
        if (m <= 0) return;
        int i, j, k;
        grid.node_ijk(node, i, j, k);
        const Vec3 xn = vec3(i * grid.h, j * grid.h, k * grid.h);
        const Vec3 mv = is_velocity ? m * row3(gp, node) : row3(gp, node);
        const Vec3 l = cross(xn, mv);
        t.v[0] += m;
        for (int d = 0; d < 3; ++d) {
          t.v[1 + d] += mv[d];
          t.v[4 + d] += l[d];
        }
      },
      Kokkos::Sum<Totals>(totals));
  return to_totals(totals);
}

MomentumTotals particle_momentum(const Particles& particles, ShapeFunction shape, double h) {
  auto x = particles.x, v = particles.v;
  auto c_apic = particles.C;
  auto mass = particles.mass;
  const double d_factor =
      h * h /
      (shape == ShapeFunction::CubicBSpline ? CubicBSpline::inverse_D_factor : QuadraticBSpline::inverse_D_factor);
  Totals totals;
  Kokkos::parallel_reduce(
      "ipg::particle_momentum", Kokkos::RangePolicy<ExecSpace>(0, particles.count),
      KOKKOS_LAMBDA(const int p, Totals& t) {
        const double m = mass(p);
        const Vec3 l = cross(row3(x, p), row3(v, p));
        // The affine part's spin: eps_abc (C D)_cb with D = d_factor I.
        const Vec3 spin = vec3(c_apic(p, 2, 1) - c_apic(p, 1, 2), c_apic(p, 0, 2) - c_apic(p, 2, 0),
                               c_apic(p, 1, 0) - c_apic(p, 0, 1));
        t.v[0] += m;
        for (int d = 0; d < 3; ++d) {
          t.v[1 + d] += m * v(p, d);
          t.v[4 + d] += m * (l[d] + d_factor * spin[d]);
        }
      },
      Kokkos::Sum<Totals>(totals));
  return to_totals(totals);
}

double max_particle_speed(const Particles& particles) {
  auto v = particles.v;
  double vmax = 0;
  Kokkos::parallel_reduce(
      "ipg::max_particle_speed", Kokkos::RangePolicy<ExecSpace>(0, particles.count),
      KOKKOS_LAMBDA(const int p, double& m) {
        const double s = kmath::sqrt(v(p, 0) * v(p, 0) + v(p, 1) * v(p, 1) + v(p, 2) * v(p, 2));
        if (!(s <= m)) m = s; // NaN propagates
      },
      Kokkos::Max<double>(vmax));
  return vmax;
}

} // namespace ipg

namespace ipg {

double elastic_energy(const Particles& particles, const std::vector<MaterialRange>& materials) {
  auto f = particles.F;
  auto volume0 = particles.volume0;
  double total = 0;
  for (const MaterialRange& range : materials) {
    double part = 0;
    with_material_point(particles, range, 0.0, [&](const auto& point) {
      Kokkos::parallel_reduce(
          "ipg::elastic_energy", Kokkos::RangePolicy<ExecSpace>(range.begin, range.end),
          KOKKOS_LAMBDA(const int p, double& sum) { sum += volume0(p) * point.energy(p, mat3_at(f, p)); }, part);
    });
    total += part;
  }
  return total;
}

void apply_return_map(Particles& particles, const std::vector<MaterialRange>& materials, double dt) {
  auto f = particles.F;
  for (const MaterialRange& range : materials)
    with_material_point(particles, range, dt, [&](const auto& point) {
      if constexpr (std::decay_t<decltype(point)>::plastic)
        Kokkos::parallel_for(
            "ipg::apply_return_map", Kokkos::RangePolicy<ExecSpace>(range.begin, range.end),
            KOKKOS_LAMBDA(const int p) { store_mat3(f, p, point.commit(p, mat3_at(f, p))); });
    });
}

void refresh_plastic_stress(Particles& particles, const std::vector<MaterialRange>& materials) {
  auto f = particles.F;
  for (const MaterialRange& range : materials)
    with_material_point(particles, range, 0.0, [&](const auto& point) {
      if constexpr (std::decay_t<decltype(point)>::plastic)
        Kokkos::parallel_for(
            "ipg::refresh_plastic_stress", Kokkos::RangePolicy<ExecSpace>(range.begin, range.end),
            KOKKOS_LAMBDA(const int p) { point.refresh_stress(p, mat3_at(f, p)); });
    });
}

bool has_plastic_material(const std::vector<MaterialRange>& materials) {
  for (const MaterialRange& range : materials)
    if (range.plasticity != Plasticity::None) return true;
  return false;
}

double kinetic_energy(const Particles& particles, ShapeFunction shape, double h) {
  auto v = particles.v;
  auto c_apic = particles.C;
  auto mass = particles.mass;
  const double d_factor =
      h * h /
      (shape == ShapeFunction::CubicBSpline ? CubicBSpline::inverse_D_factor : QuadraticBSpline::inverse_D_factor);
  double total = 0;
  Kokkos::parallel_reduce(
      "ipg::kinetic_energy", Kokkos::RangePolicy<ExecSpace>(0, particles.count),
      KOKKOS_LAMBDA(const int p, double& sum) {
        double e = 0;
        for (int a = 0; a < 3; ++a) {
          e += v(p, a) * v(p, a);
          for (int b = 0; b < 3; ++b)
            e += d_factor * c_apic(p, a, b) * c_apic(p, a, b);
        }
        sum += 0.5 * mass(p) * e;
      },
      total);
  return total;
}

} // namespace ipg

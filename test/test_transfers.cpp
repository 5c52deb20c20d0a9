#include "kernels/transfers.hpp"
#include "test/test_helpers.hpp"
#include <cmath>
#include <gtest/gtest.h>
#include <random>

using namespace ipg;

class Transfers : public ::testing::TestWithParam<ShapeFunction> {};

namespace {
// Fits the grid to the particles and sizes fields for it.
GridFields fitted_fields(Grid& grid, ShapeFunction shape, const Particles& p) {
  fit_grid_to_particles(grid, shape, p);
  GridFields fields;
  fields.fit(grid);
  return fields;
}
} // namespace

TEST_P(Transfers, P2GConservesMassAndLinearMomentum) {
  Grid grid(16, 1.0);
  Particles p = test_support::random_particles(500, 0.3, 0.7, 1);
  GridFields fields = fitted_fields(grid, GetParam(), p);
  P2GOptions options;
  options.stress_force = false;
  clear_grid(fields, options);
  p2g_apic(grid, GetParam(), p, test_support::one_range(p.count), fields, options);
  const MomentumTotals g = grid_momentum(grid, fields, false);
  const MomentumTotals q = particle_momentum(p, GetParam(), grid.h);
  EXPECT_NEAR(g.mass, q.mass, 1e-12 * q.mass);
  for (int d = 0; d < 3; ++d)
    EXPECT_NEAR(g.linear[d], q.linear[d], 1e-12 * q.mass);
}

TEST_P(Transfers, ApicReproducesAffineVelocityField) {
  Grid grid(16, 1.0);
  Particles p = test_support::random_particles(800, 0.3, 0.7, 2);
  // v(x) = A x + b on every particle, C = A.
  const double a[3][3] = {{0.3, -1.2, 0.5}, {0.7, 0.1, -0.4}, {-0.2, 0.9, 0.6}};
  const double b[3] = {0.5, -1.0, 2.0};
  auto x = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p.x);
  auto v = Kokkos::create_mirror_view(p.v);
  auto c = Kokkos::create_mirror_view(p.C);
  for (int i = 0; i < p.count; ++i)
    for (int r = 0; r < 3; ++r) {
      v(i, r) = b[r];
      for (int s = 0; s < 3; ++s) {
        v(i, r) += a[r][s] * x(i, s);
        c(i, r, s) = a[r][s];
      }
    }
  Kokkos::deep_copy(p.v, v);
  Kokkos::deep_copy(p.C, c);
  GridFields fields = fitted_fields(grid, GetParam(), p);
  P2GOptions options;
  options.stress_force = false;
  clear_grid(fields, options);
  p2g_apic(grid, GetParam(), p, test_support::one_range(p.count), fields, options);
  // momentum -> velocity
  grid_update_explicit(grid, fields, 0.0, zero_vec3(), 1.0, false, GridBoundaryList("none", 0), 0);
  G2POptions g2p;
  g2p.position_scale = 0.0;
  g2p.update_F = false;
  // Zero the particle state first so the test cannot pass by leaving it alone.
  Kokkos::deep_copy(p.v, 0.0);
  Kokkos::deep_copy(p.C, 0.0);
  g2p_apic(grid, GetParam(), p, fields.momentum, fields.momentum, fields.acceleration, g2p);
  auto v2 = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p.v);
  auto c2 = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p.C);
  double worst_v = 0, worst_c = 0;
  for (int i = 0; i < p.count; ++i)
    for (int r = 0; r < 3; ++r) {
      worst_v = std::max(worst_v, std::abs(v2(i, r) - v(i, r)));
      for (int s = 0; s < 3; ++s)
        worst_c = std::max(worst_c, std::abs(c2(i, r, s) - a[r][s]));
    }
  EXPECT_LT(worst_v, 1e-12);
  EXPECT_LT(worst_c, 1e-10);
}

TEST_P(Transfers, TransfersConserveAngularMomentum) {
  Grid grid(16, 1.0);
  Particles p = test_support::random_particles(500, 0.3, 0.7, 3, 5.0);
  GridFields fields = fitted_fields(grid, GetParam(), p);
  P2GOptions options;
  options.stress_force = false;
  const MomentumTotals before = particle_momentum(p, GetParam(), grid.h);
  clear_grid(fields, options);
  p2g_apic(grid, GetParam(), p, test_support::one_range(p.count), fields, options);
  const MomentumTotals on_grid = grid_momentum(grid, fields, false);
  grid_update_explicit(grid, fields, 0.0, zero_vec3(), 1.0, false, GridBoundaryList("none", 0), 0);
  G2POptions g2p;
  g2p.position_scale = 0.0;
  g2p.update_F = false;
  g2p_apic(grid, GetParam(), p, fields.momentum, fields.momentum, fields.acceleration, g2p);
  const MomentumTotals after = particle_momentum(p, GetParam(), grid.h);
  const double scale = std::abs(before.angular[0]) + std::abs(before.angular[1]) + std::abs(before.angular[2]);
  ASSERT_GT(scale, 1.0);
  for (int d = 0; d < 3; ++d) {
    EXPECT_NEAR(on_grid.angular[d], before.angular[d], 1e-11 * scale);
    EXPECT_NEAR(after.angular[d], on_grid.angular[d], 1e-11 * scale);
  }
}

// The coloured, atomic-free P2G (and the ScatterView one) scatters what the atomic one does (two material
// ranges, stresses and external forces on, a grid whose blocks do not divide it), and
// the bins are a stable permutation: every particle once, in its own block, in index
// order within it.
TEST_P(Transfers, ColouredScatterMatchesAtomicScatter) {
  Grid grid(18, 1.0);
  const int n = 3000;
  Particles p = test_support::random_particles(n, 0.1, 0.9, 7);
  {
    std::mt19937 rng(11);
    std::uniform_real_distribution<double> u(-0.1, 0.1);
    auto f = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p.F);
    auto fext = Kokkos::create_mirror_view(p.external_force);
    auto mu = Kokkos::create_mirror_view(p.mu);
    auto lambda = Kokkos::create_mirror_view(p.lambda);
    for (int i = 0; i < n; ++i) {
      mu(i) = 1e3;
      lambda(i) = 2e3;
      for (int a = 0; a < 3; ++a) {
        fext(i, a) = 10 * u(rng);
        for (int b = 0; b < 3; ++b)
          f(i, a, b) += u(rng);
      }
    }
    auto prescribed = Kokkos::create_mirror_view(p.prescribed);
    auto prescribed_velocity = Kokkos::create_mirror_view(p.prescribed_velocity);
    for (int i = 0; i < n; ++i) {
      prescribed(i) = i % 7 == 0;
      for (int a = 0; a < 3; ++a)
        prescribed_velocity(i, a) = u(rng);
    }
    Kokkos::deep_copy(p.F, f);
    Kokkos::deep_copy(p.external_force, fext);
    Kokkos::deep_copy(p.mu, mu);
    Kokkos::deep_copy(p.lambda, lambda);
    Kokkos::deep_copy(p.prescribed, prescribed);
    Kokkos::deep_copy(p.prescribed_velocity, prescribed_velocity);
  }
  std::vector<MaterialRange> ranges = test_support::one_range(n);
  ranges.push_back(ranges[0]);
  ranges[0].end = ranges[1].begin = 1200;
  ranges[1].model = ElasticModel::NeoHookean;

  GridFields atomic = fitted_fields(grid, GetParam(), p), coloured, scattered, fused;
  coloured.fit(grid);
  scattered.fit(grid);
  fused.fit(grid);
  ParticleBins bins;
  bin_particles(grid, p, ranges, bins);
  const int blocks = grid.active_blocks, nb = grid.blocks_per_axis;
  ASSERT_EQ(nb, 5);
  ASSERT_EQ(bins.active_blocks, blocks);
  auto offsets = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), bins.offsets);
  auto order = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), bins.order);
  auto rank = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), bins.slot_rank);
  auto slot_block = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), grid.slot_block);
  auto x = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p.x);
  std::vector<int> block_of_rank(blocks, -1);
  for (int s = 0; s < blocks; ++s)
    block_of_rank[rank(s)] = slot_block(s);
  ASSERT_EQ(offsets(2 * blocks), n);
  ASSERT_EQ(bins.colour_begin[8], blocks);
  std::vector<int> seen(n, 0);
  for (int key = 0; key < 2 * blocks; ++key) {
    const int block = block_of_rank[key % blocks];
    const int bb[3] = {block / (nb * nb), (block / nb) % nb, block % nb};
    const int colour = (bb[0] & 1) | ((bb[1] & 1) << 1) | ((bb[2] & 1) << 2);
    EXPECT_GE(key % blocks, bins.colour_begin[colour]);
    EXPECT_LT(key % blocks, bins.colour_begin[colour + 1]);
    for (int q = offsets(key); q < offsets(key + 1); ++q) {
      const int i = order(q);
      ++seen[i];
      if (q > offsets(key)) {
        EXPECT_LT(order(q - 1), i) << "not stable in block " << key;
      }
      EXPECT_EQ(key / blocks, i < 1200 ? 0 : 1);
      for (int d = 0; d < 3; ++d)
        EXPECT_EQ(bb[d], static_cast<int>(std::floor(x(i, d) * grid.inv_h)) / Grid::kBlock);
    }
  }
  for (int i = 0; i < n; ++i)
    ASSERT_EQ(seen[i], 1) << "particle " << i;

  P2GOptions options;
  options.external_force = true;
  options.prescribed = true;
  clear_grid(atomic, options);
  clear_grid(coloured, options);
  clear_grid(scattered, options);
  p2g_apic(grid, GetParam(), p, ranges, atomic, options);
  p2g_apic(grid, GetParam(), p, ranges, coloured, options, &bins);
  P2GOptions scatter_view = options;
  scatter_view.scatter_view = true;
  p2g_apic(grid, GetParam(), p, ranges, scattered, scatter_view);
  // The explicit step's P2G: the forces into the momentum times dt, mass and momentum
  // only (the tiles' short form).
  P2GOptions fused_options;
  fused_options.external_force = true;
  const double dt = 1e-3;
  fused_options.force_in_momentum = dt;
  clear_grid(fused, fused_options);
  Kokkos::deep_copy(fused.force, 0.0);
  p2g_apic(grid, GetParam(), p, ranges, fused, fused_options, &bins);
  auto compare = [](auto a_view, auto b_view, const char* what) {
    auto a = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), a_view);
    auto b = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), b_view);
    double worst = 0, scale = 0;
    for (std::size_t i = 0; i < a.size(); ++i) { // includes unused capacity: zero in both
      worst = std::max(worst, std::abs(a.data()[i] - b.data()[i]));
      scale = std::max(scale, std::abs(a.data()[i]));
    }
    EXPECT_GT(scale, 0) << what;
    EXPECT_LE(worst, 1e-13 * scale) << what;
  };
  compare(atomic.mass, coloured.mass, "mass");
  compare(atomic.momentum, coloured.momentum, "momentum");
  compare(atomic.force, coloured.force, "force");
  compare(atomic.prescribed_mass, coloured.prescribed_mass, "prescribed mass");
  compare(atomic.prescribed_momentum, coloured.prescribed_momentum, "prescribed momentum");
  compare(atomic.mass, scattered.mass, "ScatterView mass");
  compare(atomic.momentum, scattered.momentum, "ScatterView momentum");
  compare(atomic.force, scattered.force, "ScatterView force");
  compare(atomic.prescribed_momentum, scattered.prescribed_momentum, "ScatterView prescribed momentum");
  compare(atomic.mass, fused.mass, "fused mass");
  DeviceView<double* [3]> expected("expected", atomic.momentum.extent(0));
  auto p_atomic = atomic.momentum, f_atomic = atomic.force;
  Kokkos::parallel_for(
      "expected", Kokkos::RangePolicy<ExecSpace>(0, static_cast<int>(expected.extent(0))), KOKKOS_LAMBDA(int i) {
        for (int d = 0; d < 3; ++d)
          expected(i, d) = p_atomic(i, d) + dt * f_atomic(i, d);
      });
  compare(expected, fused.momentum, "fused momentum + dt force");
  auto fused_force = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), fused.force);
  for (std::size_t i = 0; i < fused_force.size(); ++i)
    ASSERT_EQ(fused_force.data()[i], 0.0) << "the fused P2G wrote the force field";

  // G2P through tiles gathers what the direct G2P does: with the motion aliasing the
  // velocity (explicit) and apart, with accelerations (implicit).
  for (const bool aliased : {true, false}) {
    Particles direct = test_support::copy_particles(p), tiled = test_support::copy_particles(p);
    G2POptions g2p;
    g2p.position_scale = g2p.deformation_scale = dt;
    g2p.store_acceleration = !aliased;
    const DeviceView<double* [3]> motion = aliased ? atomic.momentum : atomic.force;
    g2p_apic(grid, GetParam(), direct, atomic.momentum, motion, atomic.prescribed_momentum, g2p);
    g2p_apic(grid, GetParam(), tiled, atomic.momentum, motion, atomic.prescribed_momentum, g2p, &bins);
    compare(direct.x, tiled.x, "G2P x");
    compare(direct.v, tiled.v, "G2P v");
    compare(direct.C, tiled.C, "G2P C");
    compare(direct.F, tiled.F, "G2P F");
    if (!aliased) compare(direct.a, tiled.a, "G2P a");
  }
}

INSTANTIATE_TEST_SUITE_P(Shapes, Transfers,
                         ::testing::Values(ShapeFunction::QuadraticBSpline, ShapeFunction::CubicBSpline));

#include "kernels/transfers.hpp"
#include "test/test_helpers.hpp"
#include <gtest/gtest.h>

using namespace ipg;

class Transfers : public ::testing::TestWithParam<ShapeFunction> {};

TEST_P(Transfers, P2GConservesMassAndLinearMomentum) {
  const Grid grid(16, 1.0);
  Particles p = test_support::random_particles(500, 0.3, 0.7, 1);
  GridFields fields;
  fields.allocate(grid);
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
  const Grid grid(16, 1.0);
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
  GridFields fields;
  fields.allocate(grid);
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
  g2p_apic(grid, GetParam(), p, fields.momentum, fields.momentum, fields.momentum, fields.acceleration, g2p);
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
  const Grid grid(16, 1.0);
  Particles p = test_support::random_particles(500, 0.3, 0.7, 3, 5.0);
  GridFields fields;
  fields.allocate(grid);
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
  g2p_apic(grid, GetParam(), p, fields.momentum, fields.momentum, fields.momentum, fields.acceleration, g2p);
  const MomentumTotals after = particle_momentum(p, GetParam(), grid.h);
  const double scale = std::abs(before.angular[0]) + std::abs(before.angular[1]) + std::abs(before.angular[2]);
  ASSERT_GT(scale, 1.0);
  for (int d = 0; d < 3; ++d) {
    EXPECT_NEAR(on_grid.angular[d], before.angular[d], 1e-11 * scale);
    EXPECT_NEAR(after.angular[d], on_grid.angular[d], 1e-11 * scale);
  }
}

INSTANTIATE_TEST_SUITE_P(Shapes, Transfers,
                         ::testing::Values(ShapeFunction::QuadraticBSpline, ShapeFunction::CubicBSpline));

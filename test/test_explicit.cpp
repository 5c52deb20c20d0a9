#include "kernels/transfers.hpp"
#include "solvers/explicit_solver.hpp"
#include "test/test_helpers.hpp"
#include <cmath>
#include <gtest/gtest.h>

using namespace ipg;

using test_support::host_positions;

// Symplectic Euler free fall: x_n = x0 + v0 t + g/2 t (t + dt), which tends to the
// analytic x0 + v0 t + g t^2 / 2 at first order in dt.
TEST(Explicit, FreeFallMatchesKinematics) {
  SceneDescription scene = test_support::cube_scene(1e4, 1e-3);
  scene.gravity = {0.0, 0.0, -9.8};
  scene.shapes[0].velocity = {0.3, -0.2, 0.5};
  SimulationState state(scene);
  ExplicitSolver solver(state);
  const std::vector<double> x0 = host_positions(state.particles);
  const int steps = 200;
  const double dt = scene.substep_dt;
  for (int n = 0; n < steps; ++n)
    ASSERT_TRUE(solver.step(n * dt, dt).converged);
  const double t = steps * dt;
  const std::vector<double> x = host_positions(state.particles);
  const double v0[3] = {0.3, -0.2, 0.5}, g[3] = {0, 0, -9.8};
  double worst_discrete = 0, worst_analytic = 0;
  for (int i = 0; i < state.particles.count; ++i)
    for (int d = 0; d < 3; ++d) {
      const double analytic = x0[3 * i + d] + v0[d] * t + 0.5 * g[d] * t * t;
      const double discrete = analytic + 0.5 * g[d] * t * dt;
      worst_discrete = std::max(worst_discrete, std::abs(x[3 * i + d] - discrete));
      worst_analytic = std::max(worst_analytic, std::abs(x[3 * i + d] - analytic));
    }
  EXPECT_LT(worst_discrete, 1e-10);
  EXPECT_LE(worst_analytic, 0.5 * 9.8 * t * dt * (1 + 1e-6));
}

TEST(Explicit, StressFreeBodyWithoutGravityStaysAtRest) {
  SceneDescription scene = test_support::cube_scene(1e5, 1e-3);
  SimulationState state(scene);
  ExplicitSolver solver(state);
  const std::vector<double> x0 = host_positions(state.particles);
  for (int n = 0; n < 100; ++n)
    ASSERT_TRUE(solver.step(n * 1e-3, 1e-3).converged);
  const std::vector<double> x = host_positions(state.particles);
  double worst = 0;
  for (std::size_t i = 0; i < x.size(); ++i)
    worst = std::max(worst, std::abs(x[i] - x0[i]));
  EXPECT_LT(worst, 1e-12);
  EXPECT_LT(max_particle_speed(state.particles), 1e-12);
}

// A compressed then released cube: momentum is conserved without gravity or walls,
// and the body oscillates (it does not stay put), so the test exercises the stress.
TEST(Explicit, ElasticOscillationConservesLinearMomentum) {
  SceneDescription scene = test_support::cube_scene(1e4, 5e-4);
  scene.shapes[0].velocity = {0.1, 0.0, 0.0};
  SimulationState state(scene);
  // Stretch F by 5 % so the body has stress.
  auto f = Kokkos::create_mirror_view(state.particles.F);
  for (int i = 0; i < state.particles.count; ++i)
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b)
        f(i, a, b) = a == b ? 1.05 : 0.0;
  Kokkos::deep_copy(state.particles.F, f);
  ExplicitSolver solver(state);
  const MomentumTotals before = particle_momentum(state.particles, scene.shape_function, state.grid.h);
  for (int n = 0; n < 100; ++n)
    ASSERT_TRUE(solver.step(n * 5e-4, 5e-4).converged);
  const MomentumTotals after = particle_momentum(state.particles, scene.shape_function, state.grid.h);
  for (int d = 0; d < 3; ++d)
    EXPECT_NEAR(after.linear[d], before.linear[d], 1e-10 * before.mass);
  EXPECT_GT(max_particle_speed(state.particles), 0.11); // the stress did something
}

TEST(Explicit, DivergenceIsReportedNotHidden) {
  // A stiff body at 100x its CFL step blows up; the step must say so.
  SceneDescription scene = test_support::cube_scene(1e8, 1e-2);
  scene.shapes[0].velocity = {0.0, 0.0, -1.0};
  scene.gravity = {0, 0, -9.8};
  BoundaryCondition walls;
  walls.kind = BoundaryKind::BoundingBox;
  scene.boundary_conditions = {walls};
  SimulationState state(scene);
  auto f = Kokkos::create_mirror_view(state.particles.F);
  for (int i = 0; i < state.particles.count; ++i)
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b)
        f(i, a, b) = a == b ? 1.01 + 0.001 * (i % 7) : 0.0;
  Kokkos::deep_copy(state.particles.F, f);
  ExplicitSolver solver(state);
  EXPECT_LT(solver.cfl_dt(), 1e-3);
  bool failed = false;
  std::vector<double> before, after;
  int steps = 0;
  // Three good small steps first, so that the state to restore is not the initial one.
  double t = 0;
  StepOutcome outcome;
  for (; steps < 200 && !failed; ++steps) {
    before = test_support::host_positions(state.particles);
    const double dt = steps < 3 ? 1e-5 : 1e-2;
    outcome = solver.step(t, dt);
    failed = !outcome.converged;
    t += dt;
  }
  EXPECT_TRUE(failed);
  EXPECT_NE(outcome.failure.find("explicit step"), std::string::npos) << outcome.failure;
  // The failed step leaves the particles as they were before it: finite, the last good state.
  after = test_support::host_positions(state.particles);
  EXPECT_EQ(after, before) << "after " << steps << " steps";
  auto v = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), state.particles.v);
  for (std::size_t i = 0; i < v.size(); ++i)
    ASSERT_TRUE(std::isfinite(v.data()[i]));
  EXPECT_GT(steps, 3); // it blew up after the good steps, not at once
}

TEST(Explicit, ExplodingButFiniteStateFailsTheStep) {
  // A body that would cross more than a cell in one step: finite, but past what
  // explicit MPM can represent. The step fails with the reason and keeps the state,
  // elastic or plastic (a stretched metal body whose return map would yield).
  for (const char* material : {"jelly", "metal"}) {
    SceneDescription scene = test_support::cube_scene(1e4, 1e-3);
    scene.materials[0].name = material;
    scene.materials[0].yield_stress = 10;
    SimulationState state(scene);
    const double dt = 1e-3;
    auto v = Kokkos::create_mirror_view(state.particles.v);
    auto set_speed = [&](double speed) { // the whole body: APIC would average out one particle
      for (int p = 0; p < state.particles.count; ++p)
        v(p, 0) = speed;
      Kokkos::deep_copy(state.particles.v, v);
    };
    set_speed(3.0 * state.grid.h / dt);
    auto f = Kokkos::create_mirror_view(state.particles.F);
    for (int p = 0; p < state.particles.count; ++p)
      for (int a = 0; a < 3; ++a)
        for (int b = 0; b < 3; ++b)
          f(p, a, b) = a == b ? 1.02 : (a < b ? 0.01 : 0.0);
    Kokkos::deep_copy(state.particles.F, f);
    refresh_plastic_stress(state.particles, state.materials);
    // Every array the step writes comes back (G2P wrote them into spare arrays).
    auto host = [](const auto& view) {
      auto h = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), view);
      return std::vector<double>(h.data(), h.data() + h.size());
    };
    const Particles& p = state.particles;
    const std::vector<double> before = host(p.x), v_before = host(p.v), c_before = host(p.C), f_before = host(p.F),
                              plastic_before = host(p.plastic), stress_before = host(p.plastic_stress);
    EXPECT_EQ(!plastic_before.empty(), std::string(material) == "metal");
    ExplicitSolver solver(state);
    const StepOutcome outcome = solver.step(0.0, dt);
    EXPECT_FALSE(outcome.converged) << material;
    EXPECT_NE(outcome.failure.find("exploded"), std::string::npos) << outcome.failure;
    EXPECT_EQ(host(p.x), before) << material;
    EXPECT_EQ(host(p.v), v_before) << material;
    EXPECT_EQ(host(p.C), c_before) << material;
    EXPECT_EQ(host(p.F), f_before) << material;
    EXPECT_EQ(host(p.plastic), plastic_before) << material;
    EXPECT_EQ(host(p.plastic_stress), stress_before) << material;
    // The same body at half a cell per step is a valid step; the metal yields in it.
    set_speed(0.5 * state.grid.h / dt);
    EXPECT_TRUE(solver.step(0.0, dt).converged) << material;
    if (!plastic_before.empty()) {
      EXPECT_NE(host(p.plastic), plastic_before);
      EXPECT_NE(host(p.plastic_stress), stress_before);
    }
  }
}

TEST(Explicit, AutoSubstepKeepsStiffBodyStable) {
  SceneDescription scene = test_support::cube_scene(1e7, 1e-3);
  scene.auto_substep = true;
  SimulationState state(scene);
  auto f = Kokkos::create_mirror_view(state.particles.F);
  for (int i = 0; i < state.particles.count; ++i)
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b)
        f(i, a, b) = a == b ? 1.01 : 0.0;
  Kokkos::deep_copy(state.particles.F, f);
  ExplicitSolver solver(state);
  for (int n = 0; n < 5; ++n)
    ASSERT_TRUE(solver.step(n * 1e-3, 1e-3).converged);
  EXPECT_GT(solver.substeps_taken(), 5);
  EXPECT_LT(max_particle_speed(state.particles), 10.0);
}

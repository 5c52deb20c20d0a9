#include "solvers/explicit_solver.hpp"
#include "solvers/implicit_solver.hpp"
#include "solvers/newmark_problem.hpp"
#include "solvers/simulation.hpp"
#include "test/test_helpers.hpp"
#include <array>
#include <cmath>
#include <fstream>
#include <functional>
#include <gtest/gtest.h>
#include <map>
#include <random>

using namespace ipg;
using test_support::host_positions;

namespace {

void set_uniform_stretch(Particles& particles, double s) {
  auto f = Kokkos::create_mirror_view(particles.F);
  for (int i = 0; i < particles.count; ++i)
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b)
        f(i, a, b) = a == b ? s : 0.0;
  Kokkos::deep_copy(particles.F, f);
}

// Random deformation gradients and velocities, so the tangent is far from I.
void randomise_state(Particles& particles, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-0.15, 0.15), vel(-0.5, 0.5);
  auto f = Kokkos::create_mirror_view(particles.F);
  auto v = Kokkos::create_mirror_view(particles.v);
  for (int i = 0; i < particles.count; ++i)
    for (int a = 0; a < 3; ++a) {
      v(i, a) = vel(rng);
      for (int b = 0; b < 3; ++b)
        f(i, a, b) = (a == b ? 1.0 : 0.0) + u(rng);
    }
  Kokkos::deep_copy(particles.F, f);
  Kokkos::deep_copy(particles.v, v);
}

double norm2(const FreeVector& v) {
  double s = 0;
  Kokkos::parallel_reduce(
      "test::norm2", Kokkos::RangePolicy<ExecSpace>(0, v.extent(0)),
      KOKKOS_LAMBDA(const int i, double& acc) { acc += v(i) * v(i); }, s);
  return std::sqrt(s);
}

class JacobianCheck : public ::testing::TestWithParam<std::tuple<ElasticModel, std::string>> {};

// The exact Jacobian product against central differences of the gradient G = -R,
// at a randomly deformed state of the scene's cube.
double jacobian_product_error(const SceneDescription& scene) {
  SimulationState state(scene);
  randomise_state(state.particles, 3);
  PhaseTimers timers;
  NewmarkProblem problem(state, timers);
  problem.begin_step(0.0, scene.substep_dt);
  const int n = problem.free_dofs();
  EXPECT_GT(n, 100);
  if (n <= 100) return 1.0;
  FreeVector x("x", n), p("p", n), jp("jp", n), g_plus("g+", n), g_minus("g-", n), xp("xp", n), xm("xm", n);
  problem.predictor(x);
  std::mt19937 rng(9);
  std::normal_distribution<double> normal(0, 1);
  auto xh = Kokkos::create_mirror_view(x);
  auto ph = Kokkos::create_mirror_view(p);
  Kokkos::deep_copy(xh, x);
  for (int i = 0; i < n; ++i) {
    xh(i) += 1e-3 * normal(rng); // a deformed trial state
    ph(i) = normal(rng);
  }
  Kokkos::deep_copy(x, xh);
  Kokkos::deep_copy(p, ph);
  problem.setup_jacobian(x, "none");
  problem.apply_jacobian(p, jp);
  const double eps = 1e-7;
  for (int i = 0; i < n; ++i) {
    xp(i) = x(i) + eps * p(i);
    xm(i) = x(i) - eps * p(i);
  }
  problem.gradient(xp, g_plus, false);
  problem.gradient(xm, g_minus, false);
  FreeVector diff("diff", n);
  for (int i = 0; i < n; ++i)
    diff(i) = (g_plus(i) - g_minus(i)) / (2 * eps) - jp(i);
  const double relative = norm2(diff) / norm2(jp);
  std::printf("relative error of the exact Jacobian product: %.3e\n", relative);
  return relative;
}

SceneDescription jacobian_scene() {
  SceneDescription scene = test_support::cube_scene(1e5, 2e-3);
  scene.gravity = {0, 0, -9.8};
  scene.shapes[0].half_size = {0.12, 0.12, 0.12};
  return scene;
}

class PlasticJacobianCheck : public ::testing::TestWithParam<std::string> {};

} // namespace

TEST_P(JacobianCheck, ExactProductMatchesCentralDifferences) {
  SceneDescription scene = jacobian_scene();
  scene.materials[0].elastic_model = std::get<0>(GetParam());
  scene.implicit.kinematics = std::get<1>(GetParam());
  EXPECT_LT(jacobian_product_error(scene), 1e-6);
}

// Through the return map: the yield stresses are low enough that most particles of
// the randomly deformed cube flow plastically at the trial state.
TEST_P(PlasticJacobianCheck, ConsistentProductMatchesCentralDifferences) {
  SceneDescription scene = jacobian_scene();
  MaterialParams& m = scene.materials[0];
  m.name = GetParam();
  m.yield_stress = 300;
  m.plastic_viscosity = 0.5;
  m.viscosity = 2.0;
  m.softening = 1e3;
  m.hardening = 1;
  m.xi = 0.05;
  m.friction_angle = 30;
  EXPECT_LT(jacobian_product_error(scene), 1e-5);
}

INSTANTIATE_TEST_SUITE_P(Plastic, PlasticJacobianCheck,
                         ::testing::Values("metal", "sand", "foam", "plasticine", "snow", "fluid"));

// A step that fails leaves the plastic state (and F) as it was: it is committed only
// when a step is accepted.
TEST(Implicit, RejectedStepLeavesPlasticStateUntouched) {
  SceneDescription scene = test_support::cube_scene(1e5, 2e-2);
  scene.integrator = Integrator::Implicit;
  scene.materials[0].name = "metal";
  scene.materials[0].yield_stress = 200;
  scene.implicit.max_newton = 1;
  scene.implicit.rtol = 1e-12;
  scene.shapes[0].velocity = {0, 0, -2.0};
  SimulationState state(scene);
  randomise_state(state.particles, 7);
  auto plastic_before = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), state.particles.plastic);
  auto f_before = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), state.particles.F);
  auto solver = make_implicit_solver(state);
  const StepOutcome failed = solver->step(0.0, scene.substep_dt);
  ASSERT_FALSE(failed.converged);
  auto plastic_after = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), state.particles.plastic);
  auto f_after = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), state.particles.F);
  for (int p = 0; p < state.particles.count; ++p) {
    ASSERT_EQ(plastic_after(p), plastic_before(p));
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b)
        ASSERT_EQ(f_after(p, a, b), f_before(p, a, b));
  }
  // The same step converged does flow plastically.
  scene.implicit.max_newton = 30;
  scene.implicit.rtol = 1e-6;
  SimulationState fresh(scene);
  randomise_state(fresh.particles, 7);
  auto accepted = make_implicit_solver(fresh);
  ASSERT_TRUE(accepted->step(0.0, scene.substep_dt).converged);
  auto plastic_accepted = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), fresh.particles.plastic);
  double total = 0;
  for (int p = 0; p < fresh.particles.count; ++p)
    total += plastic_accepted(p);
  EXPECT_GT(total, 0);
}

INSTANTIATE_TEST_SUITE_P(Materials, JacobianCheck,
                         ::testing::Values(std::make_tuple(ElasticModel::FixedCorotated, std::string("newmark")),
                                           std::make_tuple(ElasticModel::NeoHookean, std::string("newmark")),
                                           std::make_tuple(ElasticModel::FixedCorotated,
                                                           std::string("velocity"))));

TEST(Implicit, ResidualVanishesForBodyAtRestInEquilibrium) {
  SceneDescription scene = test_support::cube_scene(1e5, 5e-3);
  SimulationState state(scene);
  PhaseTimers timers;
  NewmarkProblem problem(state, timers);
  problem.begin_step(0.0, scene.substep_dt);
  const int n = problem.free_dofs();
  FreeVector x("x", n), g("g", n);
  problem.predictor(x);
  problem.gradient(x, g, false);
  // Scale: the force one node's mass would feel from a 1 mm displacement.
  EXPECT_LT(norm2(g), 1e-12);
  EXPECT_GT(n, 0);
}

namespace {
// One implicit step (dt = 1e-2) of a cube (E = 1e5) stretched by 8 % and falling at
// 0.5 m/s, with the settings `configure` leaves.
StepOutcome stretched_cube_step(const std::function<void(ImplicitSettings&)>& configure) {
  SceneDescription scene = test_support::cube_scene(1e5, 1e-2);
  scene.integrator = Integrator::Implicit;
  configure(scene.implicit);
  scene.shapes[0].velocity = {0, 0, -0.5};
  SimulationState state(scene);
  set_uniform_stretch(state.particles, 1.08);
  auto solver = make_implicit_solver(state);
  return solver->step(0.0, scene.substep_dt);
}
} // namespace

TEST(Implicit, NewtonConvergesQuadraticallyOnElasticStep) {
  const StepOutcome out = stretched_cube_step([](ImplicitSettings& implicit) {
    implicit.forcing = "constant";
    implicit.linear_tolerance = 1e-12;   // exact Newton steps expose the order
    implicit.jacobian_update = "newton"; // no chord steps: a matrix per iterate
    implicit.gmres_max_iters = 1000;
    implicit.rtol = 1e-13;
    implicit.atol = 1e-14;
  });
  ASSERT_TRUE(out.converged) << out.failure;
  const auto& r = out.residual_history;
  ASSERT_GE(r.size(), 4u);
  std::printf("Newton residual history:");
  for (double v : r)
    std::printf(" %.3e", v);
  std::printf("\n");
  // Order estimates log(r_{k+1}/r_k) / log(r_k/r_{k-1}) while above round-off.
  double best_order = 0;
  for (std::size_t k = 1; k + 1 < r.size(); ++k) {
    if (r[k + 1] < 1e-11 * r[0]) break; // round-off floor
    const double order = std::log(r[k + 1] / r[k]) / std::log(r[k] / r[k - 1]);
    std::printf("observed order at iteration %zu: %.2f\n", k, order);
    best_order = std::max(best_order, order);
  }
  EXPECT_GT(best_order, 1.7);
  EXPECT_LT(r.back(), 1e-8 * r.front());
}

// A Newton solve that met its linear tolerance (< 1/2) gives a descent direction
// without a check: the Hessian products a step pays for are the Krylov solver's own
// (its iterations, plus per solve Belos' explicit residuals: the initial and final
// ones for GMRES, the initial one for CG), none for the direction's slope.
TEST(Implicit, NewtonDirectionNeedsNoProductBeyondTheSolves) {
  for (const auto& [krylov, residuals_per_solve] : {std::pair{"gmres", 2}, std::pair{"cg", 1}}) {
    const StepOutcome out = stretched_cube_step([krylov = krylov](ImplicitSettings& implicit) {
      implicit.jacobian_product = "matrix_free";
      implicit.krylov = krylov;
    });
    ASSERT_TRUE(out.converged) << krylov << ": " << out.failure;
    std::printf("%s: %d Newton iterations, %d Krylov iterations, %d Hessian products\n", krylov,
                out.newton_iterations, out.linear_iterations, out.jacobian_products);
    ASSERT_GE(out.newton_iterations, 2);
    EXPECT_EQ(out.conjugate_gradients, std::string(krylov) == "cg");
    EXPECT_EQ(out.steepest_descent_fallbacks, 0);
    EXPECT_EQ(out.jacobian_products, out.linear_iterations + residuals_per_solve * out.newton_iterations)
        << krylov;
  }
}

// With tiny steps both integrators are consistent discretisations of the same
// semi-discrete system: their difference at a fixed time shrinks with dt (first
// order: the explicit step is symplectic Euler).
TEST(Implicit, TinyStepMatchesExplicit) {
  const double t_end = 4e-3;
  std::vector<double> differences;
  double motion = 0;
  for (double dt : {4e-5, 2e-5, 1e-5}) {
    SceneDescription scene = test_support::cube_scene(2e4, dt);
    scene.shapes[0].velocity = {0.2, 0, -0.4};
    scene.gravity = {0, 0, -9.8};
    SimulationState explicit_state(scene), implicit_state(scene);
    set_uniform_stretch(explicit_state.particles, 1.05);
    set_uniform_stretch(implicit_state.particles, 1.05);
    ExplicitSolver explicit_solver(explicit_state);
    auto implicit_solver = make_implicit_solver(implicit_state);
    const std::vector<double> x0 = host_positions(explicit_state.particles);
    const int steps = static_cast<int>(std::lround(t_end / dt));
    for (int n = 0; n < steps; ++n) {
      ASSERT_TRUE(explicit_solver.step(n * dt, dt).converged);
      const StepOutcome out = implicit_solver->step(n * dt, dt);
      ASSERT_TRUE(out.converged) << out.failure;
    }
    const std::vector<double> xe = host_positions(explicit_state.particles),
                              xi = host_positions(implicit_state.particles);
    double diff = 0;
    motion = 0;
    for (std::size_t i = 0; i < xe.size(); ++i) {
      diff = std::max(diff, std::abs(xe[i] - xi[i]));
      motion = std::max(motion, std::abs(xe[i] - x0[i]));
    }
    std::printf("dt = %.0e: max |explicit - implicit| = %.3e (max motion %.3e)\n", dt, diff, motion);
    differences.push_back(diff);
  }
  EXPECT_GT(motion, 1e-3);
  // First order (the explicit step is symplectic Euler; the default recomputed a^n
  // keeps the implicit step consistent): each halving of dt about halves the gap.
  for (std::size_t k = 1; k < differences.size(); ++k) {
    const double order = std::log2(differences[k - 1] / differences[k]);
    std::printf("observed order %.2f\n", order);
    EXPECT_GT(order, 0.8);
  }
  EXPECT_LT(differences.back(), 1e-2 * motion);
}

// The two trial kinematics (F from the Newmark displacement, or from dt grad v^{n+1})
// are discretisations of the same motion: their gap closes as dt -> 0. (With the
// velocity kinematics' history term missing its factor dt, it does not.)
TEST(Implicit, VelocityAndNewmarkKinematicsAgreeAsStepShrinks) {
  const double t_end = 8e-3;
  std::vector<double> differences;
  for (double dt : {8e-4, 4e-4, 2e-4}) {
    std::vector<double> final_positions[2];
    const char* kinematics[2] = {"newmark", "velocity"};
    for (int m = 0; m < 2; ++m) {
      SceneDescription scene = test_support::cube_scene(2e4, dt);
      scene.integrator = Integrator::Implicit;
      scene.shapes[0].velocity = {0.2, 0, -0.4};
      scene.implicit.kinematics = kinematics[m];
      SimulationState state(scene);
      set_uniform_stretch(state.particles, 1.05);
      auto solver = make_implicit_solver(state);
      const int steps = static_cast<int>(std::lround(t_end / dt));
      for (int n = 0; n < steps; ++n) {
        const StepOutcome out = solver->step(n * dt, dt);
        ASSERT_TRUE(out.converged) << kinematics[m] << ": " << out.failure;
      }
      final_positions[m] = host_positions(state.particles);
    }
    double diff = 0;
    for (std::size_t i = 0; i < final_positions[0].size(); ++i)
      diff = std::max(diff, std::abs(final_positions[0][i] - final_positions[1][i]));
    std::printf("dt = %.0e: max |newmark - velocity kinematics| = %.3e\n", dt, diff);
    differences.push_back(diff);
  }
  for (std::size_t k = 1; k < differences.size(); ++k)
    EXPECT_LT(differences[k], 0.7 * differences[k - 1]);
  EXPECT_LT(differences.back(), 1e-4);
}

TEST(Implicit, FreeFallIsExact) {
  SceneDescription scene = test_support::cube_scene(1e4, 1e-2);
  scene.integrator = Integrator::Implicit;
  scene.gravity = {0, 0, -9.8};
  scene.shapes[0].velocity = {0.3, -0.2, 0.5};
  scene.implicit.rtol = 1e-13; // exactness, not the Newton tolerance, is under test
  SimulationState state(scene);
  auto solver = make_implicit_solver(state);
  const std::vector<double> x0 = host_positions(state.particles);
  const int steps = 20;
  for (int n = 0; n < steps; ++n)
    ASSERT_TRUE(solver->step(n * 1e-2, 1e-2).converged);
  const double t = steps * 1e-2, v0[3] = {0.3, -0.2, 0.5}, g[3] = {0, 0, -9.8};
  const std::vector<double> x = host_positions(state.particles);
  double worst = 0;
  for (int i = 0; i < state.particles.count; ++i)
    for (int d = 0; d < 3; ++d)
      worst = std::max(worst, std::abs(x[3 * i + d] - (x0[3 * i + d] + v0[d] * t + 0.5 * g[d] * t * t)));
  EXPECT_LT(worst, 1e-10);
}

// An impulse far shorter than the step, inside it: the step delivers its momentum
// as a velocity jump at the impulse's centroid, so a free body moves exactly as
// x0 + (J / m) (t - centroid). (A force constant over the step, the former
// treatment, places the momentum at the step's middle: 2.5e-3 s late here.)
TEST(Implicit, ImpulseShorterThanStepLandsAtItsCentroid) {
  const double dt = 1e-2, start = 0.013, duration = 1e-4, force[3] = {200, -100, 50};
  SceneDescription scene = test_support::cube_scene(1e4, dt);
  scene.integrator = Integrator::Implicit;
  scene.implicit.rtol = 1e-13;
  BoundaryCondition impulse;
  impulse.kind = BoundaryKind::ParticleImpulse;
  impulse.force = {force[0], force[1], force[2]};
  impulse.start_time = start;
  impulse.duration = duration;
  scene.boundary_conditions = {impulse};
  SimulationState state(scene);
  auto solver = make_implicit_solver(state);
  const std::vector<double> x0 = host_positions(state.particles);
  auto mass = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), state.particles.mass);
  const int steps = 4;
  for (int n = 0; n < steps; ++n)
    ASSERT_TRUE(solver->step(n * dt, dt).converged);
  const double t = steps * dt, centroid = start + 0.5 * duration;
  const std::vector<double> x = host_positions(state.particles);
  auto v = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), state.particles.v);
  double worst_x = 0, worst_v = 0, shift = 0;
  for (int i = 0; i < state.particles.count; ++i)
    for (int d = 0; d < 3; ++d) {
      const double jump = force[d] * duration / mass(i);
      worst_v = std::max(worst_v, std::abs(v(i, d) - jump));
      worst_x = std::max(worst_x, std::abs(x[3 * i + d] - (x0[3 * i + d] + jump * (t - centroid))));
      shift = std::max(shift, std::abs(jump) * 0.5 * dt);
    }
  std::printf("max |v - J/m| = %.2e, max |x - exact| = %.2e (a mid-step impulse: %.2e)\n", worst_v, worst_x,
              shift);
  EXPECT_LT(worst_v, 1e-12);
  EXPECT_LT(worst_x, 1e-12);
  EXPECT_GT(shift, 1e-4); // the test can tell the two treatments apart
}

// Trapezoidal Newmark at 20x the explicit CFL step: the energy of an undamped
// oscillation stays bounded. With the carried a_p (Guilkey & Weiss) it never grows
// (APIC transfers only dissipate); with a^n recomputed from the forces each step
// (the default) it was measured to overshoot by 8 % over 10 periods, a cost of that
// default at large steps, bounded here at 10 %.
TEST(Implicit, EnergyStaysBoundedAtTwentyTimesCfl) {
  for (const char* acceleration : {"carried", "recompute"}) {
    SceneDescription scene = test_support::cube_scene(1e5, 1e-3);
    scene.integrator = Integrator::Implicit;
    scene.implicit.acceleration = acceleration;
    scene.n_grid = 40;
    scene.shapes[0].center = {1.0, 1.0, 1.0};
    scene.shapes[0].half_size = {0.4, 0.4, 0.4};
    scene.shapes[0].particles_per_cell = 1;
    SimulationState state(scene);
    set_uniform_stretch(state.particles, 1.05);
    const double dt = 20.0 * state.cfl_dt(); // explicit MPM is unstable here
    auto solver = make_implicit_solver(state);
    const double e0 = elastic_energy(state.particles, state.materials);
    // The breathing mode of a 0.8 m cube has a period of about 2 L / c.
    const double period = 2 * 0.8 / state.max_wave_speed();
    const int steps = static_cast<int>(std::ceil(10 * period / dt));
    double e_max = 0, e_min = 1e300;
    for (int n = 0; n < steps; ++n) {
      const StepOutcome out = solver->step(n * dt, dt);
      ASSERT_TRUE(out.converged) << out.failure;
      const double e = elastic_energy(state.particles, state.materials) +
                       kinetic_energy(state.particles, scene.shape_function, state.grid.h);
      e_max = std::max(e_max, e);
      e_min = std::min(e_min, e);
    }
    std::printf("%s a^n, dt = %.3e s (20x CFL), %d steps over ~10 periods: energy in [%.4f, %.4f] x E0\n",
                acceleration, dt, steps, e_min / e0, e_max / e0);
    EXPECT_LE(e_max, (std::string(acceleration) == "carried" ? 1.01 : 1.10) * e0) << acceleration;
    EXPECT_GT(e_min, 0.15 * e0); // and is not numerically annihilated
    // The explicit solver cannot take this step at all.
    SimulationState explicit_state(scene);
    set_uniform_stretch(explicit_state.particles, 1.05);
    ExplicitSolver explicit_solver(explicit_state);
    bool exploded = false;
    for (int n = 0; n < steps && !exploded; ++n)
      exploded = !explicit_solver.step(n * dt, dt).converged || max_particle_speed(explicit_state.particles) > 1e3;
    EXPECT_TRUE(exploded);
  }
}

// A cuboid fixes the end-of-step velocity of the nodes it covers. Particles whose
// whole stencil lies inside gather exactly that velocity and a zero APIC C (which
// holds only if every one of their nodes has it). Their displacement follows the
// trapezoidal rule from rest, v (t - dt/2), up to the carried accelerations of
// neighbouring nodes (Newmark's displacement is not prescribed, only v^{n+1}).
TEST(Implicit, DirichletNodesMoveExactlyAsPrescribed) {
  SceneDescription scene = test_support::cube_scene(1e5, 2e-3);
  scene.integrator = Integrator::Implicit;
  scene.n_grid = 40;
  scene.shapes[0].half_size = {0.3, 0.3, 0.3};
  BoundaryCondition cuboid;
  cuboid.kind = BoundaryKind::Cuboid;
  cuboid.point = {1.0, 1.0, 1.2};
  cuboid.size = {0.2, 0.2, 0.2};
  cuboid.velocity = {0.0, 0.3, -0.1};
  scene.boundary_conditions = {cuboid};
  SimulationState state(scene);
  auto solver = make_implicit_solver(state);
  const std::vector<double> x0 = host_positions(state.particles);
  const int steps = 10;
  for (int n = 0; n < steps; ++n)
    ASSERT_TRUE(solver->step(n * 2e-3, 2e-3).converged);
  const std::vector<double> x = host_positions(state.particles);
  auto v = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), state.particles.v);
  auto c = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), state.particles.C);
  auto id = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), state.particles.id);
  int checked = 0;
  const double t = steps * 2e-3, inner = 0.2 - 2.0 * state.grid.h - 0.3 * 0.3 * t;
  for (int q = 0; q < state.particles.count; ++q) {
    const int i = id(q); // host_positions are in input order
    bool deep_inside = true;
    for (int d = 0; d < 3; ++d)
      deep_inside = deep_inside && std::abs(x0[3 * i + d] - cuboid.point[d]) < inner;
    if (!deep_inside) continue;
    ++checked;
    for (int d = 0; d < 3; ++d) {
      EXPECT_NEAR(v(q, d), cuboid.velocity[d], 1e-12);
      for (int e = 0; e < 3; ++e)
        EXPECT_NEAR(c(q, d, e), 0.0, 1e-9);
      EXPECT_NEAR(x[3 * i + d] - x0[3 * i + d], cuboid.velocity[d] * (t - 0.5 * 2e-3), 2e-2 * 0.3 * t);
    }
  }
  EXPECT_GT(checked, 10);
}

// The stiff case explicit MPM cannot take: E = 2e6, rho = 200, h = 0.04 at
// dt = 2e-3 s (20x the 1e-4 s base step), every step converged.
TEST(Implicit, StiffSceneAtTwentyTimesBaseStepConvergesEveryStep) {
  SceneDescription scene;
  scene.name = "stiff";
  scene.n_grid = 50;
  scene.grid_lim = 2.0;
  scene.substep_dt = 2e-3;
  scene.frame_dt = 2e-2;
  scene.frame_num = 3;
  scene.integrator = Integrator::Implicit;
  scene.gravity = {0, 0, -9.8};
  MaterialParams m;
  m.E = 2e6;
  m.nu = 0.4;
  m.density = 200;
  scene.materials = {m};
  ShapeSource body;
  body.center = {1.0, 1.0, 0.6};
  body.half_size = {0.12, 0.12, 0.4};
  scene.shapes = {body};
  BoundaryCondition base;
  base.kind = BoundaryKind::Cuboid;
  base.point = {1.0, 1.0, 0.2};
  base.size = {0.3, 0.3, 0.08};
  BoundaryCondition impulse;
  impulse.kind = BoundaryKind::ParticleImpulse;
  impulse.force = {-2e-3, 0, 0};
  impulse.num_dt = 20;
  scene.boundary_conditions = {base, impulse};
  RunOptions options;
  options.progress = false;
  const RunSummary summary = run_simulation(scene, options);
  EXPECT_FALSE(summary.diverged) << summary.failure;
  EXPECT_EQ(summary.rejected_steps, 0);
  EXPECT_EQ(summary.steps, 30);
  for (const StepRecord& r : summary.records)
    EXPECT_LT(r.residual_ratio, scene.implicit.rtol); // Newton's relative test
  std::printf("stiff scene: %d steps, %lld Newton, %lld GMRES iterations\n", summary.steps, summary.total_newton,
              summary.total_linear);
}

// The paper's finite-difference Jacobian product converges the same k = 20 steps as
// the exact product, with multigrid and with block Jacobi, and lands on the same state.
TEST(Implicit, FiniteDifferenceProductConvergesTwentyTimesBaseStep) {
  std::vector<double> reference;
  for (const char* spec : {"exact:gmg", "fd:gmg", "fd:block_jacobi"}) {
    const std::string s(spec);
    SceneDescription scene = test_support::cube_scene(2e6, 2e-3);
    scene.integrator = Integrator::Implicit;
    scene.n_grid = 40;
    scene.materials[0].density = 200;
    scene.gravity = {0, 0, -9.8};
    scene.shapes[0].velocity = {-0.3, 0, 0.2};
    scene.implicit.jvp = s.substr(0, s.find(':'));
    scene.implicit.preconditioner = s.substr(s.find(':') + 1);
    scene.implicit.rtol = 1e-6; // tight enough that FD and exact agree to 1e-6 m
    SimulationState state(scene);
    set_uniform_stretch(state.particles, 1.02);
    auto solver = make_implicit_solver(state);
    int newton = 0;
    for (int n = 0; n < 5; ++n) {
      const StepOutcome out = solver->step(n * 2e-3, 2e-3);
      ASSERT_TRUE(out.converged) << spec << ": " << out.failure;
      EXPECT_LT(out.residual_ratio, 1e-6) << spec;
      newton += out.newton_iterations;
    }
    const std::vector<double> x = host_positions(state.particles);
    if (reference.empty()) reference = x;
    double diff = 0;
    for (std::size_t i = 0; i < x.size(); ++i)
      diff = std::max(diff, std::abs(x[i] - reference[i]));
    std::printf("%s: %d Newton iterations in 5 steps, max |x - x_exact| = %.2e\n", spec, newton, diff);
    EXPECT_LT(diff, 1e-6) << spec;
    EXPECT_LE(newton, 5 * 6) << spec;
  }
}

// A solve that cannot converge is rejected, halved and retried; nothing is lost.
TEST(Implicit, FailedStepIsRejectedAndRetriedWithSmallerStep) {
  SceneDescription scene = test_support::cube_scene(1e5, 2e-2);
  scene.integrator = Integrator::Implicit;
  scene.frame_dt = 2e-2;
  scene.frame_num = 2;
  scene.implicit.max_newton = 2; // too few for the big first step
  scene.implicit.rtol = 1e-10;
  scene.shapes[0].velocity = {0, 0, -2.0};
  scene.gravity = {0, 0, -9.8};
  BoundaryCondition floor;
  floor.kind = BoundaryKind::BoundingBox;
  floor.layer_cells = 3;
  scene.boundary_conditions = {floor};
  scene.shapes[0].center = {1.0, 1.0, 0.55};
  RunOptions options;
  options.progress = false;
  const RunSummary summary = run_simulation(scene, options);
  EXPECT_FALSE(summary.diverged) << summary.failure;
  EXPECT_GT(summary.rejected_steps, 0);
  EXPECT_LT(summary.min_dt, scene.substep_dt);
  EXPECT_NEAR(summary.simulated_time, 0.04, 1e-12);
  std::printf("rejected %d steps, min dt %.3e\n", summary.rejected_steps, summary.min_dt);
}

// The assembled tangent (for Ifpack2) equals the matrix-free Hessian product, in
// both layouts, on a body with several particles per cell and some fixed DOFs.
namespace {
// The assembled tangent's product against the matrix-free one (relative error) and its
// largest asymmetry (relative to its largest entry), on a random state of `scene`'s
// particles, with some fixed DOFs inside the body; both from the SPD-projected
// tangents or both from the exact ones.
std::pair<double, double> assembled_against_matrix_free(SceneDescription scene, bool projected) {
  BoundaryCondition slip;
  slip.kind = BoundaryKind::Cuboid; // some fixed DOFs inside the body
  slip.point = {1.0, 1.0, 1.1};
  slip.size = {0.3, 0.3, 0.05};
  BoundaryCondition wall; // fixes single components (the normal one) on the nodes it holds
  wall.kind = BoundaryKind::SurfaceCollider;
  wall.surface = SurfaceType::Slip;
  wall.point = {1.0, 1.0, 1.1};
  wall.normal = {0, 0, 1};
  scene.boundary_conditions = {slip, wall};
  scene.implicit.project_spd = projected; // the product's tangents: compare like with like
  SimulationState state(scene);
  randomise_state(state.particles, 5);
  PhaseTimers timers;
  NewmarkProblem problem(state, timers);
  problem.begin_step(0.0, scene.substep_dt);
  const int n = problem.free_dofs();
  FreeVector x("x", n), p("p", n), y("y", n);
  problem.predictor(x);
  std::mt19937 rng(4);
  std::normal_distribution<double> normal(0, 1);
  for (int i = 0; i < n; ++i)
    p(i) = normal(rng);
  problem.setup_jacobian(x, "none");
  problem.apply_jacobian(p, y);
  const TangentPattern pattern = problem.tangent_pattern();
  DeviceView<double*> values("values", pattern.nonzeros);
  problem.assemble(pattern, values, projected);
  double err = 0, ref = 0, asym = 0;
  std::vector<std::map<int, double>> rows(n);
  for (int r = 0; r < n; ++r) {
    double s = 0;
    for (std::size_t k = pattern.row_offsets(r); k < pattern.row_offsets(r + 1); ++k) {
      s += values(k) * p(pattern.columns(k));
      rows[r][pattern.columns(k)] = values(k);
      if (k > pattern.row_offsets(r)) {
        EXPECT_LT(pattern.columns(k - 1), pattern.columns(k)); // sorted
      }
    }
    err += (s - y(r)) * (s - y(r));
    ref += y(r) * y(r);
  }
  double largest = 0;
  for (int r = 0; r < n; ++r)
    for (const auto& [c, v] : rows[r]) {
      asym = std::max(asym, std::abs(v - rows[c][r]));
      largest = std::max(largest, std::abs(v));
    }
  asym /= largest; // relative to the largest entry: round-off, not tiny cancelled entries
  std::printf("assembled vs matrix-free: relative error %.3e, %zu nonzeros, max asymmetry / max entry %.2e\n",
              std::sqrt(err / ref), pattern.nonzeros, asym);
  // Our kernel (the one-rank assembled product) on the CSR values and on the
  // interleaved ones (assembled in that order; its 3 x 3 block path where a node's
  // column nodes are all free, the general one elsewhere) is the row-by-row CSR product.
  const TangentPattern interleaved = problem.tangent_pattern(MatrixLayout::FreeDofs, true);
  EXPECT_EQ(interleaved.nonzeros, pattern.nonzeros);
  DeviceView<double*> interleaved_values("interleaved_values", interleaved.nonzeros);
  problem.assemble(interleaved, interleaved_values, projected);
  int with_triples = 0;
  for (int fi = 0; fi < problem.free_nodes(); ++fi)
    with_triples += interleaved.column_triples(fi);
  EXPECT_GT(with_triples, 0);
  EXPECT_LT(with_triples, problem.free_nodes()); // the wall's nodes and their neighbours
  FreeVector y_csr_kernel("y_csr_kernel", n), y_interleaved("y_interleaved", n);
  problem.apply_tangent_matrix(pattern, values, p, y_csr_kernel);
  problem.apply_tangent_matrix(interleaved, interleaved_values, p, y_interleaved);
  double csr_kernel_err = 0, interleaved_err = 0;
  for (int r = 0; r < n; ++r) {
    double s = 0;
    for (std::size_t k = pattern.row_offsets(r); k < pattern.row_offsets(r + 1); ++k)
      s += values(k) * p(pattern.columns(k));
    csr_kernel_err += (y_csr_kernel(r) - s) * (y_csr_kernel(r) - s);
    interleaved_err += (y_interleaved(r) - s) * (y_interleaved(r) - s);
  }
  std::printf("kernel vs row-by-row CSR product: relative error %.3e (CSR values), %.3e (interleaved, %d of %d "
              "nodes by 3 x 3 blocks)\n",
              std::sqrt(csr_kernel_err / ref), std::sqrt(interleaved_err / ref), with_triples,
              problem.free_nodes());
  EXPECT_LT(std::sqrt(csr_kernel_err / ref), 1e-14);
  EXPECT_LT(std::sqrt(interleaved_err / ref), 1e-14);
  // The node-block layout (multigrid's) gives the same product on the free DOFs.
  const TangentPattern block_pattern = problem.tangent_pattern(MatrixLayout::NodeBlocks);
  DeviceView<double*> block_values("block_values", block_pattern.nonzeros);
  problem.assemble(block_pattern, block_values, projected);
  const int blocks = 3 * problem.free_nodes();
  EXPECT_LT(n, blocks); // some nodes with both free and fixed components
  FreeVector p_blocks("p_blocks", blocks), y_blocks("y_blocks", blocks), y_back("y_back", n);
  problem.to_node_blocks(p, p_blocks);
  for (int r = 0; r < blocks; ++r) {
    double s = 0;
    for (std::size_t k = block_pattern.row_offsets(r); k < block_pattern.row_offsets(r + 1); ++k)
      s += block_values(k) * p_blocks(block_pattern.columns(k));
    y_blocks(r) = s;
  }
  problem.from_node_blocks(y_blocks, y_back);
  double block_err = 0;
  for (int r = 0; r < n; ++r)
    block_err += (y_back(r) - y(r)) * (y_back(r) - y(r));
  std::printf("node blocks vs matrix-free: relative error %.3e\n", std::sqrt(block_err / ref));
  EXPECT_LT(std::sqrt(block_err / ref), 1e-12);
  // Block Jacobi read from the assembled matrix (the exact tangent's: the same
  // tangents the particle pass uses) is the particle pass' one.
  problem.setup_jacobian(x, "block_jacobi");
  FreeVector from_particles("from_particles", n), from_matrix("from_matrix", n);
  problem.apply_diagonal_preconditioner("block_jacobi", p, from_particles);
  DeviceView<double*> exact_values("exact_values", pattern.nonzeros);
  problem.assemble(pattern, exact_values, false);
  DeviceView<double*> exact_interleaved("exact_interleaved", interleaved.nonzeros);
  problem.assemble(interleaved, exact_interleaved, false);
  for (const auto& [matrix_pattern, matrix_values] :
       {std::pair{&pattern, exact_values}, std::pair{&interleaved, exact_interleaved}}) {
    problem.block_diagonal_from_tangent(*matrix_pattern, matrix_values);
    problem.apply_diagonal_preconditioner("block_jacobi", p, from_matrix);
    double diagonal_err = 0, diagonal_ref = 0;
    for (int r = 0; r < n; ++r) {
      diagonal_err += (from_matrix(r) - from_particles(r)) * (from_matrix(r) - from_particles(r));
      diagonal_ref += from_particles(r) * from_particles(r);
    }
    std::printf("block Jacobi from the %s matrix vs from the particles: relative error %.3e\n",
                matrix_pattern->interleaved ? "interleaved" : "CSR", std::sqrt(diagonal_err / diagonal_ref));
    EXPECT_GT(diagonal_ref, 0.0);
    EXPECT_LT(std::sqrt(diagonal_err / diagonal_ref), 1e-12);
  }
  // Patch Jacobi from the interleaved exact matrix: the mean of two partitions' patch
  // solves (2 x 2 x 2 nodes grouped by (ijk + shift) / 2, shift 0 and 1), against
  // dense solves of the same blocks of the row-by-row CSR matrix.
  problem.patch_inverses_from_tangent(interleaved, exact_interleaved, true);
  FreeVector from_patches("from_patches", n);
  problem.apply_diagonal_preconditioner("patch_jacobi", p, from_patches);
  const auto ijk = problem.free_node_coordinates();
  const auto fixed = problem.fixed_components();
  std::vector<std::vector<int>> node_dofs(ijk.size());
  for (std::size_t fi = 0, d = 0; fi < ijk.size(); ++fi)
    for (int a = 0; a < 3; ++a)
      if (!fixed[3 * fi + a]) node_dofs[fi].push_back(static_cast<int>(d++));
  std::vector<double> expected(n, 0.0);
  int largest_patch = 0;
  for (int shift = 0; shift < 2; ++shift) {
    std::map<std::array<int, 3>, std::vector<int>> patches;
    for (std::size_t fi = 0; fi < ijk.size(); ++fi) {
      std::vector<int>& dofs =
          patches[{(ijk[fi][0] + shift) / 2, (ijk[fi][1] + shift) / 2, (ijk[fi][2] + shift) / 2}];
      dofs.insert(dofs.end(), node_dofs[fi].begin(), node_dofs[fi].end());
    }
    for (const auto& [key, dofs] : patches) {
      const int size = static_cast<int>(dofs.size());
      largest_patch = std::max(largest_patch, size);
      // Gaussian elimination with partial pivoting on [block | p].
      std::vector<std::vector<double>> m(size, std::vector<double>(size + 1, 0.0));
      for (int i = 0; i < size; ++i) {
        for (std::size_t k = pattern.row_offsets(dofs[i]); k < pattern.row_offsets(dofs[i] + 1); ++k)
          for (int j = 0; j < size; ++j)
            if (pattern.columns(k) == dofs[j]) m[i][j] = exact_values(k);
        m[i][size] = p(dofs[i]);
      }
      for (int c = 0; c < size; ++c) {
        int best = c;
        for (int r = c + 1; r < size; ++r)
          if (std::abs(m[r][c]) > std::abs(m[best][c])) best = r;
        std::swap(m[c], m[best]);
        for (int r = c + 1; r < size; ++r) {
          const double f = m[r][c] / m[c][c];
          for (int j = c; j <= size; ++j)
            m[r][j] -= f * m[c][j];
        }
      }
      for (int r = size - 1; r >= 0; --r) {
        double v = m[r][size];
        for (int j = r + 1; j < size; ++j)
          v -= m[r][j] * m[j][size];
        m[r][size] = v / m[r][r];
        expected[dofs[r]] += 0.5 * m[r][size];
      }
    }
  }
  double patch_err = 0, patch_ref = 0;
  for (int r = 0; r < n; ++r) {
    patch_err += (from_patches(r) - expected[r]) * (from_patches(r) - expected[r]);
    patch_ref += expected[r] * expected[r];
  }
  std::printf("patch Jacobi vs dense patch solves: relative error %.3e (largest patch %d DOFs)\n",
              std::sqrt(patch_err / patch_ref), largest_patch);
  EXPECT_EQ(largest_patch, 24);
  EXPECT_GT(patch_ref, 0.0);
  EXPECT_LT(std::sqrt(patch_err / patch_ref), 1e-10);
  return {std::sqrt(err / ref), asym};
}
} // namespace

TEST(Implicit, AssembledTangentMatchesMatrixFreeProduct) {
  for (ShapeFunction shape : {ShapeFunction::QuadraticBSpline, ShapeFunction::CubicBSpline})
    for (bool projected : {true, false}) {
      SceneDescription scene = test_support::cube_scene(1e5, 2e-3);
      scene.shape_function = shape;
      scene.gravity = {0, 0, -9.8};
      scene.shapes[0].half_size = {0.12, 0.12, 0.12};
      const auto [error, asymmetry] = assembled_against_matrix_free(scene, projected);
      EXPECT_LT(error, 1e-12);
      EXPECT_LT(asymmetry, 1e-10); // H of a hyperelastic material is symmetric
    }
}

// A plastic return map's tangent need not be symmetric: the assembly (summed per
// stencil base, 8 particles per base here) must not transpose any block.
TEST(Implicit, AssembledNonSymmetricTangentMatchesMatrixFreeProduct) {
  SceneDescription scene = test_support::cube_scene(1e5, 2e-3);
  scene.materials[0].name = "sand";
  scene.shapes[0].half_size = {0.12, 0.12, 0.12};
  const auto [error, asymmetry] = assembled_against_matrix_free(scene, false);
  EXPECT_LT(error, 1e-12);
  EXPECT_GT(asymmetry, 1e-5); // the test sees a non-symmetric tangent (round-off: 1e-19)
  // Its SPD projection is symmetric again (the assembly sums half the blocks then).
  const auto [projected_error, projected_asymmetry] = assembled_against_matrix_free(scene, true);
  EXPECT_LT(projected_error, 1e-12);
  EXPECT_LT(projected_asymmetry, 1e-10);
}

// A raw ParameterList file reaches Belos: capping GMRES at one iteration per solve
// shows in the telemetry. A broken file is reported naming the key.
TEST(Implicit, ParameterFilePassesThroughToBelos) {
  const std::string path = "implicit_overrides.xml";
  {
    std::ofstream xml(path);
    xml << "<ParameterList name=\"overrides\">\n"
           "  <ParameterList name=\"Belos\">\n"
           "    <Parameter name=\"Maximum Iterations\" type=\"int\" value=\"1\"/>\n"
           "  </ParameterList>\n"
           "</ParameterList>\n";
  }
  SceneDescription scene = test_support::cube_scene(1e5, 1e-2);
  scene.integrator = Integrator::Implicit;
  scene.implicit.parameter_file = path;
  scene.implicit.max_newton = 60;
  scene.shapes[0].velocity = {0, 0, -0.5};
  SimulationState state(scene);
  set_uniform_stretch(state.particles, 1.05);
  auto solver = make_implicit_solver(state);
  const StepOutcome out = solver->step(0.0, scene.substep_dt);
  EXPECT_GT(out.newton_iterations, 0);
  EXPECT_LE(out.linear_iterations, out.newton_iterations);

  std::ofstream(path) << "<ParameterList name=\"broken\"><Parameter name=";
  SimulationState other(scene);
  try {
    make_implicit_solver(other);
    FAIL() << "a malformed parameter file was accepted";
  } catch (const SceneError& e) {
    EXPECT_EQ(e.key, "implicit.parameter_file");
  }
}

// enforce_particle_translation: the selected particles move with the prescribed
// velocity in both integrators (the implicit one makes their nodes Dirichlet).
TEST(Implicit, PrescribedParticleTranslationInBothIntegrators) {
  for (Integrator integrator : {Integrator::Explicit, Integrator::Implicit}) {
    SceneDescription scene = test_support::cube_scene(1e4, 1e-3);
    scene.integrator = integrator;
    scene.n_grid = 40;
    scene.shapes[0].half_size = {0.3, 0.15, 0.15};
    BoundaryCondition pull;
    pull.kind = BoundaryKind::EnforceParticleTranslation;
    pull.point = {1.2, 1.0, 1.2};
    pull.size = {0.1, 0.2, 0.2};
    pull.velocity = {0.2, 0.0, 0.0};
    scene.boundary_conditions = {pull};
    SimulationState state(scene);
    auto solver = integrator == Integrator::Implicit ? make_implicit_solver(state)
                                                     : std::unique_ptr<TimeIntegrator>(new ExplicitSolver(state));
    const std::vector<double> x0 = host_positions(state.particles);
    for (int n = 0; n < 50; ++n)
      ASSERT_TRUE(solver->step(n * 1e-3, 1e-3).converged);
    const std::vector<double> x = host_positions(state.particles);
    double pulled = 0, far = 0;
    int n_pulled = 0, n_far = 0;
    for (int i = 0; i < state.particles.count; ++i) {
      const double dx = x[3 * i] - x0[3 * i];
      if (std::abs(x0[3 * i] - 1.25) < 0.03) {
        pulled += dx;
        ++n_pulled;
      }
      if (x0[3 * i] < 0.75) {
        far += dx;
        ++n_far;
      }
    }
    ASSERT_GT(n_pulled, 0);
    ASSERT_GT(n_far, 0);
    // The held end moves 0.2 m/s x 0.05 s = 1 cm; the free end lags behind.
    EXPECT_NEAR(pulled / n_pulled, 0.01, 1.5e-3) << (integrator == Integrator::Implicit ? "implicit" : "explicit");
    EXPECT_LT(far / n_far, 0.8 * pulled / n_pulled);
  }
}

// At one particle per cell the particles sit at cell centres, where a quadratic
// B-spline's weight on the node 1.5 cells away is zero up to round-off: those nodes
// must not become free DOFs (no mass, no stiffness). The box spans 8 x 8 x 6 cells,
// so exactly its 9 x 9 x 7 cell corners are free, 3 components each.
TEST(Implicit, RoundOffWeightsMakeNoFreeNodes) {
  SceneDescription scene = test_support::cube_scene(2e6, 1e-3);
  scene.integrator = Integrator::Implicit;
  scene.n_grid = 50; // h = 0.04
  scene.gravity = {0, 0, -9.8};
  scene.shapes[0].center = {1.0, 1.0, 1.0};
  scene.shapes[0].half_size = {0.16, 0.16, 0.12};
  scene.shapes[0].particles_per_cell = 1;
  SimulationState state(scene);
  ASSERT_EQ(state.particles.count, 8 * 8 * 6);
  auto solver = make_implicit_solver(state);
  const StepOutcome out = solver->step(0, 1e-3);
  ASSERT_TRUE(out.converged) << out.failure;
  EXPECT_EQ(out.unknowns, 3 * 9 * 9 * 7);
}

namespace {
// Steps (dt = 1e-2) of a falling cube scaled by `stretch`, solved with the given
// implicit settings: each step's outcome and the end positions.
struct CubeRun {
  std::vector<StepOutcome> steps;
  std::vector<double> x;
};
CubeRun scaled_cube_run(double E, double stretch, int steps,
                        const std::function<void(SceneDescription&)>& configure) {
  SceneDescription scene = test_support::cube_scene(E, 1e-2);
  scene.integrator = Integrator::Implicit;
  scene.shapes[0].velocity = {0, 0, -0.5};
  scene.implicit.rtol = 1e-8; // two Krylov methods land on the same state to ~1e-8 of its motion
  configure(scene);
  SimulationState state(scene);
  set_uniform_stretch(state.particles, stretch);
  auto solver = make_implicit_solver(state);
  CubeRun run;
  for (int n = 0; n < steps; ++n)
    run.steps.push_back(solver->step(n * 1e-2, 1e-2));
  run.x = host_positions(state.particles);
  return run;
}

double max_difference(const std::vector<double>& a, const std::vector<double>& b) {
  double d = 0;
  for (std::size_t i = 0; i < a.size(); ++i)
    d = std::max(d, std::abs(a[i] - b[i]));
  return d;
}
} // namespace

// An elastic step has a potential and block Jacobi is symmetric: `krylov: auto` takes
// conjugate gradients, which converge the same Newton steps to the same state as GMRES.
TEST(Implicit, ConjugateGradientsSolveSymmetricStepsLikeGmres) {
  std::map<std::string, CubeRun> runs;
  for (const char* krylov : {"gmres", "auto"})
    runs[krylov] = scaled_cube_run(1e5, 1.05, 3, [&](SceneDescription& s) { s.implicit.krylov = krylov; });
  for (const auto& [krylov, run] : runs)
    for (const StepOutcome& out : run.steps) {
      ASSERT_TRUE(out.converged) << krylov << ": " << out.failure;
      EXPECT_EQ(out.conjugate_gradients, krylov == "auto") << krylov;
      EXPECT_EQ(out.krylov_fallbacks, 0) << krylov;
      EXPECT_LT(out.newton_iterations, 8) << krylov;
    }
  const double difference = max_difference(runs["gmres"].x, runs["auto"].x);
  std::printf("max |x_cg - x_gmres| after 3 steps = %.2e m\n", difference);
  EXPECT_LT(difference, 1e-8);
}

// No potential (plastic flow), no exact product (finite differences) or a
// non-symmetric preconditioner (gmg's post-smoothed V-cycle): `auto` keeps GMRES;
// `krylov: cg` forces CG even so.
TEST(Implicit, AutoKrylovKeepsGmresWithoutSymmetry) {
  const std::vector<std::pair<std::string, std::function<void(SceneDescription&)>>> cases = {
      {"sand", [](SceneDescription& s) { s.materials[0].name = "sand"; }},
      {"fd product", [](SceneDescription& s) { s.implicit.jvp = "fd"; }},
      {"gmg", [](SceneDescription& s) { s.implicit.preconditioner = "gmg"; }},
      {"ilu", [](SceneDescription& s) { s.implicit.preconditioner = "ilu"; }},
  };
  for (const auto& [name, configure] : cases) {
    const CubeRun run = scaled_cube_run(1e5, 1.05, 1, configure);
    ASSERT_TRUE(run.steps[0].converged) << name << ": " << run.steps[0].failure;
    EXPECT_FALSE(run.steps[0].conjugate_gradients) << name;
  }
  const CubeRun forced = scaled_cube_run(1e5, 1.05, 1, [](SceneDescription& s) {
    s.implicit.preconditioner = "gmg";
    s.implicit.krylov = "cg";
  });
  EXPECT_TRUE(forced.steps[0].conjugate_gradients);
}

// A cube compressed to 60 % at E = 1e7: the Newton matrix is indefinite in some
// iterations, CG meets a non-positive curvature, and GMRES re-solves that system; the
// step converges to the state GMRES alone reaches.
TEST(Implicit, ConjugateGradientBreakdownFallsBackToGmres) {
  std::map<std::string, CubeRun> runs;
  for (const char* krylov : {"gmres", "cg"})
    runs[krylov] = scaled_cube_run(1e7, 0.6, 1, [&](SceneDescription& s) { s.implicit.krylov = krylov; });
  const StepOutcome& cg = runs["cg"].steps[0];
  ASSERT_TRUE(runs["gmres"].steps[0].converged) << runs["gmres"].steps[0].failure;
  ASSERT_TRUE(cg.converged) << cg.failure;
  std::printf("CG: %d Newton iterations, %d Krylov iterations, %d fallbacks to GMRES\n", cg.newton_iterations,
              cg.linear_iterations, cg.krylov_fallbacks);
  EXPECT_TRUE(cg.conjugate_gradients);
  EXPECT_GE(cg.krylov_fallbacks, 1);
  EXPECT_LT(cg.residual_ratio, 1e-8);
  const double difference = max_difference(runs["gmres"].x, runs["cg"].x);
  std::printf("max |x_cg - x_gmres| = %.2e m\n", difference);
  EXPECT_LT(difference, 1e-7);
}

// Chord steps (`jacobian_update: converging`): once Newton converges fast, later
// iterates keep an earlier matrix; with the matrix-free product the predictor's is
// always replaced, with the assembled one (a build is an assembly) the predictor's may
// serve too. The steps converge to the state that rebuilding at every iterate reaches,
// with fewer builds. `auto` takes them where the step has a potential (elastic), and
// rebuilds at every iterate for a plastic material.
TEST(Implicit, ChordStepsReachTheNewtonSolution) {
  for (const char* product : {"matrix_free", "assembled"}) {
    const bool assembled = std::string(product) == "assembled";
    std::map<std::string, CubeRun> runs;
    for (const char* update : {"newton", "converging", "auto"})
      runs[update] = scaled_cube_run(1e5, 1.05, 3, [&](SceneDescription& s) {
        s.implicit.jacobian_update = update;
        s.implicit.jacobian_product = product;
      });
    int kept = 0, predictor_kept = 0;
    for (const auto& [update, run] : runs)
      for (const StepOutcome& out : run.steps) {
        ASSERT_TRUE(out.converged) << product << ", " << update << ": " << out.failure;
        EXPECT_LT(out.residual_ratio, 1e-8) << update;
        if (update == "newton") {
          EXPECT_EQ(out.jacobian_builds, out.newton_iterations);
          continue;
        }
        EXPECT_GE(out.jacobian_builds, std::min(assembled ? 1 : 2, out.newton_iterations)) << update;
        EXPECT_LE(out.jacobian_builds, out.newton_iterations) << update;
        kept += out.newton_iterations - out.jacobian_builds;
        predictor_kept += out.newton_iterations >= 2 && out.jacobian_builds == 1;
        std::printf("%s, %s: %d Newton iterations, %d matrices built\n", product, update.c_str(),
                    out.newton_iterations, out.jacobian_builds);
      }
    EXPECT_GT(kept, 0) << product; // the test sees chord steps
    if (assembled) {
      EXPECT_GT(predictor_kept, 0); // and, assembled, the predictor's matrix kept
    }
    for (int n = 0; n < 3; ++n)
      EXPECT_EQ(runs["auto"].steps[n].jacobian_builds, runs["converging"].steps[n].jacobian_builds);
    const double difference = max_difference(runs["newton"].x, runs["converging"].x);
    std::printf("%s: max |x_chord - x_newton| after 3 steps = %.2e m\n", product, difference);
    EXPECT_LT(difference, 1e-8) << product;
  }

  const CubeRun sand = scaled_cube_run(1e5, 1.05, 2, [](SceneDescription& s) { s.materials[0].name = "sand"; });
  for (const StepOutcome& out : sand.steps) {
    ASSERT_TRUE(out.converged) << out.failure;
    EXPECT_EQ(out.jacobian_builds, out.newton_iterations);
  }
}

// Patch Jacobi (2 x 2 x 2 node patches, two staggered partitions) solves the couplings
// between neighbouring nodes that block Jacobi leaves to CG: the same steps to the same
// state in fewer iterations. It reads the assembled exact tangent, so the
// finite-difference product is refused.
TEST(Implicit, PatchJacobiTakesFewerIterationsThanBlockJacobi) {
  std::map<std::string, CubeRun> runs;
  std::map<std::string, int> krylov;
  for (const char* preconditioner : {"block_jacobi", "patch_jacobi"}) {
    runs[preconditioner] = scaled_cube_run(1e6, 1.05, 3, [&](SceneDescription& s) {
      s.implicit.preconditioner = preconditioner;
      s.implicit.jacobian_product = "assembled";
      // A stretched cube's exact tangent is indefinite along some directions (CG would
      // meet them with either preconditioner): the SPD-projected one compares the two.
      s.implicit.project_spd = true;
    });
    for (const StepOutcome& out : runs[preconditioner].steps) {
      ASSERT_TRUE(out.converged) << preconditioner << ": " << out.failure;
      EXPECT_EQ(out.krylov_fallbacks, 0) << preconditioner; // CG throughout
      krylov[preconditioner] += out.linear_iterations;
    }
  }
  const double difference = max_difference(runs["block_jacobi"].x, runs["patch_jacobi"].x);
  std::printf("CG iterations in 3 steps: block Jacobi %d, patch Jacobi %d; max |x difference| = %.2e m\n",
              krylov["block_jacobi"], krylov["patch_jacobi"], difference);
  EXPECT_LT(krylov["patch_jacobi"], 0.85 * krylov["block_jacobi"]);
  EXPECT_LT(difference, 1e-8);

  SceneDescription scene = test_support::cube_scene(1e5, 1e-2);
  scene.integrator = Integrator::Implicit;
  scene.implicit.preconditioner = "patch_jacobi";
  scene.implicit.jvp = "fd";
  SimulationState state(scene);
  EXPECT_THROW(make_implicit_solver(state), std::invalid_argument);
}

// Eisenstat-Walker's safeguard: near convergence a linear solve stops at the residual
// that leaves |G| at a fraction of the Newton tolerance, so the same Newton iterations
// take fewer Krylov iterations and end within that tolerance of the unsafeguarded
// solution.
TEST(Implicit, ForcingSafeguardSavesKrylovIterationsOnly) {
  std::map<double, CubeRun> runs;
  for (double safeguard : {0.0, 0.5})
    runs[safeguard] = scaled_cube_run(1e6, 1.05, 3, [&](SceneDescription& s) {
      s.implicit.rtol = 1e-6;
      s.implicit.forcing_safeguard = safeguard;
    });
  int newton[2] = {0, 0}, krylov[2] = {0, 0};
  for (int i = 0; i < 2; ++i)
    for (const StepOutcome& out : runs[i == 0 ? 0.0 : 0.5].steps) {
      ASSERT_TRUE(out.converged) << out.failure;
      EXPECT_LT(out.residual_ratio, 1e-6);
      newton[i] += out.newton_iterations;
      krylov[i] += out.linear_iterations;
    }
  std::printf("safeguard off: %d Newton, %d Krylov; 0.5: %d Newton, %d Krylov\n", newton[0], krylov[0], newton[1],
              krylov[1]);
  EXPECT_EQ(newton[1], newton[0]);
  EXPECT_LT(krylov[1], krylov[0]);
  const double difference = max_difference(runs[0.0].x, runs[0.5].x);
  std::printf("max |x_safeguard - x_off| after 3 steps = %.2e m\n", difference);
  EXPECT_LT(difference, 1e-6);
}

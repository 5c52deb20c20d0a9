// Whole runs of the plastic materials: every material runs in both integrators, and
// a sand column collapses, comes to rest and runs out farther the taller it is.
#include "kernels/transfers.hpp"
#include "solvers/integrator_factory.hpp"
#include "solvers/simulation_state.hpp"
#include "test/test_helpers.hpp"
#include <cmath>
#include <gtest/gtest.h>

using namespace ipg;

namespace {

// The farthest particle from the column's axis (x = y = 1) in x.
double runout(const Particles& particles) {
  auto x = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), particles.x);
  double r = 0;
  for (int p = 0; p < particles.count; ++p)
    r = std::max(r, std::abs(x(p, 0) - 1.0));
  return r;
}

struct Collapse {
  double runout = 0, peak_kinetic = 0, final_kinetic = 0;
  bool ok = true;
};

// A sand column of half-width 0.1 m and the given height on a sticky floor at z = 0.2.
Collapse collapse(Integrator integrator, double height, double duration) {
  SceneDescription scene = test_support::cube_scene(3.5e5, integrator == Integrator::Implicit ? 5e-3 : 5e-4);
  scene.integrator = integrator;
  scene.n_grid = 40;
  scene.gravity = {0, 0, -9.8};
  scene.materials[0].name = "sand";
  scene.materials[0].nu = 0.3;
  scene.materials[0].density = 1600;
  scene.materials[0].friction_angle = 30;
  scene.shapes[0].center = {1.0, 1.0, 0.2 + 0.5 * height + 1e-3};
  scene.shapes[0].half_size = {0.1, 0.1, 0.5 * height};
  BoundaryCondition floor;
  floor.kind = BoundaryKind::SurfaceCollider;
  floor.point = {1, 1, 0.2};
  floor.normal = {0, 0, 1};
  floor.surface = SurfaceType::Sticky;
  scene.boundary_conditions = {floor};
  SimulationState state(scene);
  auto solver = make_integrator(state);
  Collapse c;
  const double dt = scene.substep_dt;
  for (double t = 0; t < duration - 1e-12; t += dt) {
    if (!solver->step(t, dt).converged) {
      c.ok = false;
      return c;
    }
    c.peak_kinetic = std::max(c.peak_kinetic, kinetic_energy(state.particles, scene.shape_function, scene.h()));
  }
  c.final_kinetic = kinetic_energy(state.particles, scene.shape_function, scene.h());
  c.runout = runout(state.particles);
  return c;
}

class BothIntegrators : public ::testing::TestWithParam<Integrator> {};

} // namespace

TEST_P(BothIntegrators, SandColumnCollapsesStopsAndRunsOutWithItsAspectRatio) {
  const Collapse low = collapse(GetParam(), 0.2, 1.0), tall = collapse(GetParam(), 0.5, 1.0);
  ASSERT_TRUE(low.ok && tall.ok);
  std::printf(
      "aspect 1: runout %.3f m, kinetic energy %.2e -> %.2e J; aspect 2.5: runout %.3f m, %.2e -> %.2e J\n",
      low.runout, low.peak_kinetic, low.final_kinetic, tall.runout, tall.peak_kinetic, tall.final_kinetic);
  EXPECT_GT(low.runout, 0.1 + 0.03); // it spread beyond its base
  EXPECT_GT(tall.runout, low.runout + 0.05);
  EXPECT_LT(low.final_kinetic, 0.02 * low.peak_kinetic); // and came to rest
  EXPECT_LT(tall.final_kinetic, 0.02 * tall.peak_kinetic);
}

// Every PhysGaussian material, a box dropped on a sticky floor: finite, every step
// converged, plastic state where the material has one.
TEST_P(BothIntegrators, EveryMaterialRuns) {
  for (const char* name : {"jelly", "metal", "sand", "foam", "plasticine", "snow", "fluid"}) {
    SceneDescription scene = test_support::cube_scene(2e5, GetParam() == Integrator::Implicit ? 2e-3 : 2e-4);
    scene.integrator = GetParam();
    scene.gravity = {0, 0, -9.8};
    scene.materials[0].name = name;
    scene.materials[0].yield_stress = 2e3;
    scene.materials[0].plastic_viscosity = 10;
    scene.materials[0].softening = 1e4;
    scene.materials[0].xi = 5;
    scene.shapes[0].velocity = {0, 0, -1};
    scene.shapes[0].center = {1.0, 1.0, 0.65};
    BoundaryCondition floor;
    floor.kind = BoundaryKind::SurfaceCollider;
    floor.point = {1, 1, 0.4};
    floor.normal = {0, 0, 1};
    scene.boundary_conditions = {floor};
    SimulationState state(scene);
    auto solver = make_integrator(state);
    bool ok = true;
    int newton = 0, steps = 0;
    for (double t = 0; t < 0.1 - 1e-12 && ok; t += scene.substep_dt, ++steps) {
      const StepOutcome o = solver->step(t, scene.substep_dt);
      ok = o.converged;
      newton += o.newton_iterations;
      if (!ok) std::printf("%s: step at t = %.3f failed: %s\n", name, t, o.failure.c_str());
    }
    EXPECT_TRUE(ok) << name;
    auto x = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), state.particles.x);
    bool finite = true;
    for (int p = 0; p < state.particles.count; ++p)
      finite = finite && std::isfinite(x(p, 0) + x(p, 1) + x(p, 2));
    EXPECT_TRUE(finite) << name;
    const bool plastic = std::string(name) != "jelly";
    EXPECT_EQ(state.particles.plastic.extent(0) != 0, plastic) << name << ": plastic state only where needed";
    if (plastic) {
      // The stress the return map stored (from its own SVD) is F_E's, as recomputed.
      const auto stored = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), state.particles.plastic_stress);
      refresh_plastic_stress(state.particles, state.materials);
      const auto fresh = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), state.particles.plastic_stress);
      double largest = 0, difference = 0;
      for (std::size_t i = 0; i < fresh.size(); ++i) {
        largest = std::max(largest, std::abs(fresh.data()[i]));
        difference = std::max(difference, std::abs(fresh.data()[i] - stored.data()[i]));
      }
      EXPECT_GT(largest, 0.0) << name;
      EXPECT_LE(difference, 1e-9 * largest) << name << ": stored stress is stale";
    }
    std::printf("%-10s ok, %d steps, %.2f Newton per step\n", name, steps, double(newton) / steps);
  }
}

INSTANTIATE_TEST_SUITE_P(Materials, BothIntegrators,
                         ::testing::Values(Integrator::Explicit, Integrator::Implicit));

// A fluid's viscosity damps a shear flow, in both integrators: kinetic energy after
// 0.1 s falls with eta (and with eta = 0 the pressure alone barely touches it).
TEST_P(BothIntegrators, FluidViscosityDampsShear) {
  auto remaining = [&](double viscosity) {
    SceneDescription scene = test_support::cube_scene(2e5, GetParam() == Integrator::Implicit ? 2e-3 : 2e-4);
    scene.integrator = GetParam();
    scene.materials[0].name = "fluid";
    scene.materials[0].viscosity = viscosity;
    SimulationState state(scene);
    // v_x = 2 (z - 1.2): a shear flow (C = its gradient).
    auto x = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), state.particles.x);
    auto v = Kokkos::create_mirror_view(state.particles.v);
    auto c = Kokkos::create_mirror_view(state.particles.C);
    Kokkos::deep_copy(c, 0.0);
    for (int p = 0; p < state.particles.count; ++p) {
      v(p, 0) = 2.0 * (x(p, 2) - 1.2);
      v(p, 1) = v(p, 2) = 0;
      c(p, 0, 2) = 2.0;
    }
    Kokkos::deep_copy(state.particles.v, v);
    Kokkos::deep_copy(state.particles.C, c);
    const double before = kinetic_energy(state.particles, scene.shape_function, scene.h());
    auto solver = make_integrator(state);
    for (double t = 0; t < 0.1 - 1e-12; t += scene.substep_dt)
      EXPECT_TRUE(solver->step(t, scene.substep_dt).converged);
    return kinetic_energy(state.particles, scene.shape_function, scene.h()) / before;
  };
  const double inviscid = remaining(0.0), viscous = remaining(20.0);
  std::printf("kinetic energy left after 0.1 s: %.3f without viscosity, %.3f with eta = 20 Pa s\n", inviscid,
              viscous);
  EXPECT_GT(inviscid, 0.8);
  EXPECT_LT(viscous, 0.9 * inviscid); // measured: 0.800 explicit, 0.803 implicit
}

// A material region naming sand turns the particles inside it into sand: two material
// ranges, plastic state allocated, the rest stays jelly.
TEST(MaterialRegions, ARegionsMaterialGovernsItsParticles) {
  SceneDescription scene = test_support::cube_scene(1e5, 1e-3);
  MaterialParams sand = scene.materials[0];
  sand.name = "sand";
  scene.materials.push_back(sand);
  MaterialRegion bottom;
  bottom.center = {1.0, 1.0, 1.05};
  bottom.half_size = {1.0, 1.0, 0.1}; // the lower part of the cube (z in [1.0, 1.15])
  bottom.E = 2e5;
  bottom.nu = 0.3;
  bottom.density = 1500;
  bottom.material = 1;
  scene.material_regions = {bottom};
  SimulationState state(scene);
  ASSERT_EQ(state.materials.size(), 2u);
  EXPECT_EQ(state.materials[0].plasticity, Plasticity::None);
  EXPECT_EQ(state.materials[1].plasticity, Plasticity::DruckerPrager);
  EXPECT_GT(state.particles.plastic.extent(0), 0u);
  auto x = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), state.particles.x);
  auto material = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), state.particles.material);
  int in_sand = 0;
  for (int p = 0; p < state.particles.count; ++p) {
    const bool inside = x(p, 2) <= 1.15;
    EXPECT_EQ(material(p), inside ? 1 : 0);
    in_sand += inside;
  }
  EXPECT_EQ(state.materials[1].end - state.materials[1].begin, in_sand);
  EXPECT_GT(in_sand, 0);
}

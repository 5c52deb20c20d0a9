// Boundary conditions in both integrators, against closed forms: a block on a
// frictionless incline accelerates at g sin(theta); with friction mu >= tan(theta) it
// stays (up to its elastic shear); a separate floor lets a ball bounce, a sticky one holds it.
#include "kernels/boundary_rules.hpp"
#include "solvers/integrator_factory.hpp"
#include "solvers/simulation_state.hpp"
#include "test/test_helpers.hpp"
#include <cmath>
#include <gtest/gtest.h>

using namespace ipg;

namespace {

Vec3d centre_of_mass_velocity(const Particles& particles) {
  auto v = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), particles.v);
  auto m = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), particles.mass);
  Vec3d mv{0, 0, 0};
  double total = 0;
  for (int p = 0; p < particles.count; ++p) {
    total += m(p);
    for (int d = 0; d < 3; ++d)
      mv[d] += m(p) * v(p, d);
  }
  for (double& c : mv)
    c /= total;
  return mv;
}

// Steps `state` to time `end` at the scene's dt; false if a step failed.
bool advance(SimulationState& state, double end) {
  auto integrator = make_integrator(state);
  const double dt = state.scene.substep_dt;
  for (double t = 0; t < end - 1e-12; t += dt)
    if (!integrator->step(t, dt).converged) return false;
  return true;
}

// A stiff ball resting on a plane through (1, 1, 0.6) tilted by theta about y.
SceneDescription incline_scene(Integrator integrator, double theta, double friction) {
  SceneDescription scene = test_support::cube_scene(2e5, integrator == Integrator::Implicit ? 2e-3 : 2e-4);
  scene.integrator = integrator;
  scene.gravity = {0, 0, -9.8};
  scene.n_grid = 32;
  ShapeSource ball;
  ball.kind = ShapeKind::Sphere;
  ball.radius = 0.15;
  ball.particles_per_cell = 2;
  const double gap = 0.15 + 0.02; // the ball's surface touches the plane
  ball.center = {1.0 - gap * std::sin(theta), 1.0, 0.6 + gap * std::cos(theta)};
  scene.shapes = {ball};
  BoundaryCondition plane;
  plane.kind = BoundaryKind::SurfaceCollider;
  plane.point = {1.0, 1.0, 0.6};
  plane.normal = {-std::sin(theta), 0.0, std::cos(theta)};
  plane.surface = SurfaceType::Slip;
  plane.friction = friction;
  scene.boundary_conditions = {plane};
  return scene;
}

class Incline : public ::testing::TestWithParam<Integrator> {};

} // namespace

TEST_P(Incline, FrictionlessSlopeAcceleratesAtGSinTheta) {
  const double theta = 25.0 * M_PI / 180, duration = 0.2;
  SimulationState state(incline_scene(GetParam(), theta, 0.0));
  ASSERT_TRUE(advance(state, duration));
  const Vec3d v = centre_of_mass_velocity(state.particles);
  const double downhill = -v[0] * std::cos(theta) - v[2] * std::sin(theta);
  const double expected = 9.8 * std::sin(theta) * duration;
  std::printf("downhill speed %.4f m/s, g sin(theta) t = %.4f m/s\n", downhill, expected);
  EXPECT_NEAR(downhill, expected, 0.02 * expected);
}

// A block on a horizontal plane under gravity tilted by theta (the same mechanics
// as an incline, with a flat contact). It first settles under the normal part of
// gravity (damped), so that it carries its weight as it would resting on the
// incline; then the tangential part is switched on: without friction it slides at
// g sin(theta), with mu >= tan(theta) it stays.
TEST_P(Incline, FrictionAboveTanThetaHolds) {
  const double theta = 25.0 * M_PI / 180, duration = 0.2;
  for (double friction : {0.0, 0.5 * std::tan(theta), 1.2 * std::tan(theta)}) {
    SceneDescription scene = incline_scene(GetParam(), 0.0, friction);
    scene.gravity = {0, 0, -9.8 * std::cos(theta)};
    scene.grid_v_damping_scale = GetParam() == Integrator::Implicit ? 0.9 : 0.99;
    scene.shapes[0].kind = ShapeKind::Box;
    scene.shapes[0].half_size = {0.12, 0.12, 0.08};
    scene.shapes[0].center = {1.0, 1.0, 0.6 + 0.08 + 1e-6}; // resting on the plane
    SimulationState state(scene);
    ASSERT_TRUE(advance(state, 0.3)); // settle
    state.gravity = vec3(9.8 * std::sin(theta), 0, -9.8 * std::cos(theta));
    state.scene.grid_v_damping_scale = 1.1; // no damping
    const std::vector<double> before = test_support::host_positions(state.particles);
    ASSERT_TRUE(advance(state, duration));
    const double slid = test_support::mean_shift(before, test_support::host_positions(state.particles), 0);
    const double along = centre_of_mass_velocity(state.particles)[0];
    const double free_speed = 9.8 * std::sin(theta) * duration, free_distance = 0.5 * free_speed * duration;
    std::printf(
        "friction %.3f: speed along the slope %.3e m/s (frictionless %.4f), slid %.2e m (frictionless %.4f)\n",
        friction, along, free_speed, slid, free_distance);
    if (friction == 0) {
      EXPECT_NEAR(along, free_speed, 0.02 * free_speed);
      EXPECT_NEAR(slid, free_distance, 0.02 * free_distance);
    } else if (friction < std::tan(theta)) {
      // Kinetic: g (sin(theta) - mu cos(theta)), half the free acceleration here.
      const double kinetic = 1.0 - friction / std::tan(theta);
      EXPECT_NEAR(along, kinetic * free_speed, 0.05 * kinetic * free_speed);
      EXPECT_NEAR(slid, kinetic * free_distance, 0.05 * kinetic * free_distance);
    } else {
      // Held: what moves is the block's elastic shear under the tangential load,
      // rho g sin(theta) H^2 / (3 G) at rest for the mean, up to twice that while it
      // swings (measured: 1.8x explicit, 3.1x implicit). Without the frictional layer
      // in front of the plane it slipped by 12 % / 25 % of the free slide.
      const double shear_modulus = scene.materials[0].E / (2 * (1 + scene.materials[0].nu));
      const double height = 2 * scene.shapes[0].half_size[2];
      const double static_shear =
          scene.materials[0].density * 9.8 * std::sin(theta) * height * height / (3 * shear_modulus);
      std::printf("  elastic shear at rest %.2e m: slid %.2f of it\n", static_shear, slid / static_shear);
      EXPECT_LT(std::abs(slid), 4 * static_shear);
      EXPECT_LT(std::abs(slid), 0.02 * free_distance);
      EXPECT_LT(std::abs(along), 0.005 * free_speed);
    }
  }
}

namespace {
// The lowest particle's height above the floor plane z = 0.6.
double lowest_height(const Particles& particles) {
  auto x = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), particles.x);
  double lowest = 1e30;
  for (int p = 0; p < particles.count; ++p)
    lowest = std::min(lowest, x(p, 2));
  return lowest - 0.6;
}
} // namespace

// A ball thrown at 2 m/s onto a separate floor bounces off it.
TEST_P(Incline, SeparateFloorLetsABallBounce) {
  SceneDescription scene = incline_scene(GetParam(), 0.0, 0.0);
  scene.gravity = {0, 0, 0};
  scene.boundary_conditions[0].surface = SurfaceType::Separate;
  scene.shapes[0].center = {1.0, 1.0, 0.6 + 0.15 + 0.05};
  scene.shapes[0].velocity = {0, 0, -2.0};
  SimulationState state(scene);
  ASSERT_TRUE(advance(state, 0.2));
  const double vz = centre_of_mass_velocity(state.particles)[2];
  std::printf("separate floor: vertical velocity after impact %.3f m/s, lowest particle %.3f m above it\n", vz,
              lowest_height(state.particles));
  EXPECT_GT(vz, 0.5);                                  // bounced
  EXPECT_GT(lowest_height(state.particles), 2.0 / 32); // and left the floor
}

INSTANTIATE_TEST_SUITE_P(BothIntegrators, Incline, ::testing::Values(Integrator::Explicit, Integrator::Implicit));

namespace {

// A column of particles along z from 0.5 to 1.5 (3 x 3 x 40, at rest).
SceneDescription column_scene(Integrator integrator) {
  SceneDescription scene = test_support::cube_scene(1e4, 1e-3);
  scene.integrator = integrator;
  ShapeSource column;
  column.center = {1.0, 1.0, 1.0};
  column.half_size = {0.1, 0.1, 0.5};
  column.particles_per_cell = 1;
  scene.shapes = {column};
  return scene;
}

std::vector<int> prescribed_flags(const Particles& particles) {
  auto flag = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), particles.prescribed);
  return std::vector<int>(flag.data(), flag.data() + particles.count);
}

} // namespace

// release_particles_sequentially holds num_layers slabs and lets them go one after
// another, the slab at start_position first, each at its time.
TEST(ParticleConditions, SequentialReleaseFreesLayersInOrderAtTheirTimes) {
  SceneDescription scene = column_scene(Integrator::Explicit);
  BoundaryCondition release;
  release.kind = BoundaryKind::ReleaseParticlesSequentially;
  release.normal = {0, 0, 1};
  release.start_position = 1.5;
  release.end_position = 0.5;
  release.num_layers = 4;
  release.start_time = 0.0;
  release.end_time = 0.4;
  scene.boundary_conditions = {release};
  SimulationState state(scene);
  auto x = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), state.particles.x);
  for (int layer = 0; layer <= 4; ++layer) {
    const double t = 0.1 * layer + 0.05; // inside window `layer` (after release `layer - 1`)
    state.boundaries->prepare_particles(state.particles, t, 1e-3);
    const std::vector<int> held = prescribed_flags(state.particles);
    int count = 0;
    for (int p = 0; p < state.particles.count; ++p) {
      count += held[p];
      // Layer i covers distances (3 - i, 4 - i] x 0.25 m from end_position; layers
      // 0 .. layer - 1 are free at t.
      const double distance = std::abs(x(p, 2) - 0.5);
      const int own_layer = std::min(3, std::max(0, 3 - static_cast<int>(distance / 0.25)));
      ASSERT_EQ(held[p] != 0, own_layer >= layer) << "particle at z = " << x(p, 2) << ", t = " << t;
    }
    std::printf("t = %.2f s: %d of %d particles held\n", t, count, state.particles.count);
    if (layer == 4) {
      EXPECT_EQ(count, 0);
    }
  }
}

// Where two walls meet, the constraints combine: two coordinate planes each fix their
// axis (the node slides along the edge), but an oblique plane with any other wall
// holds the node, in both integrators (ConstraintMix): projecting onto one oblique
// plane after another leaves a velocity across the first.
TEST(BoundaryRules, ObliqueWallsHoldTheNodesBehindTwoOfThem) {
  Grid grid;
  grid.n = 32;
  grid.h = grid.lim / grid.n;
  const auto wall = [](double nx, double nz) {
    GridBoundary b;
    b.kind = static_cast<int>(BoundaryKind::SurfaceCollider);
    b.surface = static_cast<int>(SurfaceType::Slip);
    b.point[0] = 1.0;
    b.point[2] = 0.6;
    b.normal[0] = nx;
    b.normal[2] = nz;
    return b;
  };
  const double s = 0.5, c = std::sqrt(0.75);
  const GridBoundary left = wall(s, c), right = wall(-s, c), floor = wall(0, 1), side = wall(1, 0);
  const int i = 16, k = 8; // x = 1.0, z = 0.5: behind every wall above
  double v[3] = {0.3, 0.1, -0.8};
  // One after the other, the second projection gives back a velocity across the first wall.
  double sequential[3] = {v[0], v[1], v[2]};
  constrain_velocity(node_constraint(grid, i, 0, k, left, sequential), sequential);
  constrain_velocity(node_constraint(grid, i, 0, k, right, sequential), sequential);
  EXPECT_GT(std::abs(sequential[0] * s + sequential[2] * c), 0.1);
  ConstraintMix oblique_pair;
  oblique_pair.add(node_constraint(grid, i, 0, k, left, v));
  oblique_pair.add(node_constraint(grid, i, 0, k, right, v));
  EXPECT_TRUE(oblique_pair.hold());
  ConstraintMix oblique_and_floor;
  oblique_and_floor.add(node_constraint(grid, i, 0, k, floor, v));
  oblique_and_floor.add(node_constraint(grid, i, 0, k, left, v));
  EXPECT_TRUE(oblique_and_floor.hold());
  ConstraintMix coordinate_planes, same_plane_twice;
  coordinate_planes.add(node_constraint(grid, i, 0, k, floor, v));
  coordinate_planes.add(node_constraint(grid, i, 0, k, side, v));
  EXPECT_FALSE(coordinate_planes.hold());
  same_plane_twice.add(node_constraint(grid, i, 0, k, left, v));
  same_plane_twice.add(node_constraint(grid, i, 0, k, left, v));
  EXPECT_FALSE(same_plane_twice.hold());
}

// enforce_particle_velocity_rotation turns the cylinder's particles at the given
// rate about its axis, in both integrators.
TEST_P(Incline, ParticleRotationTurnsTheCylinderAtItsRate) {
  SceneDescription scene = column_scene(GetParam());
  scene.substep_dt = GetParam() == Integrator::Implicit ? 2e-3 : 2e-4;
  scene.shapes[0].kind = ShapeKind::Cylinder;
  scene.shapes[0].radius = 0.2;
  scene.shapes[0].half_height = 0.2;
  scene.shapes[0].particles_per_cell = 2;
  BoundaryCondition spin;
  spin.kind = BoundaryKind::EnforceParticleVelocityRotation;
  spin.point = {1.0, 1.0, 1.0};
  spin.normal = {0, 0, 1};
  spin.half_height = 0.25;
  spin.radius = 0.25;
  spin.rotation_scale = 2.0;
  spin.translation_scale = 0.1;
  scene.boundary_conditions = {spin};
  SimulationState state(scene);
  const std::vector<double> before = test_support::host_positions(state.particles);
  const double duration = 0.25;
  ASSERT_TRUE(advance(state, duration));
  const std::vector<double> after = test_support::host_positions(state.particles);
  double worst_angle = 0, worst_lift = 0;
  for (int p = 0; p < state.particles.count; ++p) {
    const double r0x = before[3 * p] - 1, r0y = before[3 * p + 1] - 1, r1x = after[3 * p] - 1,
                 r1y = after[3 * p + 1] - 1;
    if (std::hypot(r0x, r0y) < 0.05) continue; // the angle of the axis' own particles is noise
    const double angle = std::atan2(r0x * r1y - r0y * r1x, r0x * r1x + r0y * r1y);
    worst_angle = std::max(worst_angle, std::abs(angle - 2.0 * duration));
    worst_lift = std::max(worst_lift, std::abs(after[3 * p + 2] - before[3 * p + 2] - 0.1 * duration));
  }
  std::printf("rotation: worst angle error %.2e rad of %.2f, worst axial error %.2e m\n", worst_angle,
              2.0 * duration, worst_lift);
  EXPECT_LT(worst_angle, 0.02 * 2.0 * duration);
  EXPECT_LT(worst_lift, 0.02 * 0.1 * duration);
}

// A cuboid moves with its velocity and carries what it holds; with reset its nodes
// then stop.
TEST_P(Incline, MovingCuboidCarriesTheBodyAndResetStopsIt) {
  SceneDescription scene = test_support::cube_scene(1e4, GetParam() == Integrator::Implicit ? 2e-3 : 5e-4);
  scene.integrator = GetParam();
  scene.shapes[0].half_size = {0.1, 0.1, 0.1};
  BoundaryCondition box;
  box.kind = BoundaryKind::Cuboid;
  box.point = scene.shapes[0].center;
  box.size = {0.25, 0.25, 0.25};
  box.velocity = {0.5, 0, 0};
  box.start_time = 0;
  box.end_time = 0.2;
  box.reset = true;
  scene.boundary_conditions = {box};
  SimulationState state(scene);
  const std::vector<double> before = test_support::host_positions(state.particles);
  ASSERT_TRUE(advance(state, 0.2 + 10 * scene.substep_dt));
  const double mean_shift = test_support::mean_shift(before, test_support::host_positions(state.particles), 0);
  const double speed = centre_of_mass_velocity(state.particles)[0];
  std::printf("cuboid: body moved %.4f m (box 0.1 m), speed after the reset %.2e m/s\n", mean_shift, speed);
  EXPECT_NEAR(mean_shift, 0.1, 0.02 * 0.1);
  EXPECT_LT(std::abs(speed), 1e-9);
}

// rpic_damping = 1 keeps only C's rotation: a particle with a symmetric C scatters
// the PIC momentum, one with a skew C the APIC momentum; r < 0 is PIC.
TEST(ParticleConditions, RpicDampingKeepsOnlyTheRotationOfC) {
  Grid grid(16, 1.0);
  Particles p = test_support::random_particles(50, 0.4, 0.6, 3);
  const std::vector<MaterialRange> ranges = test_support::one_range(p.count);
  fit_grid_to_particles(grid, ShapeFunction::QuadraticBSpline, p);
  GridFields fields;
  fields.fit(grid);
  auto momentum_with = [&](double rpic, bool symmetric) {
    auto c = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p.C);
    for (int i = 0; i < p.count; ++i)
      for (int a = 0; a < 3; ++a)
        for (int b = 0; b < 3; ++b)
          c(i, a, b) = symmetric ? 0.3 * (a + b + 1) : 0.3 * (a - b);
    Kokkos::deep_copy(p.C, c);
    P2GOptions options;
    options.stress_force = false;
    options.set_transfer(rpic);
    clear_grid(fields, options);
    p2g_apic(grid, ShapeFunction::QuadraticBSpline, p, ranges, fields, options);
    auto m = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), fields.momentum);
    return std::vector<double>(m.data(), m.data() + 3 * fields.nodes);
  };
  auto differ = [](const std::vector<double>& a, const std::vector<double>& b) {
    double d = 0;
    for (std::size_t i = 0; i < a.size(); ++i)
      d = std::max(d, std::abs(a[i] - b[i]));
    return d;
  };
  const std::vector<double> pic = momentum_with(-1.0, true);
  EXPECT_LT(differ(momentum_with(1.0, true), pic), 1e-14);
  EXPECT_LT(differ(momentum_with(1.0, false), momentum_with(0.0, false)), 1e-14);
  EXPECT_GT(differ(momentum_with(0.0, true), pic), 1e-3);
}

// Wall time per step of either integrator for a falling, expanding jelly cube of about N
// particles, with the thread count Kokkos was given. Prints one CSV row:
//   integrator,particles,threads,steps,dt,seconds_per_step,particle_steps_per_second,newton,gmres
//   scaling N [STEPS] [--integrator explicit|implicit] [--dt S] [--scatter coloured|atomic] --kokkos-threads=T
#include "benchmarks/bench_common.hpp"
#include "core/thread_placement.hpp"
#include "solvers/integrator_factory.hpp"
#include "solvers/simulation_state.hpp"
#include <Tpetra_Core.hpp>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>

namespace {

using namespace ipg;

// A cube of side cells * h filled with 8 particles per cell: (2 cells)^3 particles.
SceneDescription cube_scene(double target_particles) {
  const int cells_in_cube = std::max(4, static_cast<int>(std::lround(std::cbrt(target_particles) / 2.0)));
  SceneDescription scene;
  scene.n_grid = static_cast<int>(std::ceil(cells_in_cube / 0.8 * 2.0));
  scene.grid_lim = 2.0;
  scene.gravity = {0, 0, -9.8};
  MaterialParams jelly;
  jelly.E = 1e5;
  jelly.nu = 0.3;
  jelly.density = 1000;
  scene.materials = {jelly};
  ShapeSource cube;
  cube.center = {1.0, 1.0, 1.0};
  const double half = 0.5 * cells_in_cube * scene.h();
  cube.half_size = {half, half, half};
  cube.particles_per_cell = 2;
  cube.velocity = {0.1, 0.0, -0.3};
  scene.shapes = {cube};
  BoundaryCondition walls;
  walls.kind = BoundaryKind::BoundingBox;
  scene.boundary_conditions = {walls};
  return scene;
}

// Adds a uniform expansion rate to the falling cube so that every step has stress
// to resolve (a uniformly falling body is solved exactly by Newmark's predictor).
void stretch(Particles& particles, const ShapeSource& cube) {
  constexpr double rate = 0.5; // 1/s
  auto x = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), particles.x);
  auto v = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), particles.v);
  auto C = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), particles.C);
  for (int p = 0; p < particles.count; ++p)
    for (int d = 0; d < 3; ++d) {
      v(p, d) += rate * (x(p, d) - cube.center[d]);
      C(p, d, d) += rate;
    }
  Kokkos::deep_copy(particles.v, v);
  Kokkos::deep_copy(particles.C, C);
}

} // namespace

int main(int argc, char** argv) {
  ipg::apply_default_thread_placement(argv);
  Tpetra::ScopeGuard tpetra(&argc, &argv);
  std::vector<char*> rest = {argv[0]};
  int positional = 0;
  double target = 0;
  int steps = 10;
  for (int i = 1; i < argc; ++i) // positional N and STEPS, then flags
    if (argv[i][0] != '-' && positional < 2)
      (positional++ == 0 ? target = std::atof(argv[i]) : steps = std::atoi(argv[i]));
    else
      rest.push_back(argv[i]);
  const bench::Flags flags(static_cast<int>(rest.size()), rest.data(), {"integrator", "dt", "scatter"},
                           "PARTICLES [STEPS] [--integrator explicit|implicit] [--dt S] [--scatter "
                           "coloured|atomic] [--kokkos-threads=T]");
  if (target <= 0 || steps <= 0) flags.fail("PARTICLES and STEPS must be positive");
  try {
    SceneDescription scene = cube_scene(target);
    bench::apply_method(scene, bench::parse_method(flags.get("integrator", "explicit")));
    scene.substep_dt = flags.number("dt", scene.integrator == Integrator::Explicit ? 1e-4 : 1e-3);
    const std::string scatter = flags.get("scatter", "coloured");
    if (scatter != "coloured" && scatter != "atomic") flags.fail("--scatter must be coloured or atomic");
    scene.atomic_scatter = scatter == "atomic";
    validate_scene(scene);
    SimulationState state(scene);
    stretch(state.particles, scene.shapes.front());
    std::unique_ptr<TimeIntegrator> integrator = make_integrator(state);
    const double dt = scene.substep_dt;
    integrator->step(0.0, dt); // warm-up: first touch of the grid, solver set-up
    long long newton = 0, gmres = 0;
    const auto start = std::chrono::steady_clock::now();
    for (int n = 1; n <= steps; ++n) {
      const StepOutcome outcome = integrator->step(n * dt, dt);
      if (!outcome.converged) {
        std::fprintf(stderr, "error: step %d failed: %s\n", n, outcome.failure.c_str());
        return 1;
      }
      newton += outcome.newton_iterations;
      gmres += outcome.linear_iterations;
    }
    Kokkos::fence();
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    std::printf("%s,%d,%d,%d,%g,%.6e,%.6e,%lld,%lld\n", integrator->name().c_str(), state.particles.count,
                ExecSpace::concurrency(), steps, dt, seconds / steps,
                state.particles.count * double(steps) / seconds, newton, gmres);
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  }
}

// Explicit step throughput: particle-steps per second for a stressed jelly cube of
// about N particles. Prints one CSV row: particles,threads,steps,seconds,particle_steps_per_second
//   explicit_throughput N [STEPS] --kokkos-threads=T
#include "solvers/explicit_solver.hpp"
#include <Tpetra_Core.hpp>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>

int main(int argc, char** argv) {
  Tpetra::ScopeGuard tpetra(&argc, &argv);
  if (argc < 2) {
    std::fprintf(stderr, "usage: %s PARTICLES [STEPS] [--kokkos-threads=T]\n", argv[0]);
    return 2;
  }
  const double target = std::atof(argv[1]);
  const int steps = argc > 2 && argv[2][0] != '-' ? std::atoi(argv[2]) : 10;
  // A cube of side 0.8 on a grid with 8 particles per cell: n cells per side gives
  // (2 n)^3 particles, so pick n from the target count.
  const int cells_in_cube = std::max(4, static_cast<int>(std::lround(std::cbrt(target) / 2.0)));
  ipg::SceneDescription scene;
  scene.n_grid = static_cast<int>(std::ceil(cells_in_cube / 0.8 * 2.0));
  scene.grid_lim = 2.0;
  scene.substep_dt = 1e-4;
  scene.gravity = {0, 0, -9.8};
  ipg::MaterialParams jelly;
  jelly.E = 1e5;
  jelly.nu = 0.3;
  jelly.density = 1000;
  scene.materials = {jelly};
  ipg::ShapeSource cube;
  cube.center = {1.0, 1.0, 1.0};
  const double h = scene.grid_lim / scene.n_grid;
  cube.half_size = {0.5 * cells_in_cube * h, 0.5 * cells_in_cube * h, 0.5 * cells_in_cube * h};
  cube.particles_per_cell = 2;
  cube.velocity = {0.1, 0.0, -0.3};
  scene.shapes = {cube};
  ipg::BoundaryCondition walls;
  walls.kind = ipg::BoundaryKind::BoundingBox;
  scene.boundary_conditions = {walls};
  ipg::SimulationState state(scene);
  ipg::ExplicitSolver solver(state);
  solver.step(0.0, scene.substep_dt); // warm-up (first touch of the grid)
  const auto start = std::chrono::steady_clock::now();
  for (int n = 1; n <= steps; ++n)
    if (!solver.step(n * scene.substep_dt, scene.substep_dt).converged) return 1;
  Kokkos::fence();
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::printf("%d,%d,%d,%.6f,%.6e\n", state.particles.count, ipg::ExecSpace::concurrency(), steps, seconds,
              state.particles.count * static_cast<double>(steps) / seconds);
  return 0;
}

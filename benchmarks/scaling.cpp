// Wall time per step of either integrator for a falling, expanding jelly cube of about N
// particles, with the thread count Kokkos was given; or (--kernel) the time of one
// implicit residual, matrix-free Jacobian product or tangent assembly, per particle.
// Prints one CSV row:
//   integrator,particles,threads,steps,dt,seconds_per_step,particle_steps_per_second,newton,gmres,
//   n_grid,grid,active_nodes,peak_rss_mb
// (with --kernel: integrator is the kernel's name, steps the applications and
// particle_steps_per_second particle-products per second).
//   scaling N [STEPS] [--integrator explicit|implicit] [--dt S] [--scatter coloured|atomic|scatter_view]
//           [--n-grid N] [--grid sparse|dense] [--kernel residual|jacobian_product|assembly]
//           [--order sorted|filled|shuffled|shuffled_sorted] [--mix F] [--resort-breaks B]
//           [--material jelly|metal|sand|foam|plasticine|snow|fluid] [--mpi] --kokkos-threads=T
// Under mpiexec the run is spread over the ranks (either integrator) and rank 0 prints the
// row for all of them (particles and active nodes summed, peak memory summed); --mpi
// appends the columns ranks,migrated_particles_per_step,communicated_bytes_per_step.
// --n-grid keeps the cell size and the body and enlarges the domain around them;
// --order: sorted (the default: grid-block order), filled (the filling's order, not
// sorted), shuffled (random, as a 3DGS model's may be, not sorted), shuffled_sorted
// (random, then sorted as a run does it); --mix F swaps a fraction F of the stored
// particles with random partners after that (the order a flow leaves behind), and
// --resort-breaks sets when a step sorts them again (0: never; the scene's default
// otherwise). The bins' order breaks per particle at the last step go to stderr.
#include "benchmarks/bench_common.hpp"
#include "core/heap_tuning.hpp"
#include "core/thread_placement.hpp"
#include "solvers/integrator_factory.hpp"
#include "solvers/newmark_problem.hpp"
#include "solvers/simulation_state.hpp"
#include <Tpetra_Core.hpp>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <numeric>
#include <random>
#include <sys/resource.h>

namespace {

using namespace ipg;

// A cube of side cells * h filled with 8 particles per cell: (2 cells)^3 particles, in
// the middle of a grid 2.5 times its size (or of n_grid cells of the same size).
SceneDescription cube_scene(double target_particles, int n_grid) {
  const int cells_in_cube = std::max(4, static_cast<int>(std::lround(std::cbrt(target_particles) / 2.0)));
  SceneDescription scene;
  const int default_n = static_cast<int>(std::ceil(cells_in_cube / 0.8 * 2.0));
  scene.n_grid = n_grid > 0 ? n_grid : default_n;
  scene.grid_lim = 2.0 * scene.n_grid / default_n; // h = 2 / default_n either way
  scene.gravity = {0, 0, -9.8};
  MaterialParams jelly;
  jelly.E = 1e5;
  jelly.nu = 0.3;
  jelly.density = 1000;
  scene.materials = {jelly};
  ShapeSource cube;
  const double middle = 0.5 * scene.grid_lim;
  cube.center = {middle, middle, middle};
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

// All particles shuffled, or (fraction < 1) that fraction swapped with random partners.
void shuffle(Particles& particles, double fraction = 1.0) {
  std::vector<int> order(particles.count);
  std::iota(order.begin(), order.end(), 0);
  std::mt19937 random(12345);
  if (fraction >= 1.0) {
    std::shuffle(order.begin(), order.end(), random);
  } else {
    std::uniform_int_distribution<int> pick(0, particles.count - 1);
    const long long swaps = std::llround(0.5 * fraction * particles.count);
    for (long long i = 0; i < swaps; ++i)
      std::swap(order[pick(random)], order[pick(random)]);
  }
  DeviceView<int*> device_order("order", particles.count);
  auto host = Kokkos::create_mirror_view(device_order);
  for (int p = 0; p < particles.count; ++p)
    host(p) = order[p];
  Kokkos::deep_copy(device_order, host);
  particles.permute(device_order);
}

double peak_rss_mb() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return usage.ru_maxrss / 1024.0; // kB on Linux
}

// Seconds per application of the residual, the exact matrix-free product or the
// assembly of the exact tangent (free-DOF layout), at the state after one step (so
// that F and the tangents are not trivial).
double time_kernel(SimulationState& state, const std::string& kernel, int applications, double dt) {
  PhaseTimers timers;
  NewmarkProblem problem(state, timers);
  problem.begin_step(dt, dt);
  const int n = problem.free_dofs();
  FreeVector x("x", n), p("p", n), y("y", n);
  problem.predictor(x);
  Kokkos::deep_copy(p, 1.0);
  problem.setup_jacobian(x, "none");
  TangentPattern pattern;
  DeviceView<double*> values;
  if (kernel == "assembly") {
    pattern = problem.tangent_pattern();
    values = DeviceView<double*>("values", pattern.nonzeros);
  }
  auto apply = [&] {
    if (kernel == "residual")
      problem.gradient(x, y, false);
    else if (kernel == "assembly")
      problem.assemble(pattern, values, false);
    else
      problem.apply_jacobian(p, y);
  };
  apply(); // warm-up
  Kokkos::fence();
  const auto start = std::chrono::steady_clock::now();
  for (int i = 0; i < applications; ++i)
    apply();
  Kokkos::fence();
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count() / applications;
}

} // namespace

int main(int argc, char** argv) {
  ipg::apply_default_thread_placement(argv);
  ipg::keep_freed_heap_memory();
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
  const bench::Flags flags(
      static_cast<int>(rest.size()), rest.data(),
      {"integrator", "dt", "scatter", "n-grid", "grid", "kernel", "order", "mix", "resort-breaks", "material",
       "mpi"},
      "PARTICLES [STEPS] [--integrator explicit|implicit] [--dt S] [--scatter "
      "coloured|atomic|scatter_view] [--n-grid N] [--grid sparse|dense] [--kernel "
      "residual|jacobian_product|assembly] [--order sorted|filled|shuffled|shuffled_sorted] [--mix F] "
      "[--resort-breaks B] [--material NAME] [--kokkos-threads=T]");
  if (target <= 0 || steps <= 0) flags.fail("PARTICLES and STEPS must be positive");
  try {
    const double n_grid = flags.number("n-grid", 0);
    if (n_grid < 0 || n_grid > 2048 || n_grid != std::floor(n_grid)) flags.fail("--n-grid must be in [1, 2048]");
    SceneDescription scene = cube_scene(target, static_cast<int>(n_grid));
    scene.materials[0].name = flags.get("material", "jelly"); // validate_scene checks it
    scene.materials[0].yield_stress = 1e3;                    // the stretched cube yields
    const std::string grid = flags.get("grid", "sparse"), kernel = flags.get("kernel", "");
    if (grid != "sparse" && grid != "dense") flags.fail("--grid must be sparse or dense");
    if (!kernel.empty() && kernel != "residual" && kernel != "jacobian_product" && kernel != "assembly")
      flags.fail("--kernel must be residual, jacobian_product or assembly");
    scene.dense_grid = grid == "dense";
    bench::apply_method(scene,
                        bench::parse_method(flags.get("integrator", kernel.empty() ? "explicit" : "implicit")));
    if (!kernel.empty()) {
      if (scene.integrator != Integrator::Implicit) flags.fail("--kernel times implicit kernels");
      scene.implicit.jacobian_product = "matrix_free";
    }
    scene.substep_dt = flags.number("dt", scene.integrator == Integrator::Explicit ? 1e-4 : 1e-3);
    const std::string scatter = flags.get("scatter", "coloured");
    if (scatter != "coloured" && scatter != "atomic" && scatter != "scatter_view")
      flags.fail("--scatter must be coloured, atomic or scatter_view");
    scene.scatter = scatter;
    const std::string order = flags.get("order", "sorted");
    if (order != "sorted" && order != "filled" && order != "shuffled" && order != "shuffled_sorted")
      flags.fail("--order must be sorted, filled, shuffled or shuffled_sorted");
    scene.sort_particles = order == "sorted";
    const double mix = flags.number("mix", 0);
    if (!(mix >= 0 && mix <= 1)) flags.fail("--mix must be in [0, 1]");
    scene.resort_breaks = flags.number("resort-breaks", scene.resort_breaks);
    if (!(scene.resort_breaks >= 0)) flags.fail("--resort-breaks must be >= 0");
    validate_scene(scene);
    SimulationState state(scene);
    stretch(state.particles, scene.shapes.front());
    if (order == "shuffled" || order == "shuffled_sorted") shuffle(state.particles);
    if (order == "shuffled_sorted") state.sort_particles();
    if (mix > 0) shuffle(state.particles, mix);
    std::unique_ptr<TimeIntegrator> integrator = make_integrator(state);
    const double dt = scene.substep_dt;
    integrator->step(0.0, dt); // warm-up: first touch of the grid, solver set-up
    const DomainDecomposition::Traffic traffic_before =
        state.domain ? state.domain->traffic() : DomainDecomposition::Traffic{};
    auto over_ranks = [&](double local) { return state.domain ? state.domain->sum(local) : local; };
    auto print_row = [&](const std::string& name, double seconds_per_step, long long newton, long long gmres) {
      const double particles = static_cast<double>(state.global_particle_count);
      const double nodes = over_ranks(state.grid.node_count()), memory = over_ranks(peak_rss_mb());
      double migrated = 0, bytes = 0;
      if (state.domain) {
        const DomainDecomposition::Traffic t = state.domain->traffic();
        migrated =
            over_ranks(static_cast<double>(t.migrated_particles - traffic_before.migrated_particles)) / steps;
        bytes = over_ranks(static_cast<double>(t.migration_bytes - traffic_before.migration_bytes +
                                               t.shared_node_bytes - traffic_before.shared_node_bytes)) /
                steps;
      }
      if (!state.is_root()) return;
      std::printf("%s,%.0f,%d,%d,%g,%.6e,%.6e,%lld,%lld,%d,%s,%.0f,%.1f", name.c_str(), particles,
                  ExecSpace::concurrency(), steps, dt, seconds_per_step, particles / seconds_per_step, newton,
                  gmres, scene.n_grid, grid.c_str(), nodes, memory);
      if (flags.has("mpi")) std::printf(",%d,%.1f,%.0f", state.domain ? state.domain->size() : 1, migrated, bytes);
      std::printf("\n");
    };
    if (!kernel.empty()) {
      print_row(kernel, time_kernel(state, kernel, steps, dt), 0, 0);
      return 0;
    }
    long long newton = 0, gmres = 0;
    if (state.domain) MPI_Barrier(state.domain->comm());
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
    if (state.domain) MPI_Barrier(state.domain->comm());
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    print_row(integrator->name(), seconds / steps, newton, gmres);
    if (state.is_root())
      std::fprintf(stderr, "order breaks per particle %.4f at the last step, %d sorts\n",
                   static_cast<double>(state.bins.order_breaks) / std::max(1, state.particles.count), state.sorts);
    if (std::getenv("IPG_SCALING_PHASES") && !state.domain) { // what sorting again costs
      const auto sort_start = std::chrono::steady_clock::now();
      state.sort_particles();
      Kokkos::fence();
      std::fprintf(stderr, "sort_particles %.3e s\n",
                   std::chrono::duration<double>(std::chrono::steady_clock::now() - sort_start).count());
    }
    if (std::getenv("IPG_SCALING_PHASES")) // per-step phase times, to stderr
      for (const auto& [phase, total] : integrator->timers().seconds())
        std::fprintf(stderr, "phase %s %.3e s/step\n", phase.c_str(), total / (steps + 1));
    if (std::getenv("IPG_SCALING_PHASES") && state.domain)
      std::fprintf(stderr, "rank %d: %d particles, %d shared-node map rebuilds, %d grid layouts\n",
                   state.domain->rank(), state.particles.count, state.domain->traffic().exchange_rebuilds,
                   static_cast<int>(state.grid.layout_version));
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  }
}

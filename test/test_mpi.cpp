// The run spread over MPI ranks (run under mpiexec with 1, 2 and 4 ranks): the same
// explicit and implicit trajectories as one rank (and the same Newton and GMRES
// counts), mass and momentum kept while particles migrate, particles that jump ranks,
// collective step decisions. The one-rank reference runs on every rank
// on MPI_COMM_SELF, beside the distributed run on MPI_COMM_WORLD.
#include "core/frame_writer.hpp"
#include "solvers/explicit_solver.hpp"
#include "solvers/integrator_factory.hpp"
#include "solvers/simulation.hpp"
#include "solvers/simulation_state.hpp"
#include "test/test_helpers.hpp"
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <gtest/gtest.h>
#include <memory>

namespace ipg {
namespace {

int world_size() {
  int size = 1;
  MPI_Comm_size(MPI_COMM_WORLD, &size);
  return size;
}

// A jelly cube thrown along x through every rank's slab, under gravity, onto walls.
SceneDescription crossing_scene(const std::string& decomposition = "slabs") {
  SceneDescription scene = test_support::cube_scene(2e4, 2e-4);
  scene.decomposition = decomposition;
  scene.n_grid = 48;
  scene.shapes[0].center = {0.45, 1.0, 0.6};
  scene.shapes[0].half_size = {0.2, 0.15, 0.15};
  scene.shapes[0].velocity = {9.0, 1.0, -2.0};
  scene.gravity = {0.0, 0.0, -9.8};
  BoundaryCondition walls;
  walls.kind = BoundaryKind::BoundingBox;
  scene.boundary_conditions = {walls};
  return scene;
}

struct Deviation {
  double x = 0, v = 0, F = 0;
};

// max over particles of |a - b| / max |b| per array, for two sets in input order.
Deviation deviation(const Particles& a, const Particles& b) {
  auto relative = [](const auto& va, const auto& vb) {
    const auto ha = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), va);
    const auto hb = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), vb);
    double diff = 0, scale = 0;
    for (std::size_t i = 0; i < hb.size(); ++i) {
      diff = std::max(diff, std::abs(ha.data()[i] - hb.data()[i]));
      scale = std::max(scale, std::abs(hb.data()[i]));
    }
    return scale > 0 ? diff / scale : diff;
  };
  return {relative(a.x, b.x), relative(a.v, b.v), relative(a.F, b.F)};
}

void step_many(SimulationState& state, int steps) {
  ExplicitSolver solver(state);
  for (int n = 0; n < steps; ++n) {
    const StepOutcome outcome = solver.step(n * state.scene.substep_dt, state.scene.substep_dt);
    ASSERT_TRUE(outcome.converged) << outcome.failure;
  }
}

Vec3 total_momentum(const SimulationState& state) {
  const MomentumTotals local = particle_momentum(state.particles, state.scene.shape_function, state.grid.h);
  Vec3 total;
  for (int d = 0; d < 3; ++d)
    total[d] = state.domain ? state.domain->sum(local.linear[d]) : local.linear[d];
  return total;
}

void expect_same_explicit_run(const std::string& decomposition) {
  const SceneDescription scene = crossing_scene(decomposition);
  SimulationState reference(scene, false, MPI_COMM_SELF);
  SimulationState spread(scene, false, MPI_COMM_WORLD);
  ASSERT_EQ(spread.domain != nullptr, world_size() > 1);
  step_many(reference, 100);
  step_many(spread, 100);
  const Particles all = spread.particles_in_input_order();
  const Particles expected = reference.particles_in_input_order();
  long long migrated = 0;
  if (spread.domain) migrated = spread.domain->sum(spread.domain->traffic().migrated_particles);
  if (spread.is_root()) {
    ASSERT_EQ(all.count, expected.count);
    const Deviation d = deviation(all, expected);
    std::printf("%s, %d ranks, 100 steps, %d particles, %lld migrations: max relative difference x %.3e, "
                "v %.3e, F %.3e\n",
                decomposition.c_str(), world_size(), all.count, migrated, d.x, d.v, d.F);
    EXPECT_LE(d.x, 1e-10);
    EXPECT_LE(d.v, 1e-10);
    EXPECT_LE(d.F, 1e-10);
    if (world_size() > 1) {
      EXPECT_GT(migrated, 100) << "the body should have crossed slab boundaries";
    }
  }
}

TEST(Mpi, ExplicitTrajectoryMatchesOneRank) {
  expect_same_explicit_run("slabs");
  expect_same_explicit_run("bisection");
}

void expect_conservation_and_balance(const std::string& decomposition) {
  SceneDescription scene = crossing_scene(decomposition);
  scene.gravity = {0.0, 0.0, 0.0};
  scene.boundary_conditions.clear(); // free flight: momentum is conserved
  scene.shapes[0].center = {0.4, 1.0, 1.0};
  SimulationState state(scene, false, MPI_COMM_WORLD);
  const long long count = state.global_particle_count;
  auto mass_of = [&] {
    auto mass = state.particles.mass;
    double local = 0;
    Kokkos::parallel_reduce(
        "test::mass", Kokkos::RangePolicy<ExecSpace>(0, state.particles.count),
        KOKKOS_LAMBDA(const int p, double& s) { s += mass(p); }, local);
    return state.domain ? state.domain->sum(local) : local;
  };
  const double mass = mass_of();
  const Vec3 momentum = total_momentum(state);
  std::vector<CellBox> first_cut;
  for (int r = 0; state.domain && r < state.domain->size(); ++r)
    first_cut.push_back(state.domain->box(r));
  ExplicitSolver solver(state);
  for (int n = 0; n < 150; ++n) { // 0.03 s at 9 m/s: 0.27 m, across slabs of 0.17 m at 4 ranks
    ASSERT_TRUE(solver.step(n * 2e-4, 2e-4).converged);
    const long long now =
        state.domain ? state.domain->sum(static_cast<long long>(state.particles.count)) : state.particles.count;
    ASSERT_EQ(now, count) << "step " << n;
    ASSERT_NEAR(mass_of(), mass, 1e-13 * mass) << "step " << n;
    const Vec3 p = total_momentum(state);
    for (int d = 0; d < 3; ++d)
      ASSERT_NEAR(p[d], momentum[d], 1e-12 * mass * 9.0) << "step " << n << ", axis " << d;
  }
  // Every particle is still there exactly once (gather checks the ids).
  const Particles all = state.particles_in_input_order();
  if (state.is_root()) {
    EXPECT_EQ(all.count, count);
  }
  if (!state.domain) return;
  // The body left the first slabs: the cut followed it, and beats the first cut now.
  const int ranks = state.domain->size();
  const int repartitions = state.domain->traffic().repartitions;
  const long long edge_bytes = state.domain->sum(state.domain->traffic().shared_node_bytes);
  if (state.is_root()) {
    const auto x = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), all.x);
    std::vector<double> on_first_cut(ranks, 0.0);
    for (int p = 0; p < all.count; ++p) {
      const int cell[3] = {static_cast<int>(x(p, 0) * state.grid.inv_h),
                           static_cast<int>(x(p, 1) * state.grid.inv_h),
                           static_cast<int>(x(p, 2) * state.grid.inv_h)};
      int r = 0;
      while (r + 1 < ranks && !first_cut[r].contains(cell))
        ++r;
      on_first_cut[r] += 1;
    }
    double worst = 0;
    for (double c : on_first_cut)
      worst = std::max(worst, std::abs(c - static_cast<double>(all.count) / ranks));
    const double first_cut_imbalance = worst / (static_cast<double>(all.count) / ranks);
    std::printf("%s, %d ranks: %d repartitions, particle imbalance %.2f (the first cut's would be %.2f), "
                "%lld slab-edge bytes\n",
                decomposition.c_str(), ranks, repartitions, state.domain->imbalance(), first_cut_imbalance,
                edge_bytes);
    EXPECT_GT(repartitions, 0);
    EXPECT_LT(state.domain->imbalance(), first_cut_imbalance);
  }
}

TEST(Mpi, MassAndMomentumAreKeptWhileParticlesMigrate) {
  expect_conservation_and_balance("slabs");
  expect_conservation_and_balance("bisection");
}

// A particle put into the last rank's slab from the first rank's moves there in one
// migration, with everything it carries.
TEST(Mpi, ParticleJumpingRanksArrivesWhole) {
  SceneDescription scene = crossing_scene();
  scene.shapes[0].center = {1.0, 1.0, 1.0};
  scene.shapes[0].half_size = {0.8, 0.2, 0.2}; // spans every slab
  SimulationState state(scene, false, MPI_COMM_WORLD);
  const Particles before = state.particles_in_input_order();
  const double far_x = scene.grid_lim - 2.5 * state.grid.h;
  const int far_cell[3] = {static_cast<int>(far_x * state.grid.inv_h), 0, 0}; // slabs: y and z do not matter
  const int target = state.domain ? state.domain->owner_of_cell(far_cell) : 0;
  // Rank 0 moves its first particle (lowest x) to the far side, and marks it.
  int moved_id = -1;
  if (state.is_root()) {
    ASSERT_GT(state.particles.count, 0);
    auto x = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), state.particles.x);
    auto v = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), state.particles.v);
    auto id = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), state.particles.id);
    x(0, 0) = far_x;
    v(0, 1) = 123.0;
    moved_id = id(0);
    Kokkos::deep_copy(state.particles.x, x);
    Kokkos::deep_copy(state.particles.v, v);
  }
  if (state.domain) MPI_Bcast(&moved_id, 1, MPI_INT, 0, MPI_COMM_WORLD);
  state.distribute();
  // It is on the target rank now, and only there.
  const auto id = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), state.particles.id);
  const bool here =
      std::find(id.data(), id.data() + state.particles.count, moved_id) != id.data() + state.particles.count;
  const int rank = state.domain ? state.domain->rank() : 0;
  EXPECT_EQ(here, rank == target) << "rank " << rank;
  // Every array of every particle arrived unchanged (ids are checked by the gather).
  const Particles after = state.particles_in_input_order();
  if (state.is_root()) {
    ASSERT_EQ(after.count, before.count);
    auto ax = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), after.x);
    auto av = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), after.v);
    EXPECT_EQ(ax(moved_id, 0), far_x);
    EXPECT_EQ(av(moved_id, 1), 123.0);
    // Restore the two edits; then the sets must be equal array by array.
    auto bx = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), before.x);
    auto bv = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), before.v);
    ax(moved_id, 0) = bx(moved_id, 0);
    av(moved_id, 1) = bv(moved_id, 1);
    Kokkos::deep_copy(after.x, ax);
    Kokkos::deep_copy(after.v, av);
    for_each_particle_array(
        [&](const char* name, const auto& a, const auto& b) {
          if (is_plastic_array(name) && !after.has_plastic_state) return;
          const auto ha = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), a);
          const auto hb = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), b);
          ASSERT_EQ(ha.size(), hb.size()) << name;
          for (std::size_t i = 0; i < ha.size(); ++i)
            ASSERT_EQ(ha.data()[i], hb.data()[i]) << name << " value " << i;
        },
        after, before);
  }
  if (state.domain && world_size() >= 3) {
    EXPECT_GE(target, 2) << "the particle should have crossed at least one rank in between";
  }
}

// A frame written by every rank through MPI-IO holds exactly what rank 0 writes alone
// from the gathered particles.
TEST(Mpi, ParallelFrameEqualsTheGatheredOne) {
  SimulationState state(crossing_scene(), false, MPI_COMM_WORLD);
  step_many(state, 30); // the particles have moved between ranks and are out of order
  const std::string dir = "mpi_frame_" + std::to_string(world_size());
  FrameWriter parallel(dir + "/parallel", state.is_root());
  if (state.domain) {
    write_state_frame_parallel(state, parallel, 3, 0.25);
  } else {
    FrameOutputs outputs;
    outputs.frames = &parallel;
    write_state_frame(state, state.particles, dir + "/parallel", 3, 0.25, outputs);
  }
  const Particles all = state.particles_in_input_order();
  if (!state.is_root()) return;
  FrameWriter serial(dir + "/serial", false);
  FrameOutputs outputs;
  outputs.frames = &serial;
  write_state_frame(state, all, dir + "/serial", 3, 0.25, outputs);
  const FrameRead a = read_frame(dir + "/parallel/frames/frame_000003.h5");
  const FrameRead b = read_frame(dir + "/serial/frames/frame_000003.h5");
  EXPECT_EQ(a.time, b.time);
  ASSERT_EQ(a.mass.size(), static_cast<std::size_t>(all.count));
  EXPECT_EQ(a.x, b.x);
  EXPECT_EQ(a.v, b.v);
  EXPECT_EQ(a.F, b.F);
  EXPECT_EQ(a.cov, b.cov);
  EXPECT_EQ(a.mass, b.mass);
  EXPECT_EQ(a.volume, b.volume);
  EXPECT_EQ(a.material, b.material);
}

// An explicit step that explodes on one rank only is rejected on every rank.
TEST(Mpi, AFailingStepFailsOnEveryRank) {
  SceneDescription scene = crossing_scene();
  scene.shapes[0].center = {1.0, 1.0, 1.0};
  scene.shapes[0].half_size = {0.8, 0.2, 0.2};
  SimulationState state(scene, false, MPI_COMM_WORLD);
  const int last = state.domain ? state.domain->size() - 1 : 0;
  const int rank = state.domain ? state.domain->rank() : 0;
  if (rank == last) { // the particles there move 5 cells per step
    auto v = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), state.particles.v);
    for (int p = 0; p < state.particles.count; ++p)
      v(p, 2) = 5.0 * state.grid.h / scene.substep_dt;
    Kokkos::deep_copy(state.particles.v, v);
  }
  ExplicitSolver solver(state);
  const StepOutcome outcome = solver.step(0.0, scene.substep_dt);
  EXPECT_FALSE(outcome.converged) << "rank " << rank;
  EXPECT_NE(outcome.failure.find("exploded"), std::string::npos) << outcome.failure;
}

// The implicit integrator on the crossing body, stiff against the step: E = 1e7 gives
// a wave speed of 116 m/s, so the explicit limit is about 1.5e-4 s at h = 0.042 m.
SceneDescription implicit_crossing_scene(double dt) {
  SceneDescription scene = crossing_scene();
  scene.integrator = Integrator::Implicit;
  scene.materials[0].E = 1e7;
  scene.substep_dt = dt;
  // Like with like: on several ranks the product is matrix-free (the automatic choice
  // could take the assembled one on one rank).
  scene.implicit.jacobian_product = "matrix_free";
  return scene;
}

struct SolveCounts {
  std::vector<int> newton, gmres; // per step
};

SolveCounts implicit_steps(SimulationState& state, int steps) {
  SolveCounts counts;
  std::unique_ptr<TimeIntegrator> solver = make_integrator(state);
  const double dt = state.scene.substep_dt;
  for (int n = 0; n < steps; ++n) {
    const StepOutcome outcome = solver->step(n * dt, dt);
    EXPECT_TRUE(outcome.converged) << "step " << n << ": " << outcome.failure;
    if (!outcome.converged) break;
    counts.newton.push_back(outcome.newton_iterations);
    counts.gmres.push_back(outcome.linear_iterations);
  }
  return counts;
}

// Several ranks against one: the same Newton iterations, Krylov iterations within one
// per solve (reductions sum in another order), particles within `tolerance` (relative).
void expect_same_implicit_run(const SceneDescription& scene, int steps, const char* what,
                              double tolerance = 1e-10) {
  SimulationState spread(scene, false, MPI_COMM_WORLD);
  const SolveCounts spread_counts = implicit_steps(spread, steps);
  const Particles all = spread.particles_in_input_order();
  if (!spread.is_root()) return;
  SimulationState reference(scene, false, MPI_COMM_SELF);
  const SolveCounts reference_counts = implicit_steps(reference, steps);
  const Particles expected = reference.particles_in_input_order();
  ASSERT_EQ(spread_counts.newton.size(), reference_counts.newton.size());
  long long newton = 0, gmres = 0;
  int gmres_differences = 0;
  for (std::size_t n = 0; n < reference_counts.newton.size(); ++n) {
    EXPECT_EQ(spread_counts.newton[n], reference_counts.newton[n]) << what << ", step " << n;
    EXPECT_LE(std::abs(spread_counts.gmres[n] - reference_counts.gmres[n]), reference_counts.newton[n])
        << what << ", step " << n;
    gmres_differences += spread_counts.gmres[n] != reference_counts.gmres[n];
    newton += reference_counts.newton[n];
    gmres += reference_counts.gmres[n];
  }
  ASSERT_EQ(all.count, expected.count);
  const Deviation d = deviation(all, expected);
  std::printf("%s, %d ranks, %d steps, %d particles: Newton %lld, GMRES %lld (%d steps with other GMRES counts); "
              "max relative difference x %.3e, v %.3e, F %.3e\n",
              what, world_size(), steps, all.count, newton, gmres, gmres_differences, d.x, d.v, d.F);
  EXPECT_LE(d.x, tolerance) << what;
  EXPECT_LE(d.v, tolerance) << what;
  EXPECT_LE(d.F, tolerance) << what;
}

TEST(Mpi, ImplicitTrajectoryMatchesOneRank) {
  // 100 steps of 1e-3 s (about 7 explicit steps each): the body moves 0.9 m along x,
  // across every slab.
  SceneDescription scene = implicit_crossing_scene(1e-3);
  expect_same_implicit_run(scene, 100, "implicit trajectory, slabs");
  scene.decomposition = "bisection";
  expect_same_implicit_run(scene, 100, "implicit trajectory, bisection");
}

// Steps of 1e-2 s (about 70 explicit steps) on a bar spanning every slab.
SceneDescription implicit_bar_scene() {
  SceneDescription scene = implicit_crossing_scene(1e-2);
  scene.shapes[0].center = {1.0, 1.0, 1.0};
  scene.shapes[0].half_size = {0.8, 0.12, 0.12};
  return scene;
}

TEST(Mpi, ImplicitStiffStepMatchesOneRank) {
  SceneDescription scene = implicit_bar_scene();
  expect_same_implicit_run(scene, 1, "stiff step, block_jacobi");
  scene.implicit.preconditioner = "paper_diagonal";
  scene.implicit.jvp = "fd";
  expect_same_implicit_run(scene, 1, "stiff step, paper_diagonal with FD products");
}

// The assembled tangent on several ranks: each rank's share of its nodes' rows summed
// into the owned rows by an Export. Point Jacobi (Ifpack2) and the assembled product do
// not depend on the split: the same run as one rank. Smoothed aggregation aggregates
// within each rank, so its iterations differ; its steps must still converge to the
// same solution within the Newton tolerance.
TEST(Mpi, ImplicitWithTheAssembledTangentMatchesOneRank) {
  SceneDescription scene = implicit_bar_scene();
  scene.implicit.jacobian_product = "assembled";
  // GMRES reproduces one rank to round-off. CG's iterates depend more on the order of
  // the reductions: a solve that stops one iteration apart moves the state by up to
  // its forcing tolerance (measured on 4 ranks: x 2.0e-10, v 8.9e-9, F 5.6e-8).
  // With block Jacobi it does so while the last solves run to Eisenstat-Walker's own
  // tolerance: the safeguard stops them as early as the Newton tolerance allows, and
  // the iterates' round-off then shows (measured on 4 ranks: v 1.7e-10, F 7.7e-10).
  // And with a matrix per Newton iterate: chord steps (which keep the predictor's
  // matrix where builds are costly, as here) converge linearly, so the reductions'
  // order shows at about the Newton tolerance (measured on 2 ranks: v 4.0e-9, F 1.5e-8);
  // they run below with that tolerance, and must take the same Newton iterations on
  // every rank (a build is collective).
  scene.implicit.krylov = "gmres";
  scene.implicit.forcing_safeguard = 0;
  scene.implicit.jacobian_update = "newton";
  expect_same_implicit_run(scene, 2, "assembled product, block_jacobi, GMRES");
  scene.implicit.jacobian_update = "auto";
  expect_same_implicit_run(scene, 2, "assembled product, block_jacobi, GMRES, chord steps", 1e-6);
  scene.implicit.jacobian_update = "newton";
  scene.implicit.forcing_safeguard = 0.5;
  scene.implicit.preconditioner = "jacobi";
  expect_same_implicit_run(scene, 2, "assembled product, Ifpack2 Jacobi, GMRES");
  scene.implicit.krylov = "cg";
  scene.implicit.preconditioner = "block_jacobi";
  expect_same_implicit_run(scene, 2, "assembled product, block_jacobi, CG", 1e-6);
  scene.implicit.preconditioner = "jacobi";
  expect_same_implicit_run(scene, 2, "assembled product, Ifpack2 Jacobi, CG", 1e-6);
}

TEST(Mpi, ImplicitWithSmoothedAggregationConvergesOnSeveralRanks) {
  SceneDescription scene = implicit_bar_scene();
  scene.implicit.preconditioner = "amg";
  // The ranks' solutions differ by the Newton tolerance (other aggregates, other
  // iterates): the bounds below were measured at 1e-6 (x 1.6e-8, v 7.1e-7 on 2 ranks;
  // at the default 1e-4 they are 1.5e-6 and 6.9e-5).
  scene.implicit.rtol = 1e-6;
  SimulationState spread(scene, false, MPI_COMM_WORLD);
  const SolveCounts spread_counts = implicit_steps(spread, 2);
  const Particles all = spread.particles_in_input_order();
  if (!spread.is_root()) return;
  SimulationState reference(scene, false, MPI_COMM_SELF);
  const SolveCounts reference_counts = implicit_steps(reference, 2);
  const Particles expected = reference.particles_in_input_order();
  ASSERT_EQ(spread_counts.newton.size(), 2u);
  const auto per_newton = [](const SolveCounts& c) {
    return static_cast<double>(c.gmres[0] + c.gmres[1]) / (c.newton[0] + c.newton[1]);
  };
  const Deviation d = deviation(all, expected);
  std::printf("amg, %d ranks: GMRES per Newton %.1f (one rank %.1f); max relative difference x %.3e, v %.3e\n",
              world_size(), per_newton(spread_counts), per_newton(reference_counts), d.x, d.v);
  EXPECT_LE(per_newton(spread_counts), 2.0 * per_newton(reference_counts) + 5.0);
  EXPECT_LE(d.x, 1e-6);
  EXPECT_LE(d.v, 1e-5);
}

TEST(Mpi, GeometricMultigridIsRefusedOnSeveralRanks) {
  if (world_size() == 1) GTEST_SKIP() << "one rank: every preconditioner runs";
  SceneDescription scene = implicit_crossing_scene(1e-3);
  scene.implicit.preconditioner = "gmg";
  SimulationState state(scene, false, MPI_COMM_WORLD);
  try {
    make_integrator(state);
    FAIL() << "expected a refusal";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("one MPI rank only"), std::string::npos) << e.what();
  }
}

} // namespace
} // namespace ipg

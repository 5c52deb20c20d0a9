// The sparse grid: which blocks are active, how nodes are numbered, and that leaving
// the empty space out changes no trajectory.
#include "core/frame_writer.hpp"
#include "kernels/bspline.hpp"
#include "solvers/explicit_solver.hpp"
#include "solvers/integrator_factory.hpp"
#include "solvers/simulation.hpp"
#include "test/test_helpers.hpp"
#include <algorithm>
#include <climits>
#include <cmath>
#include <filesystem>
#include <gtest/gtest.h>
#include <set>
#include <tuple>

using namespace ipg;

namespace {

class SparseGrid : public ::testing::TestWithParam<ShapeFunction> {};

template <class Shape> std::set<int> reached_blocks(const Grid& grid, const Particles& p) {
  auto x = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p.x);
  std::set<int> blocks;
  for (int q = 0; q < p.count; ++q) {
    int base[3];
    for (int d = 0; d < 3; ++d)
      base[d] = Shape::base_node(x(q, d) * grid.inv_h);
    for (int i = 0; i < Shape::support; ++i)
      for (int j = 0; j < Shape::support; ++j)
        for (int k = 0; k < Shape::support; ++k)
          blocks.insert(grid.block_id((base[0] + i) / Grid::kBlock, (base[1] + j) / Grid::kBlock,
                                      (base[2] + k) / Grid::kBlock));
  }
  return blocks;
}

std::set<int> active_blocks(const Grid& grid) {
  auto list = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), grid.slot_block);
  return std::set<int>(list.data(), list.data() + grid.active_blocks);
}

void shift_particles(Particles& p, const Vec3& by) {
  auto x = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p.x);
  for (int q = 0; q < p.count; ++q)
    for (int d = 0; d < 3; ++d)
      x(q, d) += by[d];
  Kokkos::deep_copy(p.x, x);
}

// Positions in input order (particle ids).
std::vector<double> positions(const Particles& p) {
  auto x = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p.x);
  auto id = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p.id);
  std::vector<double> out(3 * p.count);
  for (int q = 0; q < p.count; ++q)
    for (int d = 0; d < 3; ++d)
      out[3 * id(q) + d] = x(q, d);
  return out;
}

double max_relative_difference(const std::vector<double>& a, const std::vector<double>& b) {
  double worst = 0, scale = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    worst = std::max(worst, std::abs(a[i] - b[i]));
    scale = std::max(scale, std::abs(a[i]));
  }
  return worst / scale;
}

// A falling jelly cube in a box, fast enough to cross block boundaries (of 0.2) within
// 100 steps: 0.4 m explicit (0.02 s), 0.2 s implicit.
SceneDescription moving_cube(Integrator integrator) {
  const bool explicit_run = integrator == Integrator::Explicit;
  SceneDescription scene = test_support::cube_scene(2e5, explicit_run ? 2e-4 : 2e-3);
  scene.integrator = integrator;
  scene.n_grid = 40;
  scene.gravity = {0, 0, -9.8};
  const double speed = explicit_run ? 20.0 : 0.8;
  scene.shapes[0].velocity = {speed, -0.5 * speed, -speed};
  scene.shapes[0].half_size = {0.15, 0.15, 0.15};
  BoundaryCondition walls;
  walls.kind = BoundaryKind::BoundingBox;
  scene.boundary_conditions = {walls};
  return scene;
}

struct Run {
  std::vector<double> positions;
  long long layouts = 0;
  int sorts = 0; // re-sorts after the start
};

Run run(SceneDescription scene, bool dense, int steps, bool sorted = true) {
  scene.dense_grid = dense;
  scene.sort_particles = sorted;
  SimulationState state(scene);
  std::unique_ptr<TimeIntegrator> integrator = make_integrator(state);
  for (int n = 0; n < steps; ++n) {
    const StepOutcome outcome = integrator->step(n * scene.substep_dt, scene.substep_dt);
    EXPECT_TRUE(outcome.converged) << outcome.failure;
    if (!outcome.converged) break;
  }
  return {positions(state.particles), state.grid.layout_version, state.sorts};
}

template <class Shape> void check_fit(ShapeFunction shape) {
  Grid grid(30, 1.5);
  // Two separate clusters: the empty space between them stays inactive.
  Particles p = test_support::random_particles(1500, 0.2, 0.45, 5);
  Particles q = test_support::random_particles(1500, 0.9, 1.2, 6);
  Particles both;
  both.allocate(3000);
  Kokkos::deep_copy(Kokkos::subview(both.x, std::make_pair(0, 1500), Kokkos::ALL), p.x);
  Kokkos::deep_copy(Kokkos::subview(both.x, std::make_pair(1500, 3000), Kokkos::ALL), q.x);

  EXPECT_TRUE(fit_grid_to_particles(grid, shape, both));
  const long long version = grid.layout_version;
  EXPECT_EQ(active_blocks(grid), reached_blocks<Shape>(grid, both)); // exactly the stencils' blocks
  const int nb = grid.blocks_per_axis;
  EXPECT_LT(grid.active_blocks, nb * nb * nb / 4);
  EXPECT_FALSE(fit_grid_to_particles(grid, shape, both)); // nothing moved
  EXPECT_EQ(grid.layout_version, version);

  // Ids are lexicographic in (i, j, k), consecutive along z, and node_index inverts
  // node_ijk.
  long long previous = -1;
  for (int id = 0; id < grid.node_count(); ++id) {
    int i, j, k;
    grid.node_ijk(id, i, j, k);
    const long long dense = (static_cast<long long>(i) * 1000 + j) * 1000 + k;
    EXPECT_GT(dense, previous) << "node " << id;
    previous = dense;
    EXPECT_EQ(grid.node_index(i, j, k), id);
    EXPECT_EQ(grid.find_node(i, j, k), id);
    const int next = grid.find_node(i, j, k + 1); // z-lines run on across blocks
    if (next >= 0) {
      EXPECT_EQ(next, id + 1);
    }
  }
  EXPECT_EQ(grid.find_node(0, 15, 15), -1); // between the clusters' x ranges: inactive
  EXPECT_EQ(grid.find_node(-1, 5, 5), -1);

  shift_particles(both, vec3(0.1, 0.0, -0.05));
  EXPECT_TRUE(fit_grid_to_particles(grid, shape, both));
  EXPECT_GT(grid.layout_version, version);
  EXPECT_EQ(active_blocks(grid), reached_blocks<Shape>(grid, both));
}

} // namespace

TEST_P(SparseGrid, FitActivatesExactlyTheBlocksStencilsReach) {
  if (GetParam() == ShapeFunction::CubicBSpline)
    check_fit<CubicBSpline>(GetParam());
  else
    check_fit<QuadraticBSpline>(GetParam());
}

INSTANTIATE_TEST_SUITE_P(Shapes, SparseGrid,
                         ::testing::Values(ShapeFunction::QuadraticBSpline, ShapeFunction::CubicBSpline));

// Same particles, same order of every sum: the sparse run equals the dense one bit for bit.
// The default run (sparse grid, particles sorted into block order) against a dense
// grid with the particles in input order, compared particle id by particle id. The
// bins visit particles in id order, so however they are stored (in input order, sorted
// once, sorted again at every step whose bins are out of order) the result is the same
// to the last bit.
void expect_same_trajectory(Integrator integrator, const char* label) {
  const SceneDescription scene = moving_cube(integrator);
  SceneDescription resorting = scene;
  resorting.resort_breaks = 1e-9; // at the first particle out of place
  const Run sparse = run(scene, false, 100), dense = run(scene, true, 100, false),
            unsorted = run(scene, false, 100, false), resorted = run(resorting, false, 100);
  const double difference = max_relative_difference(dense.positions, sparse.positions);
  std::printf("%s, 100 steps: max relative position difference %.3e against dense unsorted, %.3e against "
              "sparse unsorted, %.3e against %d re-sorts; %lld sparse layouts\n",
              label, difference, max_relative_difference(unsorted.positions, sparse.positions),
              max_relative_difference(resorted.positions, sparse.positions), resorted.sorts, sparse.layouts);
  EXPECT_GT(sparse.layouts, 3); // the body did cross blocks
  EXPECT_EQ(dense.layouts, 1);
  EXPECT_EQ(unsorted.layouts, sparse.layouts);
  EXPECT_EQ(difference, 0.0);
  EXPECT_GT(resorted.sorts, 3);
  EXPECT_TRUE(unsorted.positions == sparse.positions);
  EXPECT_TRUE(resorted.positions == sparse.positions);
}

TEST(SparseGridRun, ExplicitTrajectoryEqualsDenseUnsortedRun) {
  expect_same_trajectory(Integrator::Explicit, "explicit");
}

TEST(SparseGridRun, ImplicitTrajectoryEqualsDenseUnsortedRun) {
  expect_same_trajectory(Integrator::Implicit, "implicit");
}

// Sorting stores the particles block by block and keeps every particle's id.
TEST(SparseGridRun, SortingIsAPermutationInBlockOrder) {
  SceneDescription scene = moving_cube(Integrator::Explicit);
  SimulationState sorted(scene);
  scene.sort_particles = false;
  const SimulationState unsorted(scene);
  EXPECT_EQ(positions(sorted.particles), positions(unsorted.particles)); // same particles per id
  auto id = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), sorted.particles.id);
  std::vector<int> ids(id.data(), id.data() + id.extent(0));
  std::sort(ids.begin(), ids.end());
  for (int q = 0; q < static_cast<int>(ids.size()); ++q)
    ASSERT_EQ(ids[q], q);
  // Stored order: the bins of the sorted particles are the identity.
  sorted.fit_grid();
  auto order = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), sorted.bins.order);
  int out_of_place = 0;
  for (int q = 0; q < sorted.particles.count; ++q)
    out_of_place += order(q) != q;
  EXPECT_EQ(out_of_place, 0);
  int moved = 0;
  for (int q = 0; q < sorted.particles.count; ++q)
    moved += id(q) != q;
  EXPECT_GT(moved, sorted.particles.count / 2); // the filling's order is not block order
  EXPECT_EQ(sorted.bins.order_breaks, 0);

  // Particles mixed across blocks (every tenth moved 0.3 m): out of order until sorted again.
  auto x = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), sorted.particles.x);
  for (int q = 0; q < sorted.particles.count; q += 10)
    x(q, 0) += 0.3;
  Kokkos::deep_copy(sorted.particles.x, x);
  const std::vector<double> mixed = positions(sorted.particles);
  sorted.fit_grid();
  EXPECT_GT(sorted.bins.order_breaks, sorted.particles.count / 20);
  sorted.sort_particles();
  sorted.fit_grid();
  EXPECT_EQ(sorted.bins.order_breaks, 0);
  EXPECT_EQ(positions(sorted.particles), mixed);
  EXPECT_EQ(sorted.sorts, 1);

  // A dense run stays dense although sorting fitted the grid to the particles.
  scene.sort_particles = true;
  scene.dense_grid = true;
  SimulationState dense(scene);
  dense.fit_grid();
  EXPECT_EQ(dense.grid.active_blocks, dense.grid.block_count());
}

// Frames are written in input order, whatever order the particles are stored in.
TEST(SparseGridRun, FramesAreWrittenInInputOrder) {
  SceneDescription scene = moving_cube(Integrator::Explicit);
  scene.frame_num = 0; // frame 0 only: the initial state
  scene.sort_particles = false;
  const SimulationState input_order(scene);
  auto x = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), input_order.particles.x);
  scene.sort_particles = true;
  const std::string out = (std::filesystem::temp_directory_path() / "ipg_sparse_grid_frames").string();
  std::filesystem::remove_all(out);
  RunOptions options;
  options.out_dir = out;
  options.progress = false;
  run_simulation(scene, options);
  const FrameRead frame = read_frame(out + "/frames/frame_000000.h5");
  ASSERT_EQ(frame.x.size(), 3u * input_order.particles.count);
  for (int q = 0; q < input_order.particles.count; ++q)
    for (int d = 0; d < 3; ++d)
      ASSERT_EQ(frame.x[3 * q + d], x(q, d)) << "particle " << q;
  std::filesystem::remove_all(out);
}

// A fast body flying into space no particle has touched: the blocks it enters are
// created, those it leaves dropped, and P2G / G2P conserve mass and momentum throughout.
TEST(SparseGridRun, BodyMovingIntoEmptySpaceConservesMassAndMomentum) {
  SceneDescription scene = test_support::cube_scene(1e5, 2e-4);
  scene.n_grid = 40; // h = 0.05: blocks of 0.2
  scene.shapes[0].velocity = {6.0, -4.0, 3.0};
  scene.shapes[0].half_size = {0.15, 0.15, 0.15};
  scene.shapes[0].center = {0.6, 1.4, 0.7};
  SimulationState state(scene);
  ExplicitSolver solver(state);
  const MomentumTotals before = particle_momentum(state.particles, scene.shape_function, state.grid.h);
  for (int n = 0; n < 200; ++n) { // 0.04 s: 0.24 m along x
    ASSERT_TRUE(solver.step(n * 2e-4, 2e-4).converged);
    const MomentumTotals on_grid = grid_momentum(state.grid, state.fields, true);
    ASSERT_NEAR(on_grid.mass, before.mass, 1e-12 * before.mass) << "step " << n;
  }
  const MomentumTotals after = particle_momentum(state.particles, scene.shape_function, state.grid.h);
  const double p_scale = before.mass * 8.0;
  for (int d = 0; d < 3; ++d)
    EXPECT_NEAR(after.linear[d], before.linear[d], 1e-12 * p_scale) << "axis " << d;
  EXPECT_GT(state.grid.layout_version, 2);
  std::printf("%lld layouts, %d active blocks at the end\n", state.grid.layout_version, state.grid.active_blocks);
}

// n = 1024: a dense grid's 1025^3 nodes would need 1.1e9 x 17 doubles, about 147 GB.
TEST(SparseGridRun, HugeGridWithSmallBodyRunsInBothIntegrators) {
  for (Integrator integrator : {Integrator::Explicit, Integrator::Implicit}) {
    SceneDescription scene = test_support::cube_scene(1e5, integrator == Integrator::Explicit ? 2e-5 : 2e-4);
    scene.integrator = integrator;
    scene.n_grid = 1024;
    scene.gravity = {0, 0, -9.8};
    scene.shapes[0].half_size = {0.01, 0.01, 0.01};
    const double dense_bytes = std::pow(scene.n_grid + 1.0, 3) * 17 * sizeof(double);
    ASSERT_GT(dense_bytes, 24.0 * (1 << 30));
    SimulationState state(scene);
    std::unique_ptr<TimeIntegrator> solver = make_integrator(state);
    for (int n = 0; n < 5; ++n)
      ASSERT_TRUE(solver->step(n * scene.substep_dt, scene.substep_dt).converged);
    EXPECT_GT(state.particles.count, 1000);
    EXPECT_LT(state.grid.node_count(), 20000);
    EXPECT_LT(state.fields.mass.extent(0), 40000u);
    auto z = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), state.particles.v);
    EXPECT_LT(z(0, 2), 0.0); // it fell
  }
}

TEST(SparseGridLimits, BlockSetTooLargeForIntNodeIdsIsRefused) {
  // n = 1300: 326^3 blocks, 2.2e9 nodes when all are active, past INT_MAX.
  Grid grid(1300, 2.0);
  EXPECT_THROW(grid.activate_all(), std::length_error);
  // n = 1024 dense is 1.1e9 nodes: numbered (nothing but the layout is allocated here).
  EXPECT_LT(static_cast<long long>(Grid(1024, 2.0).block_count()) * Grid::kBlockNodes, INT_MAX);
}

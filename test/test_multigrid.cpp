// Multigrid and the assembled product: the grid hierarchy's prolongator, the gmg
// V-cycle's reused patterns, the node-block tangent, rigid-body modes, and iteration
// counts on a stiff problem.
#include "kernels/grid_hierarchy.hpp"
#include "solvers/implicit_solver.hpp"
#include "solvers/multigrid_preconditioner.hpp"
#include "solvers/newmark_problem.hpp"
#include "solvers/simulation.hpp"
#include "test/test_helpers.hpp"
#include <Tpetra_Core.hpp>
#include <Tpetra_Vector.hpp>
#include <cmath>
#include <gtest/gtest.h>
#include <map>
#include <random>

using namespace ipg;

namespace {

// A ragged cloud of fine nodes: a box with a corner cut away.
std::vector<NodeIndex3> ragged_box(int n) {
  std::vector<NodeIndex3> nodes;
  for (int i = 3; i < 3 + n; ++i)
    for (int j = 5; j < 5 + n; ++j)
      for (int k = 2; k < 2 + n / 2; ++k)
        if (!(i > n && j > n)) nodes.push_back({i, j, k});
  return nodes;
}

double linear_field(const double x[3], int component) {
  const double a[3][4] = {{0.3, 1.0, -2.0, 0.5}, {-1.2, 0.25, 0.75, 3.0}, {2.0, -0.5, 1.5, -1.0}};
  return a[component][0] + a[component][1] * x[0] + a[component][2] * x[1] + a[component][3] * x[2];
}

SceneDescription stiff_bar(double E, double dt) {
  SceneDescription scene = test_support::cube_scene(E, dt);
  scene.integrator = Integrator::Implicit;
  scene.n_grid = 40; // h = 0.05
  scene.gravity = {0, 0, -9.8};
  scene.shapes[0].center = {1.0, 1.0, 1.0};
  scene.shapes[0].half_size = {0.4, 0.15, 0.15};
  scene.shapes[0].velocity = {0, 0, -0.5};
  BoundaryCondition clamp; // one end held: a cantilever
  clamp.kind = BoundaryKind::Cuboid;
  clamp.point = {0.6, 1.0, 1.0};
  clamp.size = {0.06, 0.2, 0.2};
  scene.boundary_conditions = {clamp};
  return scene;
}

struct IterationCounts {
  int steps = 0;
  long long newton = 0, gmres = 0;
  double per_newton() const { return newton > 0 ? static_cast<double>(gmres) / newton : 0.0; }
};

IterationCounts run_steps(SceneDescription scene, int steps) {
  SimulationState state(scene);
  auto solver = make_implicit_solver(state);
  IterationCounts counts;
  for (int n = 0; n < steps; ++n) {
    const StepOutcome out = solver->step(n * scene.substep_dt, scene.substep_dt);
    EXPECT_TRUE(out.converged) << scene.implicit.preconditioner << ": " << out.failure;
    if (!out.converged) break;
    ++counts.steps;
    counts.newton += out.newton_iterations;
    counts.gmres += out.linear_iterations;
  }
  return counts;
}

// An SPD node-block matrix on `nodes`: a 27-point vector stencil (each component
// coupled to its neighbours' same and other components) plus a mass shift.
Teuchos::RCP<Tpetra::CrsMatrix<double>> node_block_stencil(const std::vector<NodeIndex3>& nodes) {
  using GO = Tpetra::Map<>::global_ordinal_type;
  std::map<NodeIndex3, GO> index;
  for (std::size_t i = 0; i < nodes.size(); ++i)
    index[nodes[i]] = static_cast<GO>(i);
  auto comm = Tpetra::getDefaultComm();
  auto map = Teuchos::rcp(new Tpetra::Map<>(3 * nodes.size(), 0, comm));
  auto matrix = Teuchos::rcp(new Tpetra::CrsMatrix<double>(map, 81));
  for (std::size_t i = 0; i < nodes.size(); ++i)
    for (int a = 0; a < 3; ++a) {
      std::vector<GO> columns;
      std::vector<double> values;
      double diagonal = 1.0; // the mass shift
      for (int di = -1; di <= 1; ++di)
        for (int dj = -1; dj <= 1; ++dj)
          for (int dk = -1; dk <= 1; ++dk) {
            const auto it = index.find({nodes[i][0] + di, nodes[i][1] + dj, nodes[i][2] + dk});
            if (it == index.end() || it->second == static_cast<GO>(i)) continue;
            const int offset[3] = {di, dj, dk};
            for (int b = 0; b < 3; ++b) {
              // Symmetric: the (a, b) coupling of i to j equals the (b, a) of j to i.
              const double value = a == b ? -1.0 : -0.2 * offset[a] * offset[b];
              columns.push_back(3 * it->second + b);
              values.push_back(value);
              diagonal += std::abs(value);
            }
          }
      columns.push_back(3 * static_cast<GO>(i) + a);
      values.push_back(diagonal);
      matrix->insertGlobalValues(3 * static_cast<GO>(i) + a, columns, values);
    }
  matrix->fillComplete();
  return matrix;
}

} // namespace

// gmg keeps the coarse matrices' patterns over numeric set-ups: after the fine values
// change, the reused V-cycle must equal one built from scratch on the new values
// (lambda_max given, so that the power iterations' starting vectors do not matter).
// Twice: new values on the same nonzeros, then stored zeros of the stencil (the
// couplings -0.2 o_a o_b with a zero offset) made nonzero, which Tpetra's kept RAP
// pattern lacks.
TEST(GridMultigrid, ReusedPatternsMatchFreshSetUp) {
  const std::vector<NodeIndex3> nodes = ragged_box(12);
  auto matrix = node_block_stencil(nodes);
  MultigridLayout layout;
  layout.nodes = nodes;
  layout.fixed.assign(3 * nodes.size(), 0);
  layout.h = 0.05;
  Teuchos::ParameterList overrides;
  overrides.set("coarse size", 30);
  overrides.sublist("smoother").set("chebyshev: max eigenvalue", 4.0);
  overrides.sublist("coarsest smoother").set("chebyshev: max eigenvalue", 4.0);
  PhaseTimers timers;
  MultigridPreconditioner reused("gmg", overrides, timers);
  reused.set_layout(matrix, layout);
  reused.compute();
  const auto map = matrix->getRowMap();
  Tpetra::Vector<double> b(map), before(map), after(map), fresh_result(map);
  b.randomize();
  reused.node_block_operator()->apply(b, before);
  for (const char* change : {"diagonal shift", "stored zeros filled"}) {
    matrix->resumeFill();
    for (std::size_t r = 0; r < matrix->getNodeNumRows(); ++r) {
      const int row = static_cast<int>(r);
      if (std::string(change) == "diagonal shift") { // row-dependent, still SPD
        const double shift = 5.0 + 40.0 * static_cast<double>(r % 7);
        const int column = matrix->getColMap()->getLocalElement(map->getGlobalElement(row));
        matrix->sumIntoLocalValues(row, 1, &shift, &column);
        continue;
      }
      const std::size_t n = matrix->getNumEntriesInLocalRow(row);
      Teuchos::Array<int> columns(n);
      Teuchos::Array<double> values(n);
      std::size_t count = 0;
      matrix->getLocalRowCopy(row, columns(), values(), count);
      for (std::size_t k = 0; k < count; ++k)
        if (values[k] == 0.0) { // symmetric: the (b, a) coupling back is a stored zero too
          const double filled = -0.1;
          matrix->replaceLocalValues(row, 1, &filled, &columns[k]);
        }
    }
    matrix->fillComplete();
    reused.compute();
    reused.node_block_operator()->apply(b, after);
    MultigridPreconditioner fresh("gmg", overrides, timers);
    fresh.set_layout(matrix, layout);
    fresh.compute();
    fresh.node_block_operator()->apply(b, fresh_result);
    Tpetra::Vector<double> difference(fresh_result, Teuchos::Copy);
    difference.update(1.0, after, -1.0);
    const double scale = fresh_result.norm2(), reuse_error = difference.norm2();
    difference.update(1.0, before, -1.0, after, 0.0); // the values did change the cycle
    std::printf("%s: |b| %.3e, |V b| %.3e; reused against fresh %.2e, before against after %.2e\n", change,
                b.norm2(), scale, reuse_error, difference.norm2());
    EXPECT_LT(reuse_error, 1e-12 * scale) << change;
    EXPECT_GT(difference.norm2(), 1e-3 * scale) << change;
    Tpetra::deep_copy(before, after);
  }
}

// Trilinear prolongation from 2h to h reproduces every linear field exactly, on
// every level of the hierarchy, whatever the shape of the active node set; Dirichlet
// components get zero rows, and no coarse unknown is left without a fine one.
TEST(GridHierarchy, ProlongatorReproducesLinearFields) {
  const std::vector<NodeIndex3> fine = ragged_box(12);
  std::vector<char> fixed(3 * fine.size(), 0);
  fixed[3 * 7 + 1] = 1;
  const double h = 0.05;
  const std::vector<HierarchyLevel> levels = build_grid_hierarchy(fine, h, fixed, 10, 30);
  ASSERT_GE(levels.size(), 3u);
  for (std::size_t l = 1; l < levels.size(); ++l) {
    const HierarchyLevel &coarse = levels[l], &finer = levels[l - 1];
    EXPECT_LT(coarse.unknowns, finer.unknowns);
    std::vector<double> values(coarse.unknowns);
    for (std::size_t c = 0; c < coarse.nodes.size(); ++c) {
      const double x[3] = {coarse.nodes[c][0] * coarse.spacing, coarse.nodes[c][1] * coarse.spacing,
                           coarse.nodes[c][2] * coarse.spacing};
      for (int a = 0; a < 3; ++a)
        if (coarse.unknown[3 * c + a] >= 0) values[coarse.unknown[3 * c + a]] = linear_field(x, a);
    }
    const std::vector<double> interpolated = prolongate(coarse.prolongator, values);
    ASSERT_EQ(static_cast<int>(interpolated.size()), finer.unknowns);
    double worst = 0;
    for (std::size_t f = 0; f < finer.nodes.size(); ++f) {
      const double x[3] = {finer.nodes[f][0] * finer.spacing, finer.nodes[f][1] * finer.spacing,
                           finer.nodes[f][2] * finer.spacing};
      for (int a = 0; a < 3; ++a) {
        const int u = finer.unknown[3 * f + a];
        if (u < 0) continue;
        if (l == 1 && fixed[3 * f + a]) {
          EXPECT_EQ(interpolated[u], 0.0);
          continue;
        }
        worst = std::max(worst, std::abs(interpolated[u] - linear_field(x, a)));
      }
    }
    EXPECT_LT(worst, 1e-12) << "level " << l;
    // Every coarse unknown is used (no zero column), and each active fine row's
    // weights sum to one (constants are reproduced too).
    std::vector<int> used(coarse.unknowns, 0);
    for (int row = 0; row < coarse.prolongator.rows; ++row) {
      double sum = 0;
      for (std::size_t k = coarse.prolongator.row_offsets[row]; k < coarse.prolongator.row_offsets[row + 1]; ++k) {
        sum += coarse.prolongator.values[k];
        used[coarse.prolongator.column_index[k]] = 1;
      }
      const bool empty = coarse.prolongator.row_offsets[row] == coarse.prolongator.row_offsets[row + 1];
      if (!empty) {
        EXPECT_NEAR(sum, 1.0, 1e-14);
      }
    }
    for (int c = 0; c < coarse.unknowns; ++c)
      EXPECT_EQ(used[c], 1) << "coarse unknown " << c << " on level " << l;
  }
  EXPECT_LE(levels.back().unknowns, 30 + 3 * 8 * 8); // stopped near the requested size
}

// The node-block tangent: on the free components it is the free-DOF tangent, its
// fixed components are decoupled, and without Dirichlet nodes the stiffness part
// (H minus the mass term) annihilates the six rigid-body modes at the rest state.
TEST(NodeBlockTangent, MatchesFreeLayoutAndAnnihilatesRigidModes) {
  for (bool with_wall : {false, true}) {
    SceneDescription scene = test_support::cube_scene(1e5, 2e-3);
    scene.shapes[0].half_size = {0.12, 0.12, 0.12};
    if (with_wall) {
      BoundaryCondition wall;
      wall.kind = BoundaryKind::SurfaceCollider;
      wall.surface = SurfaceType::Slip;
      wall.point = {1.0, 1.0, 1.1};
      wall.normal = {0, 0, 1};
      scene.boundary_conditions = {wall};
    }
    SimulationState state(scene);
    PhaseTimers timers;
    NewmarkProblem problem(state, timers);
    problem.begin_step(0.0, scene.substep_dt);
    const int n = problem.free_dofs(), nodes = problem.free_nodes();
    FreeVector x("x", n);
    problem.predictor(x);
    problem.setup_jacobian(x, "amg");
    const TangentPattern free_pattern = problem.tangent_pattern(MatrixLayout::FreeDofs);
    const TangentPattern block_pattern = problem.tangent_pattern(MatrixLayout::NodeBlocks);
    ASSERT_EQ(block_pattern.rows, 3 * nodes);
    DeviceView<double*> free_values("free", free_pattern.nonzeros), block_values("block", block_pattern.nonzeros);
    problem.assemble(free_pattern, free_values, true);
    problem.assemble(block_pattern, block_values, true);
    auto product = [](const TangentPattern& p, const DeviceView<double*>& v, const FreeVector& in,
                      const FreeVector& out) {
      for (int r = 0; r < p.rows; ++r) {
        double s = 0;
        for (std::size_t k = p.row_offsets(r); k < p.row_offsets(r + 1); ++k)
          s += v(k) * in(p.columns(k));
        out(r) = s;
      }
    };
    std::mt19937 rng(11);
    std::normal_distribution<double> normal(0, 1);
    FreeVector p("p", n), y_free("y_free", n), y_back("y_back", n), p_blocks("pb", 3 * nodes),
        y_blocks("yb", 3 * nodes);
    for (int i = 0; i < n; ++i)
      p(i) = normal(rng);
    product(free_pattern, free_values, p, y_free);
    problem.to_node_blocks(p, p_blocks);
    product(block_pattern, block_values, p_blocks, y_blocks);
    problem.from_node_blocks(y_blocks, y_back);
    double err = 0, ref = 0;
    for (int i = 0; i < n; ++i) {
      err += (y_back(i) - y_free(i)) * (y_back(i) - y_free(i));
      ref += y_free(i) * y_free(i);
    }
    EXPECT_LT(std::sqrt(err / ref), 1e-13);
    const std::vector<char> fixed = problem.fixed_components();
    int fixed_count = 0;
    for (int r = 0; r < 3 * nodes; ++r) {
      if (!fixed[r]) continue;
      ++fixed_count;
      for (std::size_t k = block_pattern.row_offsets(r); k < block_pattern.row_offsets(r + 1); ++k) {
        if (block_pattern.columns(k) != r) {
          EXPECT_EQ(block_values(k), 0.0);
        }
      }
    }
    EXPECT_EQ(fixed_count > 0, with_wall);
    if (with_wall) continue;
    // Rigid-body modes: (H - M / (beta dt^2)) r = K r = 0 at F = I.
    std::vector<double> modes(6 * 3 * nodes);
    rigid_body_modes(fine_level(problem.free_node_coordinates(), problem.grid_spacing()), modes.data());
    const double mass_scale = 1.0 / (scene.implicit.beta * scene.substep_dt * scene.substep_dt);
    auto mass = state.fields.mass;
    const std::vector<NodeIndex3> coordinates = problem.free_node_coordinates();
    for (int m = 0; m < 6; ++m) {
      FreeVector r("r", 3 * nodes), hr("hr", 3 * nodes);
      for (int i = 0; i < 3 * nodes; ++i)
        r(i) = modes[m * 3 * nodes + i];
      product(block_pattern, block_values, r, hr);
      double residual = 0, scale = 0;
      for (int f = 0; f < nodes; ++f) {
        const auto& c = coordinates[f];
        const double node_mass = mass(state.grid.node_index(c[0], c[1], c[2]));
        for (int a = 0; a < 3; ++a) {
          const double stiffness_part = hr(3 * f + a) - node_mass * mass_scale * r(3 * f + a);
          residual = std::max(residual, std::abs(stiffness_part));
          scale = std::max(scale, std::abs(hr(3 * f + a)));
        }
      }
      EXPECT_LT(residual, 1e-9 * scale) << "mode " << m;
    }
  }
}

// The assembled product and the matrix-free one are the same operator: the same
// step converges to the same state with the same Newton iterations (and, block
// Jacobi read from the assembled matrix or summed over the particles, the same
// preconditioner: the same Krylov iterations).
TEST(AssembledProduct, SameStepAsMatrixFree) {
  std::vector<double> positions[2];
  int newton[2] = {0, 0};
  long krylov[2] = {0, 0};
  const char* modes[2] = {"matrix_free", "assembled"};
  for (int m = 0; m < 2; ++m) {
    SceneDescription scene = stiff_bar(1e6, 5e-3);
    scene.implicit.jacobian_product = modes[m];
    scene.implicit.preconditioner = "block_jacobi";
    scene.implicit.rtol = 1e-10;
    // A matrix per Newton iterate: chord steps keep the predictor's matrix only where
    // builds are assemblies (keep_jacobian), which would make the iterates differ.
    scene.implicit.jacobian_update = "newton";
    SimulationState state(scene);
    auto solver = make_implicit_solver(state);
    for (int n = 0; n < 3; ++n) {
      const StepOutcome out = solver->step(n * 5e-3, 5e-3);
      ASSERT_TRUE(out.converged) << modes[m] << ": " << out.failure;
      newton[m] += out.newton_iterations;
      krylov[m] += out.linear_iterations;
    }
    auto x = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), state.particles.x);
    positions[m].assign(x.data(), x.data() + 3 * state.particles.count);
  }
  double worst = 0;
  for (std::size_t i = 0; i < positions[0].size(); ++i)
    worst = std::max(worst, std::abs(positions[0][i] - positions[1][i]));
  std::printf(
      "assembled vs matrix-free product: max position difference %.2e, Newton %d vs %d, Krylov %ld vs %ld\n",
      worst, newton[0], newton[1], krylov[0], krylov[1]);
  EXPECT_LT(worst, 1e-9);
  EXPECT_LE(std::abs(newton[0] - newton[1]), 1);
  EXPECT_LE(std::abs(krylov[0] - krylov[1]), 2 * std::max(newton[0], newton[1]));
}

// The point of multigrid: on a stiff problem at a large step (E = 1e7, dt = 1e-2, a
// clamped bar 38 cells long) block Jacobi needs over 90 GMRES iterations per Newton
// iteration, both multigrid preconditioners at most 15 (the bound).
TEST(Multigrid, IterationsStayLowOnStiffProblem) {
  const int steps = 2;
  std::map<std::string, IterationCounts> counts;
  for (const char* kind : {"block_jacobi", "amg", "gmg"}) {
    SceneDescription scene = stiff_bar(1e7, 1e-2);
    scene.n_grid = 64; // h = 1/32: 38 cells along the bar
    scene.shapes[0].half_size = {0.6, 0.12, 0.12};
    scene.boundary_conditions[0].point = {0.4, 1.0, 1.0};
    scene.implicit.preconditioner = kind;
    scene.implicit.gmres_max_iters = 2000;
    // GMRES for all three, so that only the preconditioner differs (block Jacobi with
    // CG, `krylov: auto`'s choice for it, averages 88.2 here).
    scene.implicit.krylov = "gmres";
    // The counts below were measured at this tolerance (the default until 1e-4 took
    // the tight last Newton solve away: block Jacobi then averages 88.8).
    scene.implicit.rtol = 1e-6;
    // And with full last solves (the forcing safeguard's early stops take block
    // Jacobi to 76.8, multigrid to 6.8-6.9: they measure the tolerance, not the
    // preconditioner).
    scene.implicit.forcing_safeguard = 0;
    // And a matrix per Newton iterate (chord steps, which keep the predictor's matrix
    // where builds are assemblies, take block Jacobi to 79.2: more, shorter solves).
    scene.implicit.jacobian_update = "newton";
    counts[kind] = run_steps(scene, steps);
    std::printf("%-12s %d steps, %lld Newton, %lld GMRES, %.1f GMRES per Newton\n", kind, counts[kind].steps,
                counts[kind].newton, counts[kind].gmres, counts[kind].per_newton());
    EXPECT_EQ(counts[kind].steps, steps) << kind;
  }
  // Measured: block Jacobi 96.3 per Newton, amg 10.0, gmg 11.9 (post-smoothing only;
  // 8.0 smoothing before and after), 6 Newton iterations each (with Ifpack2's default
  // 10 power iterations for the Chebyshev smoothers' lambda_max and degree 2: amg 19,
  // gmg 16.6; block Jacobi needed 102 while nodes with round-off mass were free DOFs,
  // see NewmarkParameters::mass_floor).
  EXPECT_GT(counts["block_jacobi"].per_newton(), 90.0);
  for (const char* kind : {"amg", "gmg"}) {
    EXPECT_LE(counts[kind].per_newton(), 15.0) << kind;
    EXPECT_GT(counts["block_jacobi"].per_newton(), 5.0 * counts[kind].per_newton()) << kind;
  }
}

// preconditioner_update "lagged": gmg's set-up from an earlier step serves later
// steps while the layout and dt stay (fewer builds than steps, where "step" builds
// once per step), and the steps still converge to the same solution.
TEST(Multigrid, LaggedPreconditionerServesLaterSteps) {
  const int steps = 6;
  std::vector<double> positions[2];
  int builds[2] = {0, 0};
  const char* modes[2] = {"step", "lagged"};
  for (int m = 0; m < 2; ++m) {
    SceneDescription scene = stiff_bar(1e6, 5e-3);
    scene.implicit.preconditioner = "gmg";
    scene.implicit.preconditioner_update = modes[m];
    scene.implicit.rtol = 1e-9;
    SimulationState state(scene);
    auto solver = make_implicit_solver(state);
    for (int n = 0; n < steps; ++n) {
      const StepOutcome out = solver->step(n * 5e-3, 5e-3);
      ASSERT_TRUE(out.converged) << modes[m] << ": " << out.failure;
      builds[m] += out.preconditioner_builds;
    }
    positions[m] = host_rows_by_id(state.particles.x, state.particles);
  }
  double worst = 0, extent = 0;
  for (std::size_t i = 0; i < positions[0].size(); ++i) {
    worst = std::max(worst, std::abs(positions[0][i] - positions[1][i]));
    extent = std::max(extent, std::abs(positions[0][i]));
  }
  std::printf("lagged vs per-step preconditioner: %d vs %d builds in %d steps, max position difference %.2e\n",
              builds[1], builds[0], steps, worst);
  EXPECT_EQ(builds[0], steps);
  EXPECT_GE(builds[1], 1);
  EXPECT_LT(builds[1], builds[0]);
  EXPECT_LT(worst, 1e-8 * extent);
}

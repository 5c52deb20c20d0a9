#include "solvers/multigrid_preconditioner.hpp"
#include <MueLu_CreateTpetraPreconditioner.hpp>
#include <MueLu_HierarchyUtils.hpp>
#include <MueLu_ParameterListInterpreter.hpp>
#include <MueLu_TpetraOperator.hpp>
#include <MueLu_Utilities.hpp>
#include <stdexcept>

namespace ipg {

namespace {

using Scalar = double;
using LO = Tpetra::Map<>::local_ordinal_type;
using GO = Tpetra::Map<>::global_ordinal_type;
using NO = Tpetra::Map<>::node_type;
using TpetraMapType = Tpetra::Map<LO, GO, NO>;
using CrsMatrix = Tpetra::CrsMatrix<Scalar, LO, GO, NO>;
using MultiVector = Tpetra::MultiVector<Scalar, LO, GO, NO>;
using MueLuOperator = MueLu::TpetraOperator<Scalar, LO, GO, NO>;

Teuchos::ParameterList chebyshev_smoother() {
  Teuchos::ParameterList p;
  p.set("chebyshev: degree", 4);
  p.set("chebyshev: ratio eigenvalue", 7.0);
  p.set("chebyshev: zero starting solution", true);
  // Ifpack2's default 10 power iterations sometimes underestimate lambda_max by more
  // than its 1.1 boost: the smoother then amplifies the top modes and GMRES stalls
  // (stiff_impulse, 27 per cell, k = 20: one step took 2597 GMRES iterations, 28 with
  // 40 power iterations, for 0.03 s more set-up per step).
  p.set("chebyshev: eigenvalue max iterations", 40);
  return p;
}

Teuchos::ParameterList default_parameters(const std::string& kind) {
  Teuchos::ParameterList p;
  p.set("verbosity", "none");
  p.set("number of equations", 3);
  p.set("problem: symmetric", true);
  p.set("transpose: use implicit", true);
  p.set("smoother: type", "CHEBYSHEV");
  p.set("smoother: params", chebyshev_smoother());
  p.set("coarse: type", "KLU2");
  if (kind == "amg") {
    p.set("multigrid algorithm", "sa");
    p.set("max levels", 10);
    p.set("coarse: max size", 1500);
    p.set("aggregation: type", "uncoupled");
    p.set("aggregation: drop tol", 0.0);
  } else {
    // The levels are ours (user prolongators): MueLu only forms P^T A P and smooths.
    // The coarsest matrix may be semi-definite (see kernels/grid_hierarchy.cpp), so
    // it gets a stronger Chebyshev smoother instead of a factorisation.
    p.set("multigrid algorithm", "unsmoothed");
    p.set("coarse: max size", 1);
    p.set("coarse: type", "CHEBYSHEV");
    Teuchos::ParameterList coarse = chebyshev_smoother();
    coarse.set("chebyshev: degree", 6);
    coarse.set("chebyshev: ratio eigenvalue", 30.0);
    p.set("coarse: params", coarse);
  }
  return p;
}

Teuchos::RCP<MultiVector> rigid_body_vectors(const Teuchos::RCP<const TpetraMapType>& map,
                                             const HierarchyLevel& level) {
  auto modes = Teuchos::rcp(new MultiVector(map, 6));
  auto view = modes->getLocalViewHost(Tpetra::Access::OverwriteAll);
  std::vector<double> values(6 * static_cast<std::size_t>(level.unknowns));
  rigid_body_modes(level, values.data());
  for (int m = 0; m < 6; ++m)
    for (int r = 0; r < level.unknowns; ++r)
      view(r, m) = values[static_cast<std::size_t>(m) * level.unknowns + r];
  return modes;
}

Teuchos::RCP<CrsMatrix> prolongator_matrix(const Prolongator& p, const Teuchos::RCP<const TpetraMapType>& fine,
                                           const Teuchos::RCP<const TpetraMapType>& coarse) {
  using local_graph = CrsMatrix::local_graph_device_type;
  typename local_graph::row_map_type::non_const_type rows("gmg.P.rows", p.rows + 1);
  typename local_graph::entries_type::non_const_type columns("gmg.P.columns", p.column_index.size());
  CrsMatrix::local_matrix_device_type::values_type values("gmg.P.values", p.values.size());
  auto rows_h = Kokkos::create_mirror_view(rows);
  auto columns_h = Kokkos::create_mirror_view(columns);
  auto values_h = Kokkos::create_mirror_view(values);
  for (int r = 0; r <= p.rows; ++r)
    rows_h(r) = p.row_offsets[r];
  for (std::size_t k = 0; k < p.column_index.size(); ++k) {
    columns_h(k) = p.column_index[k];
    values_h(k) = p.values[k];
  }
  Kokkos::deep_copy(rows, rows_h);
  Kokkos::deep_copy(columns, columns_h);
  Kokkos::deep_copy(values, values_h);
  auto matrix = Teuchos::rcp(new CrsMatrix(fine, coarse, rows, columns, values));
  matrix->fillComplete(coarse, fine);
  return matrix;
}

} // namespace

struct MultigridPreconditioner::Impl {
  std::string kind;
  Teuchos::ParameterList overrides;
  PhaseTimers& timers;
  Teuchos::RCP<CrsMatrix> matrix;
  MultigridLayout layout;
  Teuchos::RCP<MueLuOperator> hierarchy;
  bool fresh_layout = true;
  Teuchos::ParameterList cached_parameters; // per layout: prolongators, near-null spaces
  // Kept alive for MueLu's user data.
  std::vector<Teuchos::RCP<const TpetraMapType>> level_maps;
  Impl(std::string k, const Teuchos::ParameterList& o, PhaseTimers& t)
      : kind(std::move(k)), overrides(o), timers(t) {}

  Teuchos::ParameterList parameters() {
    Teuchos::ParameterList p = default_parameters(kind);
    // Another smoother type from the parameter file takes none of our Chebyshev
    // parameters (Ifpack2 refuses unknown ones).
    for (const char* level : {"smoother", "coarse"}) {
      const std::string type = std::string(level) + ": type", params = std::string(level) + ": params";
      if (overrides.isParameter(type) && overrides.get<std::string>(type) != p.get<std::string>(type))
        p.remove(params, false);
    }
    p.setParameters(overrides);
    const auto& map = matrix->getRowMap();
    if (kind != "gmg") {
      p.sublist("user data").set("Nullspace", rigid_body_vectors(map, fine_level(layout.nodes, layout.h)));
      return p;
    }
    const int max_levels = p.get("gmg: max levels", 10);
    const int coarse_size = p.get("gmg: coarse size", 300);
    p.remove("gmg: max levels", false);
    p.remove("gmg: coarse size", false);
    const std::vector<HierarchyLevel> levels =
        build_grid_hierarchy(layout.nodes, layout.h, layout.fixed, max_levels, coarse_size);
    level_maps.assign(1, map);
    for (std::size_t l = 1; l < levels.size(); ++l) {
      const Tpetra::global_size_t n = levels[l].prolongator.columns;
      level_maps.push_back(Teuchos::rcp(new TpetraMapType(n, 0, map->getComm())));
      auto P = prolongator_matrix(levels[l].prolongator, level_maps[l - 1], level_maps[l]);
      Teuchos::ParameterList& level = p.sublist("level " + std::to_string(l));
      level.set("P", MueLu::TpetraCrs_To_XpetraMatrix<Scalar, LO, GO, NO>(P));
      level.set("Nullspace", MueLu::TpetraMultiVector_To_XpetraMultiVector<Scalar, LO, GO, NO>(
                                 rigid_body_vectors(level_maps[l], levels[l])));
    }
    p.set("max levels", static_cast<int>(levels.size()));
    return p;
  }
};

MultigridPreconditioner::MultigridPreconditioner(std::string kind, const Teuchos::ParameterList& overrides,
                                                 PhaseTimers& timers)
    : impl_(std::make_unique<Impl>(std::move(kind), overrides, timers)) {
  if (impl_->kind != "amg" && impl_->kind != "gmg")
    throw std::invalid_argument("multigrid preconditioner: unknown kind '" + impl_->kind + "'");
}

MultigridPreconditioner::~MultigridPreconditioner() = default;

void MultigridPreconditioner::set_layout(Teuchos::RCP<Tpetra::CrsMatrix<double>> matrix,
                                         const MultigridLayout& layout) {
  impl_->matrix = std::move(matrix);
  impl_->layout = layout;
  impl_->fresh_layout = true;
}

void MultigridPreconditioner::compute() {
  Impl& m = *impl_;
  // MueLu's reuse paths failed on these matrices (13.2: "tP" inserts into a static
  // graph, "RP" leaves a singular coarse matrix after a few steps), so every numeric
  // set-up builds the hierarchy anew; what is kept per layout is ours: the maps,
  // the grid prolongators and the near-null spaces.
  {
    auto timer = m.timers.scope("multigrid_hierarchy_setup");
    if (m.fresh_layout || m.cached_parameters.numParams() == 0) m.cached_parameters = m.parameters();
    Teuchos::ParameterList params = m.cached_parameters;
    if (m.kind == "amg") {
      Teuchos::RCP<Tpetra::Operator<double>> op = m.matrix;
      m.hierarchy = MueLu::CreateTpetraPreconditioner<Scalar, LO, GO, NO>(op, params);
    } else {
      // MueLu's easy interface drops user prolongators before its interpreter sees
      // them; the interpreter must get the whole list to take "level N"'s P as given.
      Teuchos::ParameterList serial, user_data;
      MueLu::ExtractNonSerializableData(params, serial, user_data);
      MueLu::ParameterListInterpreter<Scalar, LO, GO, NO> interpreter(params, m.matrix->getComm());
      auto hierarchy = interpreter.CreateHierarchy();
      hierarchy->setlib(Xpetra::UseTpetra);
      MueLu::HierarchyUtils<Scalar, LO, GO, NO>::AddNonSerializableDataToHierarchy(interpreter, *hierarchy,
                                                                                   user_data);
      Teuchos::RCP<Xpetra::Matrix<Scalar, LO, GO, NO>> fine =
          MueLu::TpetraCrs_To_XpetraMatrix<Scalar, LO, GO, NO>(m.matrix);
      hierarchy->GetLevel(0)->Set("A", fine);
      interpreter.SetupHierarchy(*hierarchy);
      m.hierarchy = Teuchos::rcp(new MueLuOperator(hierarchy));
    }
    m.fresh_layout = false;
  }
}

Teuchos::RCP<Tpetra::Operator<double>> MultigridPreconditioner::node_block_operator() const {
  return impl_->hierarchy;
}

} // namespace ipg

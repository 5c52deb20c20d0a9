#include "solvers/multigrid_preconditioner.hpp"
#include <Ifpack2_Chebyshev.hpp>
#include <MueLu_CreateTpetraPreconditioner.hpp>
#include <MueLu_TpetraOperator.hpp>
#include <TpetraExt_TripleMatrixMultiply.hpp>
#include <Tpetra_RowMatrixTransposer.hpp>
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
using RowMatrix = Tpetra::RowMatrix<Scalar, LO, GO, NO>;
using Chebyshev = Ifpack2::Chebyshev<RowMatrix>;
using Operator = Tpetra::Operator<Scalar, LO, GO, NO>;

Teuchos::ParameterList chebyshev_smoother() {
  Teuchos::ParameterList p;
  p.set("chebyshev: degree", 4);
  p.set("chebyshev: ratio eigenvalue", 7.0);
  p.set("chebyshev: zero starting solution", true);
  // lambda_max of D^-1 A by Lanczos (Ifpack2's "cg") rather than power iterations:
  // Ifpack2's default 10 power iterations sometimes underestimated lambda_max by more
  // than its 1.1 boost, so that the smoother amplified the top modes and GMRES stalled
  // (stiff_impulse, 27 per cell, k = 20: one step took 2597 GMRES iterations, 28 with
  // 40 power iterations); 10 Lanczos steps estimate it as well as 40 power
  // iterations (8.3 against 8.2 on that scene's fine level) at a quarter of the cost.
  p.set("eigen-analysis: type", "cg");
  p.set("chebyshev: eigenvalue max iterations", 10);
  return p;
}

// amg: MueLu's smoothed aggregation.
Teuchos::ParameterList amg_parameters() {
  Teuchos::ParameterList p;
  p.set("verbosity", "none");
  p.set("number of equations", 3);
  p.set("problem: symmetric", true);
  p.set("transpose: use implicit", true);
  p.set("smoother: type", "CHEBYSHEV");
  p.set("smoother: params", chebyshev_smoother());
  p.set("coarse: type", "KLU2");
  p.set("multigrid algorithm", "sa");
  p.set("max levels", 10);
  p.set("coarse: max size", 1500);
  p.set("aggregation: type", "uncoupled");
  p.set("aggregation: drop tol", 0.0);
  return p;
}

// gmg: the parameter file's "gmg" sublist is merged over these.
Teuchos::ParameterList gmg_parameters() {
  Teuchos::ParameterList p;
  p.set("max levels", 10);
  p.set("coarse size", 300);
  // post: smoothing after the coarse correction only (both: before and after). Post
  // needs about 40 % more GMRES iterations but 5 instead of 9 fine-matrix passes per
  // cycle, and was faster at every density measured (stiff_impulse, k = 20-200: 7-20 %
  // at 1 and 8 particles per cell, 4 % at 64).
  p.set("smoothing", "post");
  // With "eigen-analysis: type" "power method" in a smoother list: power iterations
  // for lambda_max when a smoother's vector is warm (its previous step's, same layout);
  // a new layout's smoothers start cold with the smoother's own count.
  p.set("warm eigenvalue iterations", 10);
  p.set("smoother", chebyshev_smoother());
  // The coarsest matrix may be semi-definite (see kernels/grid_hierarchy.cpp), so it
  // gets a stronger Chebyshev smoother instead of a factorisation.
  Teuchos::ParameterList coarsest = chebyshev_smoother();
  coarsest.set("chebyshev: degree", 6);
  coarsest.set("chebyshev: ratio eigenvalue", 30.0);
  p.set("coarsest smoother", coarsest);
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

// The grid hierarchy's V-cycle (gmg): Chebyshev smoothing, Galerkin coarse matrices
// R A P with R = P^T. Ours rather than MueLu's so that what a DOF layout fixes is
// built once per layout: the prolongators and their transposes, the coarse matrices'
// patterns (Tpetra's RAP then recomputes values only), and the smoothers, whose power
// iterations for lambda_max restart from their previous vector.
class GridVCycle : public Operator {
public:
  GridVCycle(Teuchos::RCP<CrsMatrix> fine, const std::vector<HierarchyLevel>& hierarchy,
             const Teuchos::ParameterList& options)
      : options_(options), post_only_(options.get<std::string>("smoothing") == "post") {
    const std::string smoothing = options.get<std::string>("smoothing");
    if (smoothing != "both" && smoothing != "post")
      throw std::invalid_argument("gmg: smoothing must be 'both' or 'post', got '" + smoothing + "'");
    levels_.resize(hierarchy.size());
    levels_[0].A = std::move(fine);
    for (std::size_t l = 1; l < hierarchy.size(); ++l) {
      const auto finer = l == 1 ? levels_[0].A->getRowMap() : levels_[l - 1].P->getDomainMap();
      const Tpetra::global_size_t n = hierarchy[l].prolongator.columns;
      auto coarse = Teuchos::rcp(new TpetraMapType(n, 0, finer->getComm()));
      levels_[l].P = prolongator_matrix(hierarchy[l].prolongator, finer, coarse);
      Tpetra::RowMatrixTransposer<Scalar, LO, GO, NO> transposer(levels_[l].P);
      levels_[l].R = transposer.createTranspose();
    }
  }
  Teuchos::RCP<const TpetraMapType> getDomainMap() const override { return levels_[0].A->getDomainMap(); }
  Teuchos::RCP<const TpetraMapType> getRangeMap() const override { return levels_[0].A->getRangeMap(); }

  // After the fine matrix's values changed.
  void compute() {
    bool new_pattern = false;
    for (std::size_t l = 1; l < levels_.size(); ++l)
      new_pattern = galerkin_product(l, new_pattern);
    for (std::size_t l = 0; l < levels_.size(); ++l) {
      Level& level = levels_[l];
      const bool coarsest = l + 1 == levels_.size();
      Teuchos::ParameterList params = options_.sublist(coarsest ? "coarsest smoother" : "smoother");
      // Power iterations restart from their last vector; Lanczos ("cg") would restart
      // from its last residual, which lacks the top modes, so it starts afresh.
      const bool power = params.get<std::string>("eigen-analysis: type", "power method") != "cg";
      params.set("chebyshev: eigenvalue keep vectors", power);
      if (level.smoother.is_null()) {
        level.smoother = Teuchos::rcp(new Chebyshev(level.A));
        level.smoother->setParameters(params);
        level.smoother->initialize();
      } else {
        if (power)
          params.set("chebyshev: eigenvalue max iterations", options_.get<int>("warm eigenvalue iterations"));
        level.smoother->setParameters(params);
      }
      level.smoother->compute();
    }
  }

  void apply(const MultiVector& b, MultiVector& y, Teuchos::ETransp, Scalar alpha, Scalar beta) const override {
    if (alpha == 1.0 && beta == 0.0) {
      cycle(0, b, y);
      return;
    }
    MultiVector x(y.getMap(), y.getNumVectors());
    cycle(0, b, x);
    y.update(alpha, x, beta);
  }

private:
  // Which stored values of a matrix are exactly zero: Tpetra's RAP leaves them out of
  // a new product's pattern, so a kept pattern is valid only while they stay the same
  // (its reuse kernel would abort inside a parallel region on a new entry).
  struct ZeroEntries {
    long count = -1;
    double position_sum = 0;
    bool operator==(const ZeroEntries& o) const { return count == o.count && position_sum == o.position_sum; }
  };
  static ZeroEntries zero_entries(const CrsMatrix& matrix) {
    const auto values = matrix.getLocalMatrixDevice().values;
    ZeroEntries z{0, 0.0};
    Kokkos::parallel_reduce(
        "gmg.zero_entries", Kokkos::RangePolicy<Kokkos::DefaultExecutionSpace>(0, values.extent(0)),
        KOKKOS_LAMBDA(const std::size_t i, long& count, double& sum) {
          if (values(i) == 0.0) {
            ++count;
            sum += static_cast<double>(i);
          }
        },
        z.count, z.position_sum);
    return z;
  }

  struct Level {
    Teuchos::RCP<CrsMatrix> A, P, R; // P: from this level to the finer one, R = P^T (none on level 0)
    Teuchos::RCP<Chebyshev> smoother;
    ZeroEntries finer_zeros; // the finer matrix's, when this level's pattern was built
    mutable Teuchos::RCP<MultiVector> residual, rhs, solution; // rhs and solution of this level (not level 0)
  };

  // A_l = R_l A_(l-1) P_l: the values on the kept pattern while A_(l-1) is the same
  // matrix with the same zero entries, else a new pattern (and a new smoother).
  // Returns whether the pattern was new.
  bool galerkin_product(std::size_t l, bool finer_is_new) {
    Level& level = levels_[l];
    const CrsMatrix& finer = *levels_[l - 1].A;
    const ZeroEntries zeros = zero_entries(finer);
    const bool keep = !level.A.is_null() && !finer_is_new && zeros == level.finer_zeros;
    if (keep) {
      level.A->resumeFill();
    } else {
      level.finer_zeros = zeros;
      level.smoother = Teuchos::null;
      level.A = Teuchos::rcp(new CrsMatrix(level.R->getRowMap(), 0));
    }
    Tpetra::TripleMatrixMultiply::MultiplyRAP(*level.R, false, finer, false, *level.P, false, *level.A, true,
                                              "gmg");
    return !keep;
  }

  static void ensure(Teuchos::RCP<MultiVector>& v, const Teuchos::RCP<const TpetraMapType>& map, std::size_t n) {
    if (v.is_null() || v->getNumVectors() != n) v = Teuchos::rcp(new MultiVector(map, n));
  }

  // x = V-cycle(l) applied to b.
  void cycle(std::size_t l, const MultiVector& b, MultiVector& x) const {
    const Level& level = levels_[l];
    const std::size_t n = b.getNumVectors();
    if (l + 1 == levels_.size()) {
      level.smoother->setZeroStartingSolution(true);
      level.smoother->apply(b, x);
      return;
    }
    const Level& next = levels_[l + 1];
    ensure(next.rhs, next.A->getRowMap(), n);
    ensure(next.solution, next.A->getRowMap(), n);
    if (post_only_) {
      x.putScalar(0.0);
      next.R->apply(b, *next.rhs);
    } else {
      level.smoother->setZeroStartingSolution(true);
      level.smoother->apply(b, x);
      ensure(level.residual, level.A->getRowMap(), n);
      level.A->apply(x, *level.residual);
      level.residual->update(1.0, b, -1.0);
      next.R->apply(*level.residual, *next.rhs);
    }
    cycle(l + 1, *next.rhs, *next.solution);
    next.P->apply(*next.solution, x, Teuchos::NO_TRANS, 1.0, 1.0);
    level.smoother->setZeroStartingSolution(false);
    level.smoother->apply(b, x);
  }

  Teuchos::ParameterList options_;
  bool post_only_;
  std::vector<Level> levels_;
};

} // namespace

struct MultigridPreconditioner::Impl {
  std::string kind;
  Teuchos::ParameterList overrides;
  PhaseTimers& timers;
  Teuchos::RCP<CrsMatrix> matrix;
  MultigridLayout layout;
  Teuchos::RCP<MueLuOperator> amg;
  Teuchos::RCP<GridVCycle> gmg;      // per layout
  Teuchos::ParameterList amg_cached; // per layout: the near-null space
  Impl(std::string k, const Teuchos::ParameterList& o, PhaseTimers& t)
      : kind(std::move(k)), overrides(o), timers(t) {}

  Teuchos::ParameterList amg_list() const {
    Teuchos::ParameterList p = amg_parameters();
    // Another smoother type from the parameter file takes none of our Chebyshev
    // parameters (Ifpack2 refuses unknown ones).
    for (const char* level : {"smoother", "coarse"}) {
      const std::string type = std::string(level) + ": type", params = std::string(level) + ": params";
      if (overrides.isParameter(type) && overrides.get<std::string>(type) != p.get<std::string>(type))
        p.remove(params, false);
    }
    p.setParameters(overrides);
    p.sublist("user data")
        .set("Nullspace", rigid_body_vectors(matrix->getRowMap(), fine_level(layout.nodes, layout.h)));
    return p;
  }

  Teuchos::RCP<GridVCycle> new_gmg() const {
    Teuchos::ParameterList p = gmg_parameters();
    p.setParameters(overrides);
    const std::vector<HierarchyLevel> levels = build_grid_hierarchy(
        layout.nodes, layout.h, layout.fixed, p.get<int>("max levels"), p.get<int>("coarse size"));
    return Teuchos::rcp(new GridVCycle(matrix, levels, p));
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
  impl_->amg_cached = Teuchos::ParameterList();
  impl_->gmg = Teuchos::null;
}

void MultigridPreconditioner::compute() {
  Impl& m = *impl_;
  auto timer = m.timers.scope("multigrid_hierarchy_setup");
  if (m.kind == "gmg") {
    if (m.gmg.is_null()) m.gmg = m.new_gmg();
    m.gmg->compute();
    return;
  }
  // MueLu 13.2's reuse options failed on these matrices ("tP" inserts into a static
  // graph, "RP" left a singular coarse matrix after a few steps): the aggregation
  // hierarchy is built anew at every numeric set-up.
  if (m.amg_cached.numParams() == 0) m.amg_cached = m.amg_list();
  Teuchos::ParameterList params = m.amg_cached;
  Teuchos::RCP<Tpetra::Operator<double>> op = m.matrix;
  m.amg = MueLu::CreateTpetraPreconditioner<Scalar, LO, GO, NO>(op, params);
}

Teuchos::RCP<Tpetra::Operator<double>> MultigridPreconditioner::node_block_operator() const {
  if (impl_->kind == "gmg") return impl_->gmg;
  return impl_->amg;
}

} // namespace ipg

#include "solvers/implicit_linear_solver.hpp"
#include <BelosLinearProblem.hpp>
#include <BelosSolverFactory.hpp>
#include <BelosTpetraAdapter.hpp>
#include <Ifpack2_Factory.hpp>
#include <Tpetra_CrsMatrix.hpp>
#include <Tpetra_Operator.hpp>
#include <stdexcept>

namespace ipg {

using TpetraOperator = Tpetra::Operator<double>;
using TpetraCrsMatrix = Tpetra::CrsMatrix<double>;
using TpetraRowMatrix = Tpetra::RowMatrix<double>;

ConstFreeVector local_view(const TpetraVector& v) {
  auto view = v.getLocalViewDevice(Tpetra::Access::ReadOnly);
  return Kokkos::subview(view, Kokkos::ALL(), 0);
}
FreeVector local_view(TpetraVector& v) {
  auto view = v.getLocalViewDevice(Tpetra::Access::ReadWrite);
  return Kokkos::subview(view, Kokkos::ALL(), 0);
}

namespace {

// Y = alpha op(X) + beta Y, column by column, with op given on raw local views.
template <class Apply>
void apply_columns(const TpetraMultiVector& x, TpetraMultiVector& y, double alpha, double beta, TpetraVector& work,
                   Apply&& op) {
  for (std::size_t j = 0; j < x.getNumVectors(); ++j) {
    auto xj = x.getVector(j);
    op(local_view(*xj), local_view(work));
    y.getVectorNonConst(j)->update(alpha, work, beta);
  }
}

class HessianOperator : public TpetraOperator {
public:
  HessianOperator(NewmarkProblem& problem, Teuchos::RCP<const TpetraMap> map)
      : problem_(problem), map_(map), work_(map) {}
  Teuchos::RCP<const TpetraMap> getDomainMap() const override { return map_; }
  Teuchos::RCP<const TpetraMap> getRangeMap() const override { return map_; }
  void apply(const TpetraMultiVector& x, TpetraMultiVector& y, Teuchos::ETransp, double alpha,
             double beta) const override {
    // H is symmetric for hyperelastic materials, so the transpose is H itself.
    apply_columns(x, y, alpha, beta, work_,
                  [&](const ConstFreeVector& in, const FreeVector& out) { problem_.apply_jacobian(in, out); });
  }

private:
  NewmarkProblem& problem_;
  Teuchos::RCP<const TpetraMap> map_;
  mutable TpetraVector work_;
};

// The paper's diagonal or the exact 3x3 node-block diagonal, applied by kernels.
class DiagonalPreconditioner : public TpetraOperator {
public:
  DiagonalPreconditioner(const NewmarkProblem& problem, Teuchos::RCP<const TpetraMap> map, std::string kind,
                         PhaseTimers& timers)
      : problem_(problem), map_(map), kind_(std::move(kind)), work_(map), timers_(timers) {}
  Teuchos::RCP<const TpetraMap> getDomainMap() const override { return map_; }
  Teuchos::RCP<const TpetraMap> getRangeMap() const override { return map_; }
  void apply(const TpetraMultiVector& x, TpetraMultiVector& y, Teuchos::ETransp, double alpha,
             double beta) const override {
    auto timer = timers_.scope("preconditioner_apply");
    apply_columns(x, y, alpha, beta, work_, [&](const ConstFreeVector& in, const FreeVector& out) {
      problem_.apply_diagonal_preconditioner(kind_, in, out);
    });
  }

private:
  const NewmarkProblem& problem_;
  Teuchos::RCP<const TpetraMap> map_;
  std::string kind_;
  mutable TpetraVector work_;
  PhaseTimers& timers_;
};

// Ifpack2's name and default parameters for each assembled-matrix preconditioner.
std::string ifpack2_type(const std::string& kind) {
  if (kind == "jacobi") return "RELAXATION";
  if (kind == "ilu") return "RILUK";
  if (kind == "chebyshev") return "CHEBYSHEV";
  if (kind == "schwarz") return "SCHWARZ";
  throw std::invalid_argument("implicit.preconditioner: unknown preconditioner '" + kind +
                              "' (none, paper_diagonal, block_jacobi, jacobi, ilu, chebyshev, schwarz)");
}

Teuchos::ParameterList ifpack2_defaults(const std::string& kind, int ilu_level) {
  Teuchos::ParameterList p;
  if (kind == "jacobi") {
    p.set("relaxation: type", "Jacobi");
    p.set("relaxation: sweeps", 1);
  } else if (kind == "ilu") {
    p.set("fact: iluk level-of-fill", ilu_level);
  } else if (kind == "chebyshev") {
    p.set("chebyshev: degree", 3);
    p.set("chebyshev: ratio eigenvalue", 20.0);
  } else if (kind == "schwarz") {
    p.set("schwarz: overlap level", 1);
    p.set("inner preconditioner name", "RILUK");
    Teuchos::ParameterList inner;
    inner.set("fact: iluk level-of-fill", ilu_level);
    p.set("inner preconditioner parameters", inner);
  }
  return p;
}

} // namespace

struct ImplicitLinearSolver::Impl {
  NewmarkProblem& problem;
  const ImplicitSettings& settings;
  Teuchos::RCP<const Teuchos::Comm<int>> comm;
  PhaseTimers& timers;
  Teuchos::ParameterList belos_overrides, ifpack2_overrides;

  Teuchos::RCP<const TpetraMap> map;
  Teuchos::RCP<HessianOperator> hessian;
  Teuchos::RCP<TpetraOperator> preconditioner;
  // Assembled-matrix path.
  TangentPattern pattern;
  DeviceView<double*> values;
  Teuchos::RCP<TpetraCrsMatrix> matrix;
  Teuchos::RCP<Ifpack2::Preconditioner<double>> ifpack2;
  Teuchos::RCP<Belos::SolverManager<double, TpetraMultiVector, TpetraOperator>> belos;

  Impl(NewmarkProblem& p, const ImplicitSettings& s, Teuchos::RCP<const Teuchos::Comm<int>> c, PhaseTimers& t)
      : problem(p), settings(s), comm(c), timers(t) {}

  bool assembled() const {
    const std::string& k = settings.preconditioner;
    return k == "jacobi" || k == "ilu" || k == "chebyshev" || k == "schwarz";
  }
};

ImplicitLinearSolver::ImplicitLinearSolver(NewmarkProblem& problem, const ImplicitSettings& settings,
                                           Teuchos::RCP<const Teuchos::Comm<int>> comm, PhaseTimers& timers,
                                           const Teuchos::ParameterList& overrides)
    : impl_(std::make_unique<Impl>(problem, settings, comm, timers)) {
  if (overrides.isSublist("Belos")) impl_->belos_overrides = overrides.sublist("Belos");
  if (overrides.isSublist("Ifpack2")) impl_->ifpack2_overrides = overrides.sublist("Ifpack2");
  const std::string& k = settings.preconditioner;
  if (k != "none" && k != "paper_diagonal" && k != "block_jacobi") ifpack2_type(k); // validates the name
  Teuchos::ParameterList belos_params;
  belos_params.set("Num Blocks", settings.gmres_restart);
  belos_params.set("Maximum Iterations", settings.gmres_max_iters);
  belos_params.set("Convergence Tolerance", settings.linear_tolerance);
  belos_params.set("Implicit Residual Scaling", "Norm of Initial Residual");
  belos_params.set("Explicit Residual Scaling", "Norm of Initial Residual");
  belos_params.set("Orthogonalization", "ICGS");
  belos_params.setParameters(impl_->belos_overrides);
  Belos::SolverFactory<double, TpetraMultiVector, TpetraOperator> factory;
  impl_->belos = factory.create("GMRES", Teuchos::rcp(new Teuchos::ParameterList(belos_params)));
}

ImplicitLinearSolver::~ImplicitLinearSolver() = default;

Teuchos::RCP<const TpetraMap> ImplicitLinearSolver::map() const {
  return impl_->map;
}

void ImplicitLinearSolver::rebuild_layout() {
  Impl& m = *impl_;
  auto timer = m.timers.scope("layout_rebuild");
  const Tpetra::global_size_t n = m.problem.free_dofs();
  m.map = Teuchos::rcp(new TpetraMap(n, 0, m.comm));
  m.hessian = Teuchos::rcp(new HessianOperator(m.problem, m.map));
  const std::string& kind = m.settings.preconditioner;
  m.preconditioner = Teuchos::null;
  m.ifpack2 = Teuchos::null;
  m.matrix = Teuchos::null;
  if (kind == "paper_diagonal" || kind == "block_jacobi") {
    m.preconditioner = Teuchos::rcp(new DiagonalPreconditioner(m.problem, m.map, kind, m.timers));
  } else if (m.assembled()) {
    m.pattern = m.problem.tangent_pattern();
    m.values = DeviceView<double*>("implicit.tangent_values", m.pattern.nonzeros);
    using local_graph = TpetraCrsMatrix::local_graph_device_type;
    typename local_graph::row_map_type rows = m.pattern.row_offsets;
    typename local_graph::entries_type::non_const_type columns = m.pattern.columns;
    TpetraCrsMatrix::local_matrix_device_type::values_type values = m.values;
    m.matrix = Teuchos::rcp(new TpetraCrsMatrix(m.map, m.map, rows, columns, values));
    m.matrix->fillComplete(m.map, m.map);
    Teuchos::ParameterList params = ifpack2_defaults(kind, m.settings.ilu_level);
    params.setParameters(m.ifpack2_overrides);
    Ifpack2::Factory factory;
    m.ifpack2 = factory.create<TpetraRowMatrix>(ifpack2_type(kind), m.matrix);
    m.ifpack2->setParameters(params);
    m.ifpack2->initialize(); // symbolic set-up: once per layout
    m.preconditioner = m.ifpack2;
  }
}

void ImplicitLinearSolver::update_preconditioner() {
  Impl& m = *impl_;
  if (!m.assembled()) return;
  auto timer = m.timers.scope("preconditioner_setup");
  m.matrix->resumeFill();
  // Assemble straight into the matrix's own value array (Tpetra may have copied
  // the one it was built from).
  DeviceView<double*> values = m.matrix->getLocalMatrixDevice().values;
  m.problem.assemble(m.pattern, values);
  Kokkos::fence();
  m.matrix->fillComplete(m.map, m.map);
  m.ifpack2->compute(); // numeric factorisation / eigenvalue estimate
}

LinearSolveResult ImplicitLinearSolver::solve(const TpetraVector& b, TpetraVector& x, double tolerance) {
  Impl& m = *impl_;
  auto timer = m.timers.scope("linear_solve");
  auto x_mv = Teuchos::rcpFromRef(static_cast<TpetraMultiVector&>(x));
  auto b_mv = Teuchos::rcpFromRef(static_cast<const TpetraMultiVector&>(b));
  auto problem =
      Teuchos::rcp(new Belos::LinearProblem<double, TpetraMultiVector, TpetraOperator>(m.hessian, x_mv, b_mv));
  if (!m.preconditioner.is_null()) problem->setRightPrec(m.preconditioner);
  problem->setProblem();
  auto params = Teuchos::rcp(new Teuchos::ParameterList());
  params->set("Convergence Tolerance", tolerance);
  m.belos->setParameters(params);
  m.belos->setProblem(problem);
  const Belos::ReturnType status = m.belos->solve();
  LinearSolveResult result;
  result.iterations = m.belos->getNumIters();
  result.achieved_tolerance = m.belos->achievedTol();
  result.converged = status == Belos::Converged;
  return result;
}

void ImplicitLinearSolver::apply(const TpetraVector& x, TpetraVector& y) const {
  impl_->hessian->apply(x, y, Teuchos::NO_TRANS, 1.0, 0.0);
}

} // namespace ipg

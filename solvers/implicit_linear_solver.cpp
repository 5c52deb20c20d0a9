#include "solvers/implicit_linear_solver.hpp"
#include "solvers/multigrid_preconditioner.hpp"
#include <BelosLinearProblem.hpp>
#include <BelosSolverFactory.hpp>
#include <BelosTpetraAdapter.hpp>
#include <Ifpack2_Factory.hpp>
#include <Teuchos_oblackholestream.hpp>
#include <Tpetra_CrsMatrix.hpp>
#include <Tpetra_Export.hpp>
#include <Tpetra_Operator.hpp>
#include <algorithm>
#include <chrono>
#include <functional>
#include <optional>
#include <stdexcept>
#include <type_traits>

namespace ipg {

using TpetraOperator = Tpetra::Operator<double>;
using TpetraCrsMatrix = Tpetra::CrsMatrix<double>;
using TpetraRowMatrix = Tpetra::RowMatrix<double>;
using TpetraExport = Tpetra::Export<>;

namespace {

// Y = alpha op(X) + beta Y, column by column, with op given on the kernels' views.
template <class Apply>
void apply_columns(const FreeDofExchange& exchange, const TpetraMultiVector& x, TpetraMultiVector& y, double alpha,
                   double beta, TpetraVector& work, Apply&& op) {
  for (std::size_t j = 0; j < x.getNumVectors(); ++j) {
    auto xj = x.getVector(j);
    exchange.apply(*xj, work, op);
    y.getVectorNonConst(j)->update(alpha, work, beta);
  }
}

class HessianOperator : public TpetraOperator {
public:
  HessianOperator(NewmarkProblem& problem, const FreeDofExchange& exchange)
      : problem_(problem), exchange_(exchange), work_(exchange.map()) {}
  Teuchos::RCP<const TpetraMap> getDomainMap() const override { return exchange_.map(); }
  Teuchos::RCP<const TpetraMap> getRangeMap() const override { return exchange_.map(); }
  void apply(const TpetraMultiVector& x, TpetraMultiVector& y, Teuchos::ETransp, double alpha,
             double beta) const override {
    // H is symmetric for hyperelastic materials, so the transpose is H itself.
    apply_columns(exchange_, x, y, alpha, beta, work_,
                  [&](const ConstFreeVector& in, const FreeVector& out) { problem_.apply_jacobian(in, out); });
  }

private:
  NewmarkProblem& problem_;
  const FreeDofExchange& exchange_;
  mutable TpetraVector work_;
};

// Seconds per unit of work (a particle, a nonzero) of one kind of operation: a
// measured mean once the operation has run, else a calibrated first guess.
struct CostMeter {
  double guess;
  double seconds_per_unit = 0;
  long samples = 0;
  double estimate() const { return samples ? seconds_per_unit / samples : guess; }
  void add(double seconds, double units) {
    if (units <= 0) return;
    seconds_per_unit += seconds / units;
    ++samples;
  }
};

// Any operator, its applications timed under one phase name (none if empty) and,
// given a meter, recorded per unit of `units()` work.
class TimedOperator : public TpetraOperator {
public:
  TimedOperator(Teuchos::RCP<TpetraOperator> inner, std::string phase, PhaseTimers& timers,
                CostMeter* meter = nullptr, std::function<double()> units = {}, long* applications = nullptr)
      : inner_(std::move(inner)), phase_(std::move(phase)), timers_(timers), meter_(meter),
        units_(std::move(units)), applications_(applications) {}
  Teuchos::RCP<const TpetraMap> getDomainMap() const override { return inner_->getDomainMap(); }
  Teuchos::RCP<const TpetraMap> getRangeMap() const override { return inner_->getRangeMap(); }
  void apply(const TpetraMultiVector& x, TpetraMultiVector& y, Teuchos::ETransp mode, double alpha,
             double beta) const override {
    std::optional<PhaseTimers::Scope> timer;
    if (!phase_.empty()) timer.emplace(timers_, phase_);
    const auto start = std::chrono::steady_clock::now();
    inner_->apply(x, y, mode, alpha, beta);
    Kokkos::fence();
    if (applications_) *applications_ += static_cast<long>(x.getNumVectors());
    if (meter_)
      meter_->add(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count(),
                  units_() * static_cast<double>(x.getNumVectors()));
  }

private:
  Teuchos::RCP<TpetraOperator> inner_;
  std::string phase_;
  PhaseTimers& timers_;
  CostMeter* meter_;
  std::function<double()> units_;
  long* applications_; // counts the vectors applied to, when set
};

// The paper's diagonal or the exact 3x3 node-block diagonal, applied by kernels.
class DiagonalPreconditioner : public TpetraOperator {
public:
  DiagonalPreconditioner(const NewmarkProblem& problem, const FreeDofExchange& exchange, std::string kind)
      : problem_(problem), exchange_(exchange), kind_(std::move(kind)), work_(exchange.map()) {}
  Teuchos::RCP<const TpetraMap> getDomainMap() const override { return exchange_.map(); }
  Teuchos::RCP<const TpetraMap> getRangeMap() const override { return exchange_.map(); }
  void apply(const TpetraMultiVector& x, TpetraMultiVector& y, Teuchos::ETransp, double alpha,
             double beta) const override {
    apply_columns(exchange_, x, y, alpha, beta, work_, [&](const ConstFreeVector& in, const FreeVector& out) {
      problem_.apply_diagonal_preconditioner(kind_, in, out);
    });
  }

private:
  const NewmarkProblem& problem_;
  const FreeDofExchange& exchange_;
  std::string kind_;
  mutable TpetraVector work_;
};

// A node-block operator (multigrid) seen from the free-DOF space: fixed components
// are zero on the way in and dropped on the way out.
class NodeBlockOperator : public TpetraOperator {
public:
  NodeBlockOperator(const NewmarkProblem& problem, const FreeDofExchange& exchange,
                    const FreeDofExchange& block_exchange, std::function<Teuchos::RCP<TpetraOperator>()> inner)
      : problem_(problem), exchange_(exchange), block_exchange_(block_exchange), inner_(std::move(inner)),
        work_(exchange.map()), in_(block_exchange.map()), out_(block_exchange.map()) {}
  Teuchos::RCP<const TpetraMap> getDomainMap() const override { return exchange_.map(); }
  Teuchos::RCP<const TpetraMap> getRangeMap() const override { return exchange_.map(); }
  void apply(const TpetraMultiVector& x, TpetraMultiVector& y, Teuchos::ETransp, double alpha,
             double beta) const override {
    const Teuchos::RCP<TpetraOperator> inner = inner_();
    apply_columns(exchange_, x, y, alpha, beta, work_, [&](const ConstFreeVector& in, const FreeVector& out) {
      block_exchange_.produce(in_, [&](const FreeVector& blocks) { problem_.to_node_blocks(in, blocks); });
      inner->apply(in_, out_);
      problem_.from_node_blocks(block_exchange_.overlap(out_), out);
    });
  }

private:
  const NewmarkProblem& problem_;
  const FreeDofExchange &exchange_, &block_exchange_;
  std::function<Teuchos::RCP<TpetraOperator>()> inner_; // the current hierarchy (rebuilt per layout)
  mutable TpetraVector work_, in_, out_;
};

// Ifpack2's name and default parameters for each assembled-matrix preconditioner.
std::string ifpack2_type(const std::string& kind) {
  if (kind == "jacobi") return "RELAXATION";
  if (kind == "ilu") return "RILUK";
  if (kind == "chebyshev") return "CHEBYSHEV";
  if (kind == "schwarz") return "SCHWARZ";
  throw std::invalid_argument("implicit.preconditioner: '" + kind + "' is not an Ifpack2 preconditioner");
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

// A tangent matrix with its pattern, filled in place by the kernels. On several ranks
// the kernels fill this rank's share of the rows of all its nodes (`overlapping`, rows
// on the overlap map), and an Export sums the shares into the owned rows (`matrix`).
// For our kernels alone (`kernels_only`, one rank) the values are kept in the
// pattern's interleaved order, and there is no Tpetra matrix.
struct AssembledTangent {
  TangentPattern pattern;
  bool kernels_only = false;
  DeviceView<double*> kernel_values; // kernels_only
  Teuchos::RCP<TpetraCrsMatrix> matrix, overlapping;
  Teuchos::RCP<const TpetraExport> exporter;
  const DeviceView<const int*>* mass_nodes = nullptr; // the free nodes whose rows carry the mass term here

  bool built() const { return kernels_only || !matrix.is_null(); }
  DeviceView<const double*> values() const {
    if (kernels_only) return kernel_values;
    return matrix->getLocalMatrixDevice().values;
  }
  void build(const NewmarkProblem& problem, MatrixLayout layout, const FreeDofExchange& exchange,
             bool for_kernels_only = false) {
    mass_nodes = exchange.owned_nodes();
    kernels_only = for_kernels_only;
    if (kernels_only) {
      if (exchange.distributed()) throw std::logic_error("AssembledTangent: kernels_only needs one rank");
      pattern = problem.tangent_pattern(layout, true);
      // (fill zeroes them.)
      kernel_values = DeviceView<double*>(
          Kokkos::view_alloc(Kokkos::WithoutInitializing, "implicit.tangent_values"), pattern.nonzeros);
      return;
    }
    pattern = problem.tangent_pattern(layout);
    using local_graph = TpetraCrsMatrix::local_graph_device_type;
    typename local_graph::row_map_type rows = pattern.row_offsets;
    typename local_graph::entries_type::non_const_type columns = pattern.columns;
    TpetraCrsMatrix::local_matrix_device_type::values_type values("implicit.tangent_values", pattern.nonzeros);
    const auto map = exchange.map(), overlap = exchange.overlap_map();
    auto local = Teuchos::rcp(new TpetraCrsMatrix(overlap, overlap, rows, columns, values));
    local->fillComplete(map, map);
    if (!exchange.distributed()) {
      matrix = local;
      return;
    }
    overlapping = local;
    exporter = Teuchos::rcp(new TpetraExport(overlap, map));
    // The owned rows' pattern, as a static graph: each fill's Export then adds into it
    // (Tpetra would try to insert into a matrix with its own graph).
    const auto summed = Tpetra::exportAndFillCompleteCrsMatrix<TpetraCrsMatrix>(overlapping, *exporter, map, map);
    matrix = Teuchos::rcp(new TpetraCrsMatrix(summed->getCrsGraph()));
    matrix->fillComplete(map, map);
  }
  // Returns the seconds it took (choose_product's assembly cost).
  double fill(const NewmarkProblem& problem, bool projected) {
    const auto start = std::chrono::steady_clock::now();
    if (kernels_only) {
      problem.assemble(pattern, kernel_values, projected, mass_nodes);
      return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    }
    TpetraCrsMatrix& target = overlapping.is_null() ? *matrix : *overlapping;
    target.resumeFill();
    // Assemble straight into the matrix's own value array (Tpetra may have copied
    // the one it was built from).
    DeviceView<double*> values = target.getLocalMatrixDevice().values;
    problem.assemble(pattern, values, projected, mass_nodes);
    target.fillComplete(target.getDomainMap(), target.getRangeMap());
    if (!overlapping.is_null()) {
      matrix->resumeFill();
      matrix->setAllToScalar(0.0);
      matrix->doExport(*overlapping, *exporter, Tpetra::ADD);
      matrix->fillComplete(matrix->getDomainMap(), matrix->getRangeMap());
    }
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  }
  void clear() { *this = AssembledTangent(); }
};

// The assembled product on one rank by our kernel (apply_tangent_matrix) on the
// interleaved values instead of Tpetra's row-by-row CSR product: the same sums, about
// half the time.
class AssembledProduct : public TpetraOperator {
public:
  AssembledProduct(const NewmarkProblem& problem, const FreeDofExchange& exchange, const AssembledTangent& tangent)
      : problem_(problem), exchange_(exchange), tangent_(tangent), work_(exchange.map()) {}
  Teuchos::RCP<const TpetraMap> getDomainMap() const override { return exchange_.map(); }
  Teuchos::RCP<const TpetraMap> getRangeMap() const override { return exchange_.map(); }
  void apply(const TpetraMultiVector& x, TpetraMultiVector& y, Teuchos::ETransp, double alpha,
             double beta) const override {
    const DeviceView<const double*> values = tangent_.values();
    apply_columns(exchange_, x, y, alpha, beta, work_, [&](const ConstFreeVector& in, const FreeVector& out) {
      problem_.apply_tangent_matrix(tangent_.pattern, values, in, out);
    });
  }

private:
  const NewmarkProblem& problem_;
  const FreeDofExchange& exchange_;
  const AssembledTangent& tangent_;
  mutable TpetraVector work_;
};

} // namespace

struct ImplicitLinearSolver::Impl {
  NewmarkProblem& problem;
  const ImplicitSettings& settings;
  Teuchos::RCP<const Teuchos::Comm<int>> comm;
  PhaseTimers& timers;
  Teuchos::ParameterList belos_overrides, ifpack2_overrides;
  const PreconditionerInfo& info;

  FreeDofExchange exchange, block_exchange; // free DOFs (the map is exchange.map()); node blocks (multigrid)
  Teuchos::RCP<TpetraOperator> matrix_free, product;
  Teuchos::RCP<TpetraOperator> preconditioner;
  AssembledTangent preconditioner_matrix; // SPD-projected: free DOFs (Ifpack2) or node blocks (multigrid)
  AssembledTangent product_matrix;        // exact tangent on the free DOFs, built on first use per layout
  bool use_assembled_product = false;
  bool costly_builds = false;  // choose_product's: assembled, and an assembly costs about a Newton solve
  bool new_patterns = false;   // the product's pattern was rebuilt since the last patch_jacobi set-up
  double gmres_per_solve = 20; // running mean, for choose_product
  // Lagged preconditioner updates (reuse_preconditioner): whether one was built on
  // the current layout, when, and for which step size.
  bool preconditioner_built = false;
  long builds = 0;
  long products = 0;          // Hessian products applied so far (GMRES', the Newton direction's checks)
  int preconditioner_age = 0; // Newton solves since the build
  double preconditioner_dt = 0;
  // GMRES iterations of the Newton solve that built it (-1: that solve is running),
  // and of the current Newton solve so far.
  int iterations_of_build_solve = -1, iterations_this_solve = 0;
  // choose_product's cost model. First guesses measured here (2 threads, quadratic
  // B-splines, stiff_impulse at 2k to 125k particles on one grid): a matrix-free
  // product 70 ns per product unit, an assembled one 0.12 ns per nonzero (our
  // vectorised kernel on one rank, 0.08-0.12 ns measured at 27 to 1 per cell; Tpetra's
  // on several: 0.27 ns), an assembly 0.5 us per assembly unit (about 8 products at 1
  // particle per cell, 7 at 64). A new layout's product pattern costs 1 ns per nonzero
  // (our parallel build; 13 ns while Tpetra's product ran: its first application set
  // up more), once per step: shared by the step's Newton iterations, about two at the
  // default rtol. With these, k = 50 (block Jacobi, 2 frames) keeps the matrix-free
  // product at 1 per cell (0.84 s; assembled 1.32 s) and takes the assembled one at
  // every step at 8 per cell (1.55 s; 0.17 ns and 2.5 ns took matrix-free on the first
  // steps: 1.72 s).
  CostMeter matrix_free_cost{7e-8}, assembled_cost{1.2e-10}, assembly_cost{5e-7}, pattern_cost{1.0e-9};
  static constexpr double kDistributedAssembledCost = 2.7e-10;
  static constexpr double kNewtonPerStep = 2;
  // An assembly at least this share of a Newton iteration's assembled products makes a
  // build costly (costly_builds). stiff_impulse: 0.2 at 1 particle per cell (keeping
  // the predictor's matrix there took 1875 -> 4103 CG at k = 100), 0.5-1.3 at 8 per
  // cell (k = 20-200), 2-4 at 27 and 64.
  static constexpr double kCostlyBuildShare = 0.4;
  // The units of work: a matrix-free product passes over the particles and the free
  // nodes; an assembly over the particles, then, at five times the cost, adds each
  // stencil base's summed blocks to the matrix (at most one base per particle or per
  // free node).
  double product_units() const {
    return static_cast<double>(problem.particle_count()) + static_cast<double>(problem.free_nodes());
  }
  double assembly_units() const {
    const double particles = problem.particle_count();
    return particles + 5.0 * std::min(particles, static_cast<double>(problem.free_nodes()));
  }
  // The meters by their checkpoint names (const or not, as `self` is).
  template <class Self> static auto meters_of(Self& self) {
    using Meter = std::conditional_t<std::is_const_v<Self>, const CostMeter, CostMeter>;
    return std::vector<std::pair<std::string, Meter*>>{{"matrix_free_cost", &self.matrix_free_cost},
                                                       {"assembled_cost", &self.assembled_cost},
                                                       {"assembly_cost", &self.assembly_cost},
                                                       {"pattern_cost", &self.pattern_cost}};
  }
  auto cost_meters() { return meters_of(*this); }
  auto cost_meters() const { return meters_of(*this); }
  Teuchos::RCP<Ifpack2::Preconditioner<double>> ifpack2;
  std::unique_ptr<MultigridPreconditioner> multigrid;
  using BelosSolver = Belos::SolverManager<double, TpetraMultiVector, TpetraOperator>;
  Teuchos::RCP<BelosSolver> belos;               // GMRES
  Teuchos::RCP<BelosSolver> conjugate_gradients; // set when the solves use CG
  long krylov_fallbacks = 0;                     // CG breakdowns re-solved by GMRES

  // One Belos solve of product x = b (x: the initial guess) to `tolerance`.
  LinearSolveResult run_belos(BelosSolver& solver, const TpetraVector& b, TpetraVector& x, double tolerance) {
    auto x_mv = Teuchos::rcpFromRef(static_cast<TpetraMultiVector&>(x));
    auto b_mv = Teuchos::rcpFromRef(static_cast<const TpetraMultiVector&>(b));
    auto linear_problem =
        Teuchos::rcp(new Belos::LinearProblem<double, TpetraMultiVector, TpetraOperator>(product, x_mv, b_mv));
    if (!preconditioner.is_null()) linear_problem->setRightPrec(preconditioner);
    linear_problem->setProblem();
    auto params = Teuchos::rcp(new Teuchos::ParameterList());
    params->set("Convergence Tolerance", tolerance);
    solver.setParameters(params);
    solver.setProblem(linear_problem);
    const Belos::ReturnType status = solver.solve();
    LinearSolveResult result;
    result.iterations = solver.getNumIters();
    result.achieved_tolerance = solver.achievedTol();
    result.converged = status == Belos::Converged;
    return result;
  }

  Impl(NewmarkProblem& p, const ImplicitSettings& s, Teuchos::RCP<const Teuchos::Comm<int>> c, PhaseTimers& t,
       const PreconditionerInfo& i)
      : problem(p), settings(s), comm(c), timers(t), info(i), exchange(c, MatrixLayout::FreeDofs),
        block_exchange(c, MatrixLayout::NodeBlocks) {}

  double phase(const std::string& name) const {
    auto it = timers.seconds().find(name);
    return it == timers.seconds().end() ? 0.0 : it->second;
  }
};

namespace {
const PreconditionerInfo& preconditioner_info(const std::string& name) {
  const PreconditionerInfo* info = find_preconditioner(name);
  if (!info)
    throw std::invalid_argument("implicit.preconditioner: unknown preconditioner '" + name +
                                "' (valid: " + preconditioner_list() + ")");
  return *info;
}
} // namespace

ImplicitLinearSolver::ImplicitLinearSolver(NewmarkProblem& problem, const ImplicitSettings& settings,
                                           Teuchos::RCP<const Teuchos::Comm<int>> comm, PhaseTimers& timers,
                                           const Teuchos::ParameterList& overrides)
    : impl_(
          std::make_unique<Impl>(problem, settings, comm, timers, preconditioner_info(settings.preconditioner))) {
  Impl& m = *impl_;
  if (comm->getSize() > 1 && settings.preconditioner == "gmg")
    throw std::invalid_argument("implicit.preconditioner: 'gmg' (the grid's own hierarchy) runs on one MPI rank "
                                "only for now; on several use amg, block_jacobi or an Ifpack2 preconditioner");
  if (comm->getSize() > 1 && settings.preconditioner == "patch_jacobi")
    throw std::invalid_argument(
        "implicit.preconditioner: 'patch_jacobi' runs on one MPI rank only for now (its "
        "patches read our kernel's assembled product); on several use block_jacobi or amg");
  if (settings.preconditioner == "patch_jacobi" && settings.jvp != "exact")
    throw std::invalid_argument("implicit.preconditioner: 'patch_jacobi' needs jvp 'exact' (it reads the "
                                "assembled exact tangent), got jvp '" +
                                settings.jvp + "'");
  if (overrides.isSublist("Belos")) m.belos_overrides = overrides.sublist("Belos");
  if (overrides.isSublist("Ifpack2")) m.ifpack2_overrides = overrides.sublist("Ifpack2");
  if (m.info.multigrid) {
    // amg takes the "MueLu" sublist, gmg (our own V-cycle) its "gmg" sublist.
    const bool grid = settings.preconditioner == "gmg";
    const char* sublist = grid ? "gmg" : "MueLu";
    const Teuchos::ParameterList multigrid_overrides =
        overrides.isSublist(sublist) ? overrides.sublist(sublist) : Teuchos::ParameterList();
    m.multigrid = std::make_unique<MultigridPreconditioner>(settings.preconditioner, multigrid_overrides, timers);
  } else if (m.info.assembled)
    ifpack2_type(settings.preconditioner); // validates the name
  Teuchos::ParameterList belos_params;
  belos_params.set("Num Blocks", settings.gmres_restart);
  belos_params.set("Maximum Iterations", settings.gmres_max_iters);
  belos_params.set("Convergence Tolerance", settings.linear_tolerance);
  belos_params.set("Implicit Residual Scaling", "Norm of Initial Residual");
  belos_params.set("Explicit Residual Scaling", "Norm of Initial Residual");
  belos_params.set("Orthogonalization", settings.gmres_orthogonalization);
  belos_params.setParameters(m.belos_overrides);
  Belos::SolverFactory<double, TpetraMultiVector, TpetraOperator> factory;
  m.belos = factory.create("GMRES", Teuchos::rcp(new Teuchos::ParameterList(belos_params)));
}

void ImplicitLinearSolver::set_symmetric_operator(bool symmetric) {
  Impl& m = *impl_;
  const bool use_cg = m.settings.krylov == "cg" || (m.settings.krylov == "auto" && symmetric && m.info.symmetric);
  if (!use_cg) {
    m.conjugate_gradients = Teuchos::null;
    return;
  }
  if (!m.conjugate_gradients.is_null()) return;
  Teuchos::ParameterList params;
  params.set("Maximum Iterations", m.settings.gmres_max_iters);
  params.set("Convergence Tolerance", m.settings.linear_tolerance);
  params.set("Implicit Residual Scaling", "Norm of Initial Residual");
  params.set("Explicit Residual Scaling", "Norm of Initial Residual");
  // A non-positive curvature p.Ap stops CG with an exception (caught in solve, which
  // re-solves with GMRES); Belos would also print it on its error stream.
  params.set("Assert Positive Definiteness", true);
  params.set("Output Stream", Teuchos::RCP<std::ostream>(Teuchos::rcp(new Teuchos::oblackholestream())));
  // The parameter file's Belos list reaches CG too (CG ignores GMRES' own keys).
  params.setParameters(m.belos_overrides);
  Belos::SolverFactory<double, TpetraMultiVector, TpetraOperator> factory;
  m.conjugate_gradients = factory.create("CG", Teuchos::rcp(new Teuchos::ParameterList(params)));
}

bool ImplicitLinearSolver::conjugate_gradients() const {
  return !impl_->conjugate_gradients.is_null();
}

long ImplicitLinearSolver::krylov_fallbacks() const {
  return impl_->krylov_fallbacks;
}

ImplicitLinearSolver::~ImplicitLinearSolver() = default;

Teuchos::RCP<const TpetraMap> ImplicitLinearSolver::map() const {
  return impl_->exchange.map();
}

const FreeDofExchange& ImplicitLinearSolver::exchange() const {
  return impl_->exchange;
}

void ImplicitLinearSolver::rebuild_layout() {
  Impl& m = *impl_;
  auto timer = m.timers.scope("layout_rebuild");
  m.exchange.rebuild(m.problem);
  Impl* impl = &m;
  m.matrix_free = Teuchos::rcp(new TimedOperator(
      Teuchos::rcp(new HessianOperator(m.problem, m.exchange)), "", // timed inside
      m.timers, &m.matrix_free_cost, [impl] { return impl->product_units(); }, &m.products));
  m.product = m.matrix_free;
  m.product_matrix.clear();
  m.preconditioner = Teuchos::null;
  m.preconditioner_built = false;
  m.ifpack2 = Teuchos::null;
  m.preconditioner_matrix.clear();
  const std::string& kind = m.settings.preconditioner;
  if (kind == "paper_diagonal" || kind == "block_jacobi" || kind == "patch_jacobi") {
    m.preconditioner = Teuchos::rcp(new DiagonalPreconditioner(m.problem, m.exchange, kind));
  } else if (m.info.multigrid) {
    m.block_exchange.rebuild(m.problem);
    m.preconditioner_matrix.build(m.problem, MatrixLayout::NodeBlocks, m.block_exchange);
    MultigridLayout layout;
    layout.nodes = m.problem.free_node_coordinates();
    layout.fixed = m.problem.fixed_components();
    layout.h = m.problem.grid_spacing();
    if (m.block_exchange.distributed()) { // the owned nodes, in the owned map's order
      MultigridLayout owned;
      owned.h = layout.h;
      for (int fi : m.block_exchange.owned_nodes_host()) {
        owned.nodes.push_back(layout.nodes[fi]);
        for (int a = 0; a < 3; ++a)
          owned.fixed.push_back(layout.fixed[3 * static_cast<std::size_t>(fi) + a]);
      }
      layout = owned;
    }
    m.multigrid->set_layout(m.preconditioner_matrix.matrix, layout);
    MultigridPreconditioner* multigrid = m.multigrid.get();
    m.preconditioner = Teuchos::rcp(new NodeBlockOperator(
        m.problem, m.exchange, m.block_exchange, [multigrid] { return multigrid->node_block_operator(); }));
  } else if (m.info.assembled) {
    m.preconditioner_matrix.build(m.problem, MatrixLayout::FreeDofs, m.exchange);
    Teuchos::ParameterList params = ifpack2_defaults(kind, m.settings.ilu_level);
    params.setParameters(m.ifpack2_overrides);
    Ifpack2::Factory factory;
    m.ifpack2 = factory.create<TpetraRowMatrix>(ifpack2_type(kind), m.preconditioner_matrix.matrix);
    m.ifpack2->setParameters(params);
    m.ifpack2->initialize(); // symbolic set-up: once per layout
    m.preconditioner = m.ifpack2;
  }
  if (!m.preconditioner.is_null())
    m.preconditioner = Teuchos::rcp(new TimedOperator(m.preconditioner, "preconditioner_apply", m.timers));
}

void ImplicitLinearSolver::choose_product() {
  Impl& m = *impl_;
  const std::string& mode = m.settings.jacobian_product;
  // Cost of one Newton iteration's products, matrix-free (work per particle and free
  // node) against assembled (one assembly, then work per nonzero), from the running
  // mean of GMRES iterations (plus Belos' initial and final residuals) and the costs
  // per unit of work. "auto" takes the calibrated costs and estimates the nonzeros as
  // 3 x 125 x 0.75 per free DOF (quadratic B-splines), so that its choices depend
  // only on the state: the same on every run and after --resume. "auto_measured"
  // takes this run's measured costs and the built pattern's nonzeros, which adapt to
  // the machine but make the choice, and the frames' last bits, vary between runs.
  const bool measured = mode == "auto_measured";
  auto cost = [measured](const CostMeter& meter) { return measured ? meter.estimate() : meter.guess; };
  const double reach = 2 * m.problem.stencil_reach() + 1;
  const double nonzeros = !measured || !m.product_matrix.built()
                              ? m.problem.free_dofs() * 3.0 * reach * reach * reach * 0.75
                              : static_cast<double>(m.product_matrix.pattern.nonzeros);
  // (On several ranks these are this rank's shares; the choice is made below for all.)
  const double products = m.gmres_per_solve + 2;
  const double matrix_free = products * m.product_units() * cost(m.matrix_free_cost);
  const double assembled_cost =
      !measured && m.exchange.distributed() ? Impl::kDistributedAssembledCost : cost(m.assembled_cost);
  const double pattern = !m.product_matrix.built() ? nonzeros * cost(m.pattern_cost) : 0.0;
  const double assembly = m.assembly_units() * cost(m.assembly_cost);
  const double assembled = assembly + products * nonzeros * assembled_cost + pattern / Impl::kNewtonPerStep;
  // Chord steps may keep the predictor's matrix where an assembly costs about as much
  // as a Newton iteration's products (NewmarkGroup::keep_jacobian).
  m.costly_builds = assembly >= Impl::kCostlyBuildShare * products * nonzeros * assembled_cost;
  const bool automatic = mode == "auto" || measured;
  const bool patches = m.settings.preconditioner == "patch_jacobi";
  if (patches && m.problem.oblique_constraints() > 0) // (jvp 'exact': checked at construction)
    throw std::runtime_error("implicit.preconditioner: 'patch_jacobi' reads the assembled exact tangent, which "
                             "has no slip wall at an oblique normal yet (this step has " +
                             std::to_string(m.problem.oblique_constraints()) + " oblique slip nodes)");
  m.use_assembled_product = m.settings.jvp == "exact" && m.problem.oblique_constraints() == 0 &&
                            (patches || mode == "assembled" || (automatic && assembled < matrix_free));
  if (m.exchange.distributed()) { // one product for all ranks: assembled when every rank would choose it
    int everywhere[2] = {m.use_assembled_product ? 1 : 0, m.costly_builds ? 1 : 0};
    Teuchos::reduceAll(*m.comm, Teuchos::REDUCE_MIN, 2, everywhere, everywhere);
    m.use_assembled_product = everywhere[0] != 0;
    m.costly_builds = everywhere[1] != 0; // the chord decisions (a build is collective) alike on every rank
  }
  if (!m.use_assembled_product) {
    m.product = m.matrix_free;
    return;
  }
  if (!m.product_matrix.built()) {
    auto timer = m.timers.scope("layout_rebuild");
    const auto start = std::chrono::steady_clock::now();
    // One rank: our kernel's interleaved values; several: Tpetra's product, with its halo exchange.
    m.product_matrix.build(m.problem, MatrixLayout::FreeDofs, m.exchange, !m.exchange.distributed());
    m.new_patterns = true;
    m.pattern_cost.add(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count(),
                       static_cast<double>(m.product_matrix.pattern.nonzeros));
  }
  const double product_nonzeros = static_cast<double>(m.product_matrix.pattern.nonzeros);
  Teuchos::RCP<TpetraOperator> assembled_operator = m.product_matrix.matrix;
  if (!m.exchange.distributed())
    assembled_operator = Teuchos::rcp(new AssembledProduct(m.problem, m.exchange, m.product_matrix));
  m.product = Teuchos::rcp(new TimedOperator(
      assembled_operator, "jacobian_products", m.timers, &m.assembled_cost,
      [product_nonzeros] { return product_nonzeros; }, &m.products));
}

bool ImplicitLinearSolver::assembled_product() const {
  return impl_->use_assembled_product;
}

bool ImplicitLinearSolver::costly_builds() const {
  return impl_->use_assembled_product && impl_->costly_builds;
}

bool ImplicitLinearSolver::preconditioner_from_product() const {
  const Impl& m = *impl_;
  return m.settings.preconditioner == "patch_jacobi" ||
         (m.settings.preconditioner == "block_jacobi" && m.use_assembled_product && !m.exchange.distributed());
}

void ImplicitLinearSolver::update_preconditioner() {
  Impl& m = *impl_;
  if (preconditioner_from_product()) {
    auto timer = m.timers.scope("preconditioner_setup");
    if (m.settings.preconditioner == "patch_jacobi") {
      m.problem.patch_inverses_from_tangent(m.product_matrix.pattern, m.product_matrix.values(), m.new_patterns);
      m.new_patterns = false;
    } else {
      m.problem.block_diagonal_from_tangent(m.product_matrix.pattern, m.product_matrix.values());
    }
    return;
  }
  if (!m.info.assembled) return;
  {
    auto timer = m.timers.scope("tangent_assembly");
    // The node-block kernel costs what the free-DOF one does: one meter for both.
    m.assembly_cost.add(m.preconditioner_matrix.fill(m.problem, true), m.assembly_units());
  }
  auto timer = m.timers.scope("preconditioner_setup");
  if (m.multigrid)
    m.multigrid->compute();
  else
    m.ifpack2->compute(); // numeric factorisation / eigenvalue estimate
  Kokkos::fence();
  m.preconditioner_built = true;
  ++m.builds;
  m.preconditioner_age = 0;
  m.preconditioner_dt = m.problem.time_step();
  m.iterations_of_build_solve = -1;
}

namespace {
// Lagged updates: a preconditioner serves at most this many Newton solves (steps,
// without contact passes), and is rebuilt once a Newton solve took more than
// kLagGrowth times (plus kLagSlack) the GMRES iterations of the one that built it
// (measured on stiff_impulse: with 1.5 and 1.0 alike the extra iterations cost what
// the saved set-ups did, so "step" stays the default).
constexpr int kMaxLagSolves = 8;
constexpr double kLagGrowth = 1.0;
constexpr int kLagSlack = 2;
} // namespace

bool ImplicitLinearSolver::reuse_preconditioner(double dt) {
  Impl& m = *impl_;
  const int previous = m.iterations_this_solve;
  m.iterations_this_solve = 0;
  if (m.iterations_of_build_solve < 0) m.iterations_of_build_solve = previous;
  ++m.preconditioner_age;
  const bool grown = previous > kLagGrowth * m.iterations_of_build_solve + kLagSlack;
  // The mass term scales with 1/dt^2: a halved step needs a new preconditioner.
  return m.settings.preconditioner_update == "lagged" && m.info.assembled && m.preconditioner_built &&
         dt == m.preconditioner_dt && m.preconditioner_age < kMaxLagSolves && !grown;
}

long ImplicitLinearSolver::preconditioner_builds() const {
  return impl_->builds;
}

long ImplicitLinearSolver::products_applied() const {
  return impl_->products;
}

void ImplicitLinearSolver::update_product() {
  Impl& m = *impl_;
  if (!m.use_assembled_product) return;
  auto timer = m.timers.scope("tangent_assembly");
  m.assembly_cost.add(m.product_matrix.fill(m.problem, false), m.assembly_units());
}

LinearSolveResult ImplicitLinearSolver::solve(const TpetraVector& b, TpetraVector& x, double tolerance) {
  Impl& m = *impl_;
  // Belos' own cost (orthogonalisation, reductions, vector updates) is the solve's
  // time less the products and preconditioner applications inside it.
  const double inner_before = m.phase("jacobian_products") + m.phase("preconditioner_apply");
  const auto start = std::chrono::steady_clock::now();
  LinearSolveResult result;
  {
    auto timer = m.timers.scope("linear_solve");
    bool solved = false;
    if (!m.conjugate_gradients.is_null()) {
      TpetraVector guess(x, Teuchos::Copy);
      const long products_before = m.products;
      try {
        result = m.run_belos(*m.conjugate_gradients, b, x, tolerance);
        solved = true;
      } catch (const std::exception&) {
        // Non-positive curvature: the Newton matrix is indefinite here (or the
        // preconditioner is not positive definite). GMRES solves it from the same guess;
        // CG's iterations are counted as spent.
        ++m.krylov_fallbacks;
        result.iterations = static_cast<int>(m.products - products_before);
        Tpetra::deep_copy(x, guess);
      }
    }
    if (!solved) {
      const int spent = result.iterations;
      result = m.run_belos(*m.belos, b, x, tolerance);
      result.iterations += spent;
    }
  }
  m.gmres_per_solve = 0.5 * (m.gmres_per_solve + result.iterations);
  m.iterations_this_solve += result.iterations;
  const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const double inner = m.phase("jacobian_products") + m.phase("preconditioner_apply") - inner_before;
  m.timers.add("krylov_overhead", elapsed - inner);
  return result;
}

std::map<std::string, double> ImplicitLinearSolver::carried_state() const {
  const Impl& m = *impl_;
  std::map<std::string, double> state{{"gmres_per_solve", m.gmres_per_solve}};
  for (const auto& [name, meter] : m.cost_meters()) {
    state[name + ".seconds_per_unit"] = meter->seconds_per_unit;
    state[name + ".samples"] = static_cast<double>(meter->samples);
  }
  return state;
}

void ImplicitLinearSolver::restore_carried_state(const std::map<std::string, double>& state) {
  Impl& m = *impl_;
  auto value = [&](const std::string& name) {
    const auto it = state.find(name);
    if (it == state.end()) throw std::runtime_error("checkpoint lacks the implicit solver's '" + name + "'");
    return it->second;
  };
  m.gmres_per_solve = value("gmres_per_solve");
  for (const auto& [name, meter] : m.cost_meters()) {
    meter->seconds_per_unit = value(name + ".seconds_per_unit");
    meter->samples = static_cast<long>(value(name + ".samples"));
  }
}

void ImplicitLinearSolver::apply(const TpetraVector& x, TpetraVector& y) const {
  impl_->product->apply(x, y, Teuchos::NO_TRANS, 1.0, 0.0);
}

} // namespace ipg

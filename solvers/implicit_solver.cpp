// The implicit Newmark step: NOX's line-search Newton on G(du) = -R(du) with
// vectors, group and direction written here over Tpetra; the Newton systems go to
// ImplicitLinearSolver (Belos + Ifpack2).
#include "solvers/implicit_solver.hpp"
#include "solvers/implicit_linear_solver.hpp"
#include "solvers/newmark_problem.hpp"
#include "solvers/parameter_file.hpp"
#include "solvers/simulation_state.hpp"
#include <NOX.H>
#include <NOX_Direction_Generic.H>
#include <NOX_Direction_Newton.H>
#include <NOX_Direction_UserDefinedFactory.H>
#include <NOX_MeritFunction_Generic.H>
#include <NOX_Solver_Factory.H>
#include <NOX_Solver_Generic.H>
#include <NOX_Solver_LineSearchBased.H>
#include <NOX_StatusTest_Combo.H>
#include <NOX_StatusTest_FiniteValue.H>
#include <NOX_StatusTest_MaxIters.H>
#include <NOX_StatusTest_NormF.H>
#include <NOX_StatusTest_Stagnation.H>
#include <Teuchos_DefaultMpiComm.hpp>
#include <Tpetra_Core.hpp>
#include <cmath>

namespace ipg {
namespace {

// A converged Newton solve whose relative linear residual is below this needs no
// product to show that its direction descends (NewtonWithDescentFallback).
constexpr double kDescentResidual = 0.5;
// The loosest linear tolerance a Newton iteration asks for (NOX's forcing maximum, and
// the cap on the forcing safeguard).
constexpr double kMaxForcing = 0.5;
// Chord steps (jacobian_update, NewmarkGroup::keep_jacobian): an iterate keeps an
// earlier Newton matrix while each iteration cuts |G| this many-fold, or once |G| is
// within its inverse of the Newton tolerance.
constexpr double kJacobianKeepCut = 0.1;

// ---------------------------------------------------------------- NOX vector
class NoxTpetraVector : public NOX::Abstract::Vector {
public:
  explicit NoxTpetraVector(Teuchos::RCP<TpetraVector> v) : v_(std::move(v)) {}
  TpetraVector& tpetra() { return *v_; }
  const TpetraVector& tpetra() const { return *v_; }

  NOX::Abstract::Vector& init(double gamma) override {
    v_->putScalar(gamma);
    return *this;
  }
  NOX::Abstract::Vector& random(bool /*use_seed*/, int /*seed*/) override {
    v_->randomize(); // Tpetra seeds its own generator
    return *this;
  }
  NOX::Abstract::Vector& abs(const NOX::Abstract::Vector& y) override {
    v_->abs(cast(y));
    return *this;
  }
  NOX::Abstract::Vector& operator=(const NOX::Abstract::Vector& y) override {
    Tpetra::deep_copy(*v_, cast(y));
    return *this;
  }
  NOX::Abstract::Vector& reciprocal(const NOX::Abstract::Vector& y) override {
    v_->reciprocal(cast(y));
    return *this;
  }
  NOX::Abstract::Vector& scale(double gamma) override {
    v_->scale(gamma);
    return *this;
  }
  NOX::Abstract::Vector& scale(const NOX::Abstract::Vector& a) override {
    v_->elementWiseMultiply(1.0, cast(a), *v_, 0.0);
    return *this;
  }
  NOX::Abstract::Vector& update(double alpha, const NOX::Abstract::Vector& a, double gamma) override {
    v_->update(alpha, cast(a), gamma);
    return *this;
  }
  NOX::Abstract::Vector& update(double alpha, const NOX::Abstract::Vector& a, double beta,
                                const NOX::Abstract::Vector& b, double gamma) override {
    v_->update(alpha, cast(a), beta, cast(b), gamma);
    return *this;
  }
  Teuchos::RCP<NOX::Abstract::Vector> clone(NOX::CopyType type) const override {
    auto copy = Teuchos::rcp(new TpetraVector(v_->getMap()));
    if (type == NOX::DeepCopy) Tpetra::deep_copy(*copy, *v_);
    return Teuchos::rcp(new NoxTpetraVector(copy));
  }
  double norm(NOX::Abstract::Vector::NormType type) const override {
    switch (type) {
    case NOX::Abstract::Vector::OneNorm:
      return v_->norm1();
    case NOX::Abstract::Vector::MaxNorm:
      return v_->normInf();
    default:
      return v_->norm2();
    }
  }
  double norm(const NOX::Abstract::Vector& weights) const override {
    TpetraVector w(v_->getMap());
    w.elementWiseMultiply(1.0, cast(weights), *v_, 0.0);
    return std::sqrt(w.dot(*v_));
  }
  double innerProduct(const NOX::Abstract::Vector& y) const override { return v_->dot(cast(y)); }
  NOX::size_type length() const override { return v_->getGlobalLength(); }

  static const TpetraVector& cast(const NOX::Abstract::Vector& y) {
    return dynamic_cast<const NoxTpetraVector&>(y).tpetra();
  }
  static TpetraVector& cast(NOX::Abstract::Vector& y) { return dynamic_cast<NoxTpetraVector&>(y).tpetra(); }

private:
  Teuchos::RCP<TpetraVector> v_;
};

// What every group of one solve shares: the physics, the linear solver, counters.
struct SolveContext {
  NewmarkProblem* problem = nullptr;
  ImplicitLinearSolver* linear = nullptr;
  const ImplicitSettings* settings = nullptr;
  bool energy_merit = false;
  int linear_iterations = 0;
  int unconverged_linear_solves = 0;
  int steepest_descent_fallbacks = 0;
  // The last Newton solve's outcome: whether it met its tolerance, and its achieved
  // relative residual |H d + G| / |G|.
  bool last_solve_converged = false;
  double last_solve_residual = 1;
  double min_J = 1;
  std::vector<double> residual_history; // |G| at each Newton iterate
  bool preconditioner_ready = false;    // built this solve, or an earlier one still serves (lagged updates)
  bool chord_steps = false;             // jacobian_update resolved: a Newton matrix may serve later iterates
  int jacobian_builds = 0;              // the first at the predictor, so from 2 on the matrix is a later iterate's
  // The energy merit is used while E can resolve the predicted decrease; near
  // convergence at small dt, E's round-off exceeds it and 1/2 |G|^2 takes over.
  bool energy_resolves_decrease = true;
};

// ---------------------------------------------------------------- NOX group
class NewmarkGroup : public NOX::Abstract::Group {
public:
  NewmarkGroup(SolveContext& context, const TpetraVector& x0) : context_(context) {
    auto map = x0.getMap();
    x_ = make(map);
    Tpetra::deep_copy(x_->tpetra(), x0);
    f_ = make(map);
    newton_ = make(map);
    gradient_ = make(map);
  }
  NewmarkGroup(const NewmarkGroup& source, NOX::CopyType type)
      : context_(source.context_), x_(vec(source.x_->clone(type))), f_(vec(source.f_->clone(type))),
        newton_(vec(source.newton_->clone(type))), gradient_(vec(source.gradient_->clone(type))) {
    if (type == NOX::DeepCopy) copy_flags(source);
  }

  NOX::Abstract::Group& operator=(const NOX::Abstract::Group& other) override {
    const auto& source = dynamic_cast<const NewmarkGroup&>(other);
    Tpetra::deep_copy(x_->tpetra(), source.x_->tpetra());
    if (source.is_f_) Tpetra::deep_copy(f_->tpetra(), source.f_->tpetra());
    if (source.is_newton_) Tpetra::deep_copy(newton_->tpetra(), source.newton_->tpetra());
    if (source.is_gradient_) Tpetra::deep_copy(gradient_->tpetra(), source.gradient_->tpetra());
    copy_flags(source);
    return *this;
  }

  void setX(const NOX::Abstract::Vector& y) override {
    Tpetra::deep_copy(x_->tpetra(), NoxTpetraVector::cast(y));
    reset_flags();
  }
  void computeX(const NOX::Abstract::Group& grp, const NOX::Abstract::Vector& d, double step) override {
    const auto& g = dynamic_cast<const NewmarkGroup&>(grp);
    x_->update(1.0, *g.x_, step, d, 0.0);
    reset_flags();
  }
  ReturnType computeF() override {
    if (is_f_) return Ok;
    InternalForceResult r;
    const FreeDofExchange& exchange = context_.linear->exchange();
    exchange.apply(x_->tpetra(), f_->tpetra(), [&](const ConstFreeVector& x, const FreeVector& f) {
      r = context_.problem->gradient(x, f, context_.energy_merit);
      if (context_.energy_merit)
        energy_ = context_.problem->potential(x, r.elastic_energy, exchange.owned_unknowns());
    });
    norm_f_ = f_->tpetra().norm2();
    if (!r.finite) norm_f_ = std::numeric_limits<double>::quiet_NaN(); // FiniteValue stops the solve
    context_.min_J = r.min_J;
    is_f_ = true;
    return Ok;
  }
  ReturnType computeJacobian() override {
    if (is_jacobian_) return Ok;
    if (keep_jacobian()) {
      is_jacobian_ = true;
      return Ok;
    }
    // Except with "newton" updates, the preconditioner is built at a solve's first
    // Newton iteration at most (not at all while an earlier step's serves, "lagged");
    // the Jacobian product is the current iterate's but in chord steps.
    const bool rebuild = context_.settings->preconditioner_update == "newton" || !context_.preconditioner_ready;
    const bool from_product = context_.linear->preconditioner_from_product();
    context_.problem->setup_jacobian(context_.linear->exchange().overlap(x_->tpetra()),
                                     rebuild && !from_product ? context_.settings->preconditioner : "none");
    context_.linear->update_product();
    if (rebuild) context_.linear->update_preconditioner();
    context_.preconditioner_ready = true;
    ++context_.jacobian_builds;
    is_jacobian_ = true;
    return Ok;
  }
  // A chord step (jacobian_update "converging"): an earlier iterate's Newton matrix
  // serves this one when the last iteration cut |G| kJacobianKeepCut-fold or more (G was
  // nearly linear over it; a weaker cut, e.g. at a return map's kink, rebuilds), or
  // when |G| is within 1/kJacobianKeepCut of the Newton tolerance (one or two cheap
  // iterations remain: a new matrix would cost more than they do). The predictor's
  // matrix is kept only where builds are costly (ImplicitLinearSolver::costly_builds:
  // an assembly costs about a Newton iteration's products; stiff_impulse, k = 20, 8 to
  // 64 per cell: 21-26 % faster, k = 50 at 8 and 27 per cell 7 and 16 %); where a build
  // is cheap, keeping it cost more Krylov iterations than it saved (1 per cell,
  // k = 100: 1875 -> 4103 CG). |G| decides convergence as before.
  bool keep_jacobian() const {
    const auto& history = context_.residual_history;
    if (!context_.chord_steps || history.size() < 2) return false;
    const int first_kept = context_.linear->costly_builds() ? 1 : 2;
    if (context_.jacobian_builds < first_kept) return false;
    const ImplicitSettings& settings = *context_.settings;
    const double tolerance = std::max(settings.atol, settings.rtol * history.front());
    return history.back() <= kJacobianKeepCut * history[history.size() - 2] ||
           kJacobianKeepCut * history.back() <= tolerance;
  }

  // Gradient of 1/2 |G|^2: H^T G = H G (H symmetric).
  ReturnType computeGradient() override {
    if (is_gradient_) return Ok;
    computeJacobian();
    context_.linear->apply(f_->tpetra(), gradient_->tpetra());
    is_gradient_ = true;
    return Ok;
  }
  ReturnType computeNewton(Teuchos::ParameterList& params) override {
    double tolerance = params.get("Tolerance", context_.settings->linear_tolerance);
    const ImplicitSettings& settings = *context_.settings;
    if (settings.forcing == "eisenstat_walker" && !context_.residual_history.empty() && norm_f_ > 0) {
      // The safeguard (ImplicitSettings::forcing_safeguard); residual_history.front()
      // is |G0|, the relative convergence test's reference.
      const double newton_tolerance = std::max(settings.atol, settings.rtol * context_.residual_history.front());
      tolerance =
          std::max(tolerance, std::min(kMaxForcing, settings.forcing_safeguard * newton_tolerance / norm_f_));
    }
    TpetraVector rhs(f_->tpetra(), Teuchos::Copy);
    rhs.scale(-1.0);
    newton_->init(0.0);
    const LinearSolveResult r = context_.linear->solve(rhs, newton_->tpetra(), tolerance);
    context_.linear_iterations += r.iterations;
    context_.last_solve_converged = r.converged;
    context_.last_solve_residual = r.achieved_tolerance;
    if (!r.converged) ++context_.unconverged_linear_solves;
    is_newton_ = true;
    return r.converged ? Ok : NotConverged;
  }
  ReturnType applyJacobian(const NOX::Abstract::Vector& input, NOX::Abstract::Vector& result) const override {
    context_.linear->apply(NoxTpetraVector::cast(input), NoxTpetraVector::cast(result));
    return Ok;
  }
  ReturnType applyJacobianTranspose(const NOX::Abstract::Vector& input,
                                    NOX::Abstract::Vector& result) const override {
    return applyJacobian(input, result);
  }

  bool isF() const override { return is_f_; }
  bool isJacobian() const override { return is_jacobian_; }
  bool isGradient() const override { return is_gradient_; }
  bool isNewton() const override { return is_newton_; }
  const NOX::Abstract::Vector& getX() const override { return *x_; }
  const NOX::Abstract::Vector& getF() const override { return *f_; }
  double getNormF() const override { return norm_f_; }
  const NOX::Abstract::Vector& getGradient() const override { return *gradient_; }
  const NOX::Abstract::Vector& getNewton() const override { return *newton_; }
  Teuchos::RCP<const NOX::Abstract::Vector> getXPtr() const override { return x_; }
  Teuchos::RCP<const NOX::Abstract::Vector> getFPtr() const override { return f_; }
  Teuchos::RCP<const NOX::Abstract::Vector> getGradientPtr() const override { return gradient_; }
  Teuchos::RCP<const NOX::Abstract::Vector> getNewtonPtr() const override { return newton_; }
  Teuchos::RCP<NOX::Abstract::Group> clone(NOX::CopyType type) const override {
    return Teuchos::rcp(new NewmarkGroup(*this, type));
  }

  double energy() const { return energy_; }
  const TpetraVector& x() const { return x_->tpetra(); }

private:
  static Teuchos::RCP<NoxTpetraVector> make(const Teuchos::RCP<const TpetraMap>& map) {
    return Teuchos::rcp(new NoxTpetraVector(Teuchos::rcp(new TpetraVector(map))));
  }
  static Teuchos::RCP<NoxTpetraVector> vec(const Teuchos::RCP<NOX::Abstract::Vector>& v) {
    return Teuchos::rcp_dynamic_cast<NoxTpetraVector>(v, true);
  }
  void reset_flags() { is_f_ = is_jacobian_ = is_gradient_ = is_newton_ = false; }
  void copy_flags(const NewmarkGroup& s) {
    is_f_ = s.is_f_;
    is_jacobian_ = s.is_jacobian_;
    is_gradient_ = s.is_gradient_;
    is_newton_ = s.is_newton_;
    norm_f_ = s.norm_f_;
    energy_ = s.energy_;
  }

  SolveContext& context_;
  Teuchos::RCP<NoxTpetraVector> x_, f_, newton_, gradient_;
  bool is_f_ = false, is_jacobian_ = false, is_gradient_ = false, is_newton_ = false;
  double norm_f_ = 0, energy_ = 0;
};

// ---------------------------------------------------------------- direction
// NOX's inexact Newton direction (with its forcing terms), falling back to steepest
// descent of 1/2 |G|^2 when the Newton step is not a descent direction.
class NewtonWithDescentFallback : public NOX::Direction::Generic {
public:
  NewtonWithDescentFallback(const Teuchos::RCP<NOX::GlobalData>& gd, Teuchos::ParameterList& params,
                            SolveContext& context)
      : newton_(gd, params), context_(context) {}
  bool reset(const Teuchos::RCP<NOX::GlobalData>& gd, Teuchos::ParameterList& params) override {
    return newton_.reset(gd, params);
  }
  bool compute(NOX::Abstract::Vector& dir, NOX::Abstract::Group& grp,
               const NOX::Solver::Generic& solver) override {
    context_.residual_history.push_back(grp.getNormF());
    bool ok = true;
    try {
      ok = newton_.compute(dir, grp, solver);
    } catch (const std::exception&) {
      ok = false; // NOX throws when the linear solve fails without rescue
    }
    // A linear solve to relative residual eta < 1 gives a descent direction
    // (F.J d = -|F|^2 - F.r <= -(1 - eta) |F|^2), so the slope costs a product only
    // when the solve fell short.
    bool descent = ok && context_.last_solve_converged && context_.last_solve_residual < kDescentResidual;
    if (ok && !descent) {
      auto jd = dir.clone(NOX::ShapeCopy);
      grp.applyJacobian(dir, *jd);
      descent = grp.getF().innerProduct(*jd) < 0;
    }
    if (!descent) {
      grp.computeGradient();
      dir.update(-1.0, grp.getGradient(), 0.0);
      ++context_.steepest_descent_fallbacks;
    }
    if (context_.energy_merit) {
      const double predicted_decrease = -0.5 * grp.getF().innerProduct(dir);
      const double energy = dynamic_cast<const NewmarkGroup&>(grp).energy();
      context_.energy_resolves_decrease = predicted_decrease > 1e-10 * std::abs(energy);
    }
    return true;
  }
  bool compute(NOX::Abstract::Vector& dir, NOX::Abstract::Group& grp,
               const NOX::Solver::LineSearchBased& solver) override {
    return compute(dir, grp, static_cast<const NOX::Solver::Generic&>(solver));
  }

private:
  NOX::Direction::Newton newton_;
  SolveContext& context_;
};

class DirectionFactory : public NOX::Direction::UserDefinedFactory {
public:
  explicit DirectionFactory(SolveContext& context) : context_(context) {}
  Teuchos::RCP<NOX::Direction::Generic> buildDirection(const Teuchos::RCP<NOX::GlobalData>& gd,
                                                       Teuchos::ParameterList& params) const override {
    return Teuchos::rcp(new NewtonWithDescentFallback(gd, params, context_));
  }

private:
  SolveContext& context_;
};

// ---------------------------------------------------------------- merit
// The incremental potential E(du) (Gast et al. 2015): G = grad E, so the slope
// along d is G . d.
// Falls back to 1/2 |G|^2 while E cannot resolve the decrease (see SolveContext).
class IncrementalPotentialMerit : public NOX::MeritFunction::Generic {
public:
  explicit IncrementalPotentialMerit(const SolveContext& context) : context_(context) {}
  double computef(const NOX::Abstract::Group& grp) const override {
    if (!context_.energy_resolves_decrease) return 0.5 * grp.getNormF() * grp.getNormF();
    return dynamic_cast<const NewmarkGroup&>(grp).energy();
  }
  void computeGradient(const NOX::Abstract::Group& grp, NOX::Abstract::Vector& result) const override {
    if (!context_.energy_resolves_decrease) {
      grp.applyJacobianTranspose(grp.getF(), result);
      return;
    }
    result = grp.getF();
  }
  double computeSlope(const NOX::Abstract::Vector& dir, const NOX::Abstract::Group& grp) const override {
    if (!context_.energy_resolves_decrease) {
      auto jd = dir.clone(NOX::ShapeCopy);
      grp.applyJacobian(dir, *jd);
      return grp.getF().innerProduct(*jd);
    }
    return grp.getF().innerProduct(dir);
  }
  double computeQuadraticModel(const NOX::Abstract::Vector& dir, const NOX::Abstract::Group& grp) const override {
    auto hd = dir.clone(NOX::ShapeCopy);
    grp.applyJacobian(dir, *hd);
    return computef(grp) + computeSlope(dir, grp) + 0.5 * dir.innerProduct(*hd);
  }
  void computeQuadraticMinimizer(const NOX::Abstract::Group& grp, NOX::Abstract::Vector& result) const override {
    result.update(-1.0, grp.getF(), 0.0);
  }
  const std::string& name() const override { return name_; }

private:
  const SolveContext& context_;
  std::string name_ = "incremental potential";
};

// ---------------------------------------------------------------- integrator
class ImplicitSolver : public TimeIntegrator {
public:
  explicit ImplicitSolver(SimulationState& state)
      : state_(state), settings_(state.scene.implicit), problem_(state, timers_),
        overrides_(read_parameter_file(settings_.parameter_file)) {
    // The state's ranks (a state on one rank of several, MPI_COMM_SELF, solves alone).
    comm_ = Teuchos::rcp(new Teuchos::MpiComm<int>(state.domain ? state.domain->comm() : MPI_COMM_SELF));
    linear_ = std::make_unique<ImplicitLinearSolver>(problem_, settings_, comm_, timers_, overrides_);
    linear_->set_symmetric_operator(has_potential() && settings_.jvp == "exact");
  }

  std::string name() const override { return "implicit"; }
  double cfl_dt() const override { return state_.cfl_dt(); }
  std::map<std::string, double> carried_state() const override {
    std::map<std::string, double> state = linear_->carried_state();
    state["acceleration_initialised"] = problem_.acceleration_initialised() ? 1.0 : 0.0;
    return state;
  }
  void restore_carried_state(const std::map<std::string, double>& state) override {
    linear_->restore_carried_state(state);
    const auto it = state.find("acceleration_initialised");
    if (it == state.end()) throw std::runtime_error("checkpoint lacks the implicit solver's acceleration state");
    problem_.set_acceleration_initialised(it->second != 0.0);
  }

  // Whether R is the gradient of an incremental potential (so H is symmetric): plastic
  // flow, friction and velocity kinematics have none.
  bool has_potential() const {
    return settings_.kinematics == "newmark" && !has_plastic_material(state_.materials) &&
           !problem_.has_friction();
  }

  StepOutcome step(double t, double dt) override {
    StepOutcome outcome;
    const long builds_before = linear_->preconditioner_builds(), products_before = linear_->products_applied();
    const long fallbacks_before = linear_->krylov_fallbacks();
    outcome.conjugate_gradients = linear_->conjugate_gradients();
    bool changed = problem_.begin_step(t, dt);
    // Contact with separate or frictional colliders: solve, re-check the active set
    // at the solution, re-solve (from that solution when the layout stays) until it
    // holds, at most kContactPasses solves; the last solution is committed.
    constexpr int kContactPasses = 6;
    const bool contacts = problem_.has_contact_rules();
    Teuchos::RCP<TpetraVector> warm_start, solution;
    for (int pass = 0;; ++pass) {
      if (changed || linear_->map().is_null()) {
        linear_->rebuild_layout();
        warm_start = Teuchos::null;
      }
      linear_->choose_product();
      TpetraVector x0(linear_->map());
      if (warm_start.is_null())
        linear_->exchange().produce(x0, [&](const FreeVector& x) { problem_.predictor(x); });
      else
        Tpetra::deep_copy(x0, *warm_start);
      solution = solve(x0, outcome);
      outcome.preconditioner_builds = static_cast<int>(linear_->preconditioner_builds() - builds_before);
      outcome.jacobian_products = static_cast<int>(linear_->products_applied() - products_before);
      outcome.krylov_fallbacks = static_cast<int>(linear_->krylov_fallbacks() - fallbacks_before);
      if (!outcome.converged) return outcome; // particles untouched: the caller retries
      if (!contacts || pass + 1 >= kContactPasses) break;
      if (problem_.update_contact_set(linear_->exchange().overlap(*solution)) == 0) break;
      warm_start = solution;
      changed = problem_.classify();
    }
    // The converged state must not invert any particle.
    const InternalForceResult r = problem_.trial_check(linear_->exchange().overlap(*solution));
    if (!(r.min_J > 0)) {
      outcome.converged = false;
      outcome.failure = "inverted particle (min det F = " + std::to_string(r.min_J) + ")";
      return outcome;
    }
    problem_.commit(linear_->exchange().overlap(*solution));
    outcome.clamped_mass = clamp_particles_to_grid(state_.grid, state_.particles);
    if (state_.domain) outcome.clamped_mass = state_.domain->sum(outcome.clamped_mass);
    return outcome;
  }

  // One Newton solve from x0 on the current DOF layout: its solution (a copy: the
  // solver's group dies with it); adds its counts to `outcome` (converged = false with
  // the reason when it fails).
  Teuchos::RCP<TpetraVector> solve(const TpetraVector& x0, StepOutcome& outcome) {
    SolveContext context;
    context.problem = &problem_;
    context.linear = linear_.get();
    context.settings = &settings_;
    context.energy_merit = settings_.merit == "energy" || (settings_.merit == "auto" && has_potential());
    context.preconditioner_ready = linear_->reuse_preconditioner(problem_.time_step());
    // auto: chord steps where the step has a potential; a plastic return map's kinks
    // made them cost iterations (sand_collapse at dt = 1e-2: 33 -> 44 Newton).
    context.chord_steps =
        settings_.jacobian_update == "converging" || (settings_.jacobian_update == "auto" && has_potential());
    auto group = Teuchos::rcp(new NewmarkGroup(context, x0));
    group->computeF();
    const double initial_norm = group->getNormF();

    using namespace NOX::StatusTest;
    auto converged = Teuchos::rcp(new Combo(Combo::OR));
    converged->addStatusTest(Teuchos::rcp(new NormF(settings_.atol, NormF::Unscaled)));
    converged->addStatusTest(Teuchos::rcp(new NormF(*group, settings_.rtol, NormF::Unscaled)));
    auto tests = Teuchos::rcp(new Combo(Combo::OR));
    tests->addStatusTest(Teuchos::rcp(new FiniteValue()));
    tests->addStatusTest(converged);
    const int max_newton =
        settings_.max_newton > 0 ? settings_.max_newton : (has_plastic_material(state_.materials) ? 60 : 30);
    tests->addStatusTest(Teuchos::rcp(new MaxIters(max_newton)));
    tests->addStatusTest(Teuchos::rcp(new Stagnation(6, 0.999)));

    auto params = nox_parameters(context);
    NOX::StatusTest::StatusType status = NOX::StatusTest::Unconverged;
    int newton_iterations = 0;
    Teuchos::RCP<const NewmarkGroup> solution = group;
    try {
      auto solver = NOX::Solver::buildSolver(group, tests, params);
      status = solver->solve();
      newton_iterations = solver->getNumIterations();
      solution =
          Teuchos::rcp_dynamic_cast<const NewmarkGroup>(Teuchos::rcpFromRef(solver->getSolutionGroup()), true);
      const auto& ls = params->sublist("Line Search").sublist("Output");
      if (ls.isParameter("Total Number of Line Search Inner Iterations"))
        outcome.line_search_backtracks += ls.get<int>("Total Number of Line Search Inner Iterations");
    } catch (const std::exception& e) {
      outcome.converged = false;
      outcome.failure = std::string("nonlinear solver error: ") + e.what();
    }
    outcome.newton_iterations += newton_iterations;
    outcome.linear_iterations += context.linear_iterations;
    outcome.jacobian_builds += context.jacobian_builds;
    outcome.unknowns = static_cast<long long>(linear_->map()->getGlobalNumElements());
    outcome.residual_norm = solution->getNormF();
    outcome.residual_ratio = initial_norm > 0 ? outcome.residual_norm / initial_norm : 0.0;
    outcome.residual_history = context.residual_history;
    outcome.residual_history.push_back(outcome.residual_norm);
    outcome.steepest_descent_fallbacks += context.steepest_descent_fallbacks;
    if (outcome.failure.empty() && status != NOX::StatusTest::Converged) {
      outcome.converged = false;
      outcome.failure = !std::isfinite(outcome.residual_norm)
                            ? "non-finite residual"
                            : "Newton did not converge in " + std::to_string(newton_iterations) +
                                  " iterations (|R|/|R0| = " + std::to_string(outcome.residual_ratio) + ")";
    }
    return Teuchos::rcp(new TpetraVector(solution->x(), Teuchos::Copy));
  }

private:
  Teuchos::RCP<Teuchos::ParameterList> nox_parameters(SolveContext& context) {
    auto p = Teuchos::rcp(new Teuchos::ParameterList("NOX"));
    p->set("Nonlinear Solver", "Line Search Based");
    p->sublist("Printing").set("Output Information", 0);
    Teuchos::ParameterList& dir = p->sublist("Direction");
    dir.set("Method", "User Defined");
    dir.set("User Defined Direction Factory",
            Teuchos::RCP<NOX::Direction::UserDefinedFactory>(new DirectionFactory(context)));
    Teuchos::ParameterList& newton = dir.sublist("Newton");
    newton.set("Forcing Term Method", settings_.forcing == "constant" ? "Constant" : "Type 2");
    newton.set("Forcing Term Initial Tolerance", settings_.forcing_initial_tolerance);
    newton.set("Forcing Term Minimum Tolerance", 1e-8);
    newton.set("Forcing Term Maximum Tolerance", kMaxForcing);
    newton.set("Rescue Bad Newton Solve", true);
    newton.sublist("Linear Solver").set("Tolerance", settings_.linear_tolerance);
    Teuchos::ParameterList& ls = p->sublist("Line Search");
    ls.set("Method", "Polynomial");
    Teuchos::ParameterList& poly = ls.sublist("Polynomial");
    poly.set("Default Step", 1.0); // the full Newton step first
    poly.set("Max Iters", 12);
    poly.set("Minimum Step", 1e-8);
    poly.set("Recovery Step Type", "Constant");
    // A failed energy line search means the decrease fell below round-off of E (near
    // convergence): take the full step; divergence is still caught by the status tests.
    poly.set("Recovery Step", 1.0);
    poly.set("Interpolation Type", "Quadratic");
    poly.set("Sufficient Decrease Condition", "Armijo-Goldstein");
    poly.set("Alpha Factor", 1e-4);
    poly.set("Force Interpolation", false);
    if (context.energy_merit) {
      p->sublist("Solver Options")
          .set("User Defined Merit Function",
               Teuchos::RCP<NOX::MeritFunction::Generic>(new IncrementalPotentialMerit(context)));
    }
    if (overrides_.isSublist("NOX")) p->setParameters(overrides_.sublist("NOX"));
    return p;
  }

  SimulationState& state_;
  const ImplicitSettings& settings_;
  NewmarkProblem problem_;
  Teuchos::ParameterList overrides_;
  Teuchos::RCP<const Teuchos::Comm<int>> comm_;
  std::unique_ptr<ImplicitLinearSolver> linear_;
};

} // namespace

std::unique_ptr<TimeIntegrator> make_implicit_solver(SimulationState& state) {
  return std::make_unique<ImplicitSolver>(state);
}

} // namespace ipg

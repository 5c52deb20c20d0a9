#pragma once
// The Newton systems H d = -G of the implicit step: Belos GMRES over the Hessian
// (matrix-free particle pass or assembled tangent, chosen per step), right-
// preconditioned by the paper's diagonal, the exact node-block diagonal, Ifpack2
// (Jacobi, ILU(k), Chebyshev, additive Schwarz) on the assembled tangent, or MueLu
// multigrid (algebraic or on the grid's hierarchy) on its node-block form. Belos,
// Ifpack2 and MueLu stay behind pimpls so that only implicit_linear_solver.cpp and
// multigrid_preconditioner.cpp compile their templates.
#include "core/scene.hpp"
#include "solvers/free_dof_exchange.hpp"
#include "solvers/newmark_problem.hpp"
#include "solvers/time_integrator.hpp"
#include <Teuchos_ParameterList.hpp>
#include <map>
#include <memory>

namespace ipg {

struct LinearSolveResult {
  int iterations = 0;
  double achieved_tolerance = 0;
  bool converged = false;
};

class ImplicitLinearSolver {
public:
  // `overrides` may hold "Belos", "Ifpack2" and "MueLu" sublists merged over our defaults.
  ImplicitLinearSolver(NewmarkProblem& problem, const ImplicitSettings& settings,
                       Teuchos::RCP<const Teuchos::Comm<int>> comm, PhaseTimers& timers,
                       const Teuchos::ParameterList& overrides);
  ~ImplicitLinearSolver();

  // New map (and matrix patterns, preconditioner structure) for a new DOF layout.
  void rebuild_layout();
  Teuchos::RCP<const TpetraMap> map() const;
  // Between the map and the kernels' overlap views (the identity on one rank).
  const FreeDofExchange& exchange() const;
  // Once per step, after NewmarkProblem::begin_step: matrix-free or assembled product.
  void choose_product();
  bool assembled_product() const;
  // The assembled product, where (by choose_product's calibrated costs) an assembly
  // costs at least kCostlyBuildShare of a Newton iteration's products.
  bool costly_builds() const;
  // After NewmarkProblem::setup_jacobian: refresh the preconditioner (matrix values,
  // numeric set-up) and, with the assembled product, the product matrix.
  void update_preconditioner();
  void update_product();
  // Block Jacobi with the assembled product on one rank, and patch Jacobi (always on
  // the assembled product): update_preconditioner reads the blocks from the product
  // matrix (call it after update_product), and NewmarkProblem::setup_jacobian need not
  // compute them from the particles.
  bool preconditioner_from_product() const;
  // Whether the preconditioner built at an earlier step may serve this one
  // (`preconditioner_update: lagged`): an assembled preconditioner on an unchanged
  // layout and step size, younger than kMaxLagSolves Newton solves, whose last Newton
  // solve took not many more GMRES iterations than the one that built it. Call once
  // per Newton solve, before its first iteration.
  bool reuse_preconditioner(double dt);
  long preconditioner_builds() const; // numeric set-ups so far
  long products_applied() const;      // Hessian products so far
  // Whether the Newton matrix is symmetric (the step has a potential and the product
  // is exact): with `krylov: auto` and a symmetric preconditioner, the solves then use
  // conjugate gradients; `krylov: cg` uses them whatever this says.
  void set_symmetric_operator(bool symmetric);
  bool conjugate_gradients() const;
  long krylov_fallbacks() const; // CG solves that broke down and were re-solved by GMRES
  // Solves H x = b to relative tolerance `tolerance` (x holds the initial guess).
  LinearSolveResult solve(const TpetraVector& b, TpetraVector& x, double tolerance);
  // The running GMRES mean and the measured costs choose_product decides by.
  std::map<std::string, double> carried_state() const;
  void restore_carried_state(const std::map<std::string, double>& state);
  // y = H x with this step's product.
  void apply(const TpetraVector& x, TpetraVector& y) const;

private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

} // namespace ipg

#pragma once
// The Newton systems H d = -G of the implicit step: Belos GMRES over a
// matrix-free Hessian operator, right-preconditioned by the paper's diagonal, the
// exact node-block diagonal, or Ifpack2 (Jacobi, ILU(k), Chebyshev, additive
// Schwarz) on the assembled tangent matrix. Belos and Ifpack2 stay behind a pimpl
// so that only implicit_linear_solver.cpp compiles their templates.
#include "core/scene.hpp"
#include "solvers/newmark_problem.hpp"
#include "solvers/time_integrator.hpp"
#include <Teuchos_ParameterList.hpp>
#include <Tpetra_Map.hpp>
#include <Tpetra_Vector.hpp>
#include <memory>

namespace ipg {

using TpetraMap = Tpetra::Map<>;
using TpetraVector = Tpetra::Vector<double>;
using TpetraMultiVector = Tpetra::MultiVector<double>;

struct LinearSolveResult {
  int iterations = 0;
  double achieved_tolerance = 0;
  bool converged = false;
};

class ImplicitLinearSolver {
public:
  // `overrides` may hold "Belos" and "Ifpack2" sublists merged over our defaults.
  ImplicitLinearSolver(NewmarkProblem& problem, const ImplicitSettings& settings,
                       Teuchos::RCP<const Teuchos::Comm<int>> comm, PhaseTimers& timers,
                       const Teuchos::ParameterList& overrides);
  ~ImplicitLinearSolver();

  // New map (and matrix pattern, preconditioner structure) for a new DOF layout.
  void rebuild_layout();
  Teuchos::RCP<const TpetraMap> map() const;
  // After NewmarkProblem::setup_jacobian: refresh matrix values / preconditioner.
  void update_preconditioner();
  // Solves H x = b to relative tolerance `tolerance` (x holds the initial guess).
  LinearSolveResult solve(const TpetraVector& b, TpetraVector& x, double tolerance);
  // y = H x through the matrix-free operator.
  void apply(const TpetraVector& x, TpetraVector& y) const;

private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Raw views of a Tpetra vector's local entries, for the kernels.
ConstFreeVector local_view(const TpetraVector& v);
FreeVector local_view(TpetraVector& v);

} // namespace ipg

#pragma once
// Multigrid preconditioners for the Newton systems, on the SPD-projected tangent in
// the node-block layout (3 unknowns per free node):
//  - "amg": MueLu's smoothed aggregation with the six rigid-body modes as near-null
//    space, Chebyshev smoothing (Ifpack2), KLU2 on the coarsest level; rebuilt at every
//    numeric set-up;
//  - "gmg": the grid's own 2h hierarchy (kernels/grid_hierarchy.hpp) in our V-cycle:
//    Galerkin coarse matrices P^T A P by Tpetra's triple product, whose patterns are
//    kept per layout, and Ifpack2 Chebyshev smoothers whose lambda_max power
//    iterations restart from the previous set-up's vector.
// MueLu's and Ifpack2's templates stay in multigrid_preconditioner.cpp.
#include "kernels/grid_hierarchy.hpp"
#include "solvers/time_integrator.hpp"
#include <Teuchos_ParameterList.hpp>
#include <Tpetra_CrsMatrix.hpp>
#include <Tpetra_Operator.hpp>
#include <memory>
#include <string>

namespace ipg {

struct MultigridLayout {
  std::vector<NodeIndex3> nodes; // free nodes, in free-node order
  std::vector<char> fixed;       // 3 per node: Dirichlet component
  double h = 0;
};

class MultigridPreconditioner {
public:
  // `overrides` are merged over our defaults: the parameter file's "MueLu" sublist for
  // amg, its "gmg" sublist for gmg (max levels, coarse size, smoothing, smoother,
  // coarsest smoother, warm eigenvalue iterations).
  MultigridPreconditioner(std::string kind, const Teuchos::ParameterList& overrides, PhaseTimers& timers);
  ~MultigridPreconditioner();

  // A new node-block matrix object (new DOF layout): the next compute() rebuilds
  // what is kept per layout too (gmg: levels, patterns, smoothers; amg: near-null space).
  void set_layout(Teuchos::RCP<Tpetra::CrsMatrix<double>> matrix, const MultigridLayout& layout);
  // After the matrix values changed: the numeric set-up.
  void compute();
  // The V-cycle on the node-block map.
  Teuchos::RCP<Tpetra::Operator<double>> node_block_operator() const;

private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

} // namespace ipg

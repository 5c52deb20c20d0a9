#pragma once
// Multigrid preconditioners for the Newton systems, built by MueLu on the
// SPD-projected tangent in the node-block layout (3 unknowns per free node):
//  - "amg": smoothed aggregation with the six rigid-body modes as near-null space;
//  - "gmg": the grid's own 2h hierarchy (kernels/grid_hierarchy.hpp) handed to MueLu
//    as user prolongators, Galerkin coarse operators P^T A P.
// Both smooth with Ifpack2 Chebyshev and solve the coarsest level with KLU2. MueLu's
// templates stay in multigrid_preconditioner.cpp.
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
  // `overrides` are merged over our MueLu defaults (the parameter file's "MueLu").
  MultigridPreconditioner(std::string kind, const Teuchos::ParameterList& overrides, PhaseTimers& timers);
  ~MultigridPreconditioner();

  // A new node-block matrix object (new DOF layout): the next compute() rebuilds
  // the prolongators and near-null spaces too.
  void set_layout(Teuchos::RCP<Tpetra::CrsMatrix<double>> matrix, const MultigridLayout& layout);
  // After the matrix values changed: the hierarchy's set-up (the prolongators and
  // near-null spaces are built once per layout).
  void compute();
  // The V-cycle on the node-block map.
  Teuchos::RCP<Tpetra::Operator<double>> node_block_operator() const;

private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

} // namespace ipg

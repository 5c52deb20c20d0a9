#pragma once
// The unknowns of an implicit step as Tpetra sees them: the free DOFs (the Krylov
// space) or the node blocks (3 per free node, multigrid's). On one rank the map is
// this rank's unknowns and vectors go to the kernels as they are. On several, a rank's
// kernels work on the unknowns of all its nodes (the overlap: a slab-edge node is on
// two or more ranks), while NOX, Belos and the preconditioners work on a one-to-one map
// in which the lowest of those ranks owns the node: a vector's ghosts are imported
// before a kernel reads it, and a kernel's result (complete at every node it holds,
// the slab-edge sums being done inside the kernels) is cut back to the owned entries.
#include "solvers/newmark_problem.hpp"
#include <Teuchos_Comm.hpp>
#include <Tpetra_Import.hpp>
#include <Tpetra_Map.hpp>
#include <Tpetra_Vector.hpp>
#include <vector>

namespace ipg {

using TpetraMap = Tpetra::Map<>;
using TpetraVector = Tpetra::Vector<double>;
using TpetraMultiVector = Tpetra::MultiVector<double>;
using TpetraImport = Tpetra::Import<>;

// Raw views of a Tpetra vector's local entries, for the kernels.
ConstFreeVector local_view(const TpetraVector& v);
FreeVector local_view(TpetraVector& v);

class FreeDofExchange {
public:
  FreeDofExchange(Teuchos::RCP<const Teuchos::Comm<int>> comm, MatrixLayout layout);
  // The problem's current layout (collective on several ranks).
  void rebuild(const NewmarkProblem& problem);
  Teuchos::RCP<const TpetraMap> map() const { return owned_; }
  Teuchos::RCP<const TpetraMap> overlap_map() const { return overlap_map_; } // map() on one rank
  bool distributed() const { return !importer_.is_null(); }
  // Overlap indices of the owned unknowns, and the free nodes this rank owns (both
  // null on one rank: all of them). Host copy of the latter too.
  const DeviceView<const int*>* owned_unknowns() const { return distributed() ? &owned_in_overlap_ : nullptr; }
  const DeviceView<const int*>* owned_nodes() const { return distributed() ? &owned_nodes_ : nullptr; }
  const std::vector<int>& owned_nodes_host() const { return owned_nodes_host_; }

  // The overlap view of `owned` (its ghosts imported); valid until the next call.
  ConstFreeVector overlap(const TpetraVector& owned) const;
  // An overlap work view for a kernel's result, and that result cut back to `owned`.
  FreeVector overlap_result() const;
  void restrict_to_owned(TpetraVector& owned) const;
  // out = op(in) with op(ConstFreeVector, FreeVector) on overlap views.
  template <class Op> void apply(const TpetraVector& in, TpetraVector& out, Op&& op) const {
    if (!distributed()) {
      op(local_view(in), local_view(out));
      return;
    }
    op(overlap(in), overlap_result());
    restrict_to_owned(out);
  }
  // out = op(FreeVector) on an overlap view.
  template <class Op> void produce(TpetraVector& out, Op&& op) const {
    if (!distributed()) {
      op(local_view(out));
      return;
    }
    op(overlap_result());
    restrict_to_owned(out);
  }

private:
  Teuchos::RCP<const Teuchos::Comm<int>> comm_;
  MatrixLayout layout_;
  Teuchos::RCP<const TpetraMap> owned_, overlap_map_;
  Teuchos::RCP<const TpetraImport> importer_; // null on one rank
  DeviceView<const int*> owned_in_overlap_, owned_nodes_;
  std::vector<int> owned_nodes_host_;
  Teuchos::RCP<TpetraVector> in_, out_; // overlap work vectors
};

} // namespace ipg

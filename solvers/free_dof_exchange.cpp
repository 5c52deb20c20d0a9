#include "solvers/free_dof_exchange.hpp"
#include <Tpetra_TieBreak.hpp>
#include <stdexcept>
#include <string>

namespace ipg {
namespace {

using LocalOrdinal = TpetraMap::local_ordinal_type;
using GlobalOrdinal = TpetraMap::global_ordinal_type;

// An unknown held by several ranks goes to the lowest of them: the same for every
// unknown of a node (held by the same ranks), and the same on every run.
class LowestRank : public Tpetra::Details::TieBreak<LocalOrdinal, GlobalOrdinal> {
public:
  bool mayHaveSideEffects() const override { return false; }
  std::size_t selectedIndex(GlobalOrdinal,
                            const std::vector<std::pair<int, LocalOrdinal>>& holders) const override {
    std::size_t lowest = 0;
    for (std::size_t i = 1; i < holders.size(); ++i)
      if (holders[i].first < holders[lowest].first) lowest = i;
    return lowest;
  }
};

} // namespace

ConstFreeVector local_view(const TpetraVector& v) {
  auto view = v.getLocalViewDevice(Tpetra::Access::ReadOnly);
  return Kokkos::subview(view, Kokkos::ALL(), 0);
}
FreeVector local_view(TpetraVector& v) {
  auto view = v.getLocalViewDevice(Tpetra::Access::ReadWrite);
  return Kokkos::subview(view, Kokkos::ALL(), 0);
}

FreeDofExchange::FreeDofExchange(Teuchos::RCP<const Teuchos::Comm<int>> comm, MatrixLayout layout)
    : comm_(std::move(comm)), layout_(layout) {}

void FreeDofExchange::rebuild(const NewmarkProblem& problem) {
  if (comm_->getSize() == 1) {
    owned_ = Teuchos::rcp(new TpetraMap(static_cast<Tpetra::global_size_t>(problem.unknowns(layout_)), 0, comm_));
    overlap_map_ = owned_;
    importer_ = Teuchos::null;
    return;
  }
  const std::vector<long long> global_ids = problem.global_ids(layout_);
  const std::vector<GlobalOrdinal> ids(global_ids.begin(), global_ids.end());
  overlap_map_ = Teuchos::rcp(new TpetraMap(Teuchos::OrdinalTraits<Tpetra::global_size_t>::invalid(),
                                            Teuchos::ArrayView<const GlobalOrdinal>(ids), 0, comm_));
  owned_ = Tpetra::createOneToOne(overlap_map_, LowestRank());
  importer_ = Teuchos::rcp(new TpetraImport(owned_, overlap_map_));
  const std::vector<int> unknown_node = problem.unknown_nodes(layout_);
  const std::size_t owned_count = owned_->getNodeNumElements();
  std::vector<int> owned(owned_count);
  owned_nodes_host_.clear();
  for (std::size_t j = 0; j < owned_count; ++j) {
    const LocalOrdinal local =
        overlap_map_->getLocalElement(owned_->getGlobalElement(static_cast<LocalOrdinal>(j)));
    if (local == Teuchos::OrdinalTraits<LocalOrdinal>::invalid())
      throw std::logic_error("FreeDofExchange: an owned unknown is not among the rank's own");
    owned[j] = local;
    // A node's unknowns are consecutive in both layouts.
    if (owned_nodes_host_.empty() || owned_nodes_host_.back() != unknown_node[local])
      owned_nodes_host_.push_back(unknown_node[local]);
  }
  owned_in_overlap_ = to_device(owned, "implicit.owned_unknowns");
  owned_nodes_ = to_device(owned_nodes_host_, "implicit.owned_nodes");
  in_ = Teuchos::rcp(new TpetraVector(overlap_map_));
  out_ = Teuchos::rcp(new TpetraVector(overlap_map_));
}

ConstFreeVector FreeDofExchange::overlap(const TpetraVector& owned) const {
  if (!distributed()) return local_view(owned);
  in_->doImport(owned, *importer_, Tpetra::INSERT);
  return local_view(static_cast<const TpetraVector&>(*in_));
}

FreeVector FreeDofExchange::overlap_result() const {
  if (!distributed()) throw std::logic_error("FreeDofExchange::overlap_result on one rank");
  return local_view(*out_);
}

void FreeDofExchange::restrict_to_owned(TpetraVector& owned) const {
  const ConstFreeVector from = local_view(static_cast<const TpetraVector&>(*out_));
  const FreeVector to = local_view(owned);
  auto index = owned_in_overlap_;
  Kokkos::parallel_for(
      "ipg::restrict_to_owned", Kokkos::RangePolicy<ExecSpace>(0, index.extent(0)),
      KOKKOS_LAMBDA(const int j) { to(j) = from(index(j)); });
  Kokkos::fence();
}

} // namespace ipg

#pragma once
// The run spread over MPI ranks. The grid's cells are cut into one box per rank,
// balanced by particle count: slabs (layers of cells along x) or a recursive bisection
// (each box split across the axis of its particles' widest spread); a particle lives on
// the rank of its cell's
// box and moves there (migrate) at the start of every step. A particle's stencil
// reaches from one node plane before its cell to two after it (per axis), so only the
// three node planes at each inner box face can receive contributions from other ranks:
// after P2G those are summed across ranks (a Tpetra Export with ADD) and the sums
// returned to every rank holding them (the reverse Import). Every rank then updates all
// of its nodes as one rank would.
// With one rank nothing here runs: a run without MPI pays nothing for it.
#include "core/grid.hpp"
#include "core/particles.hpp"
#include "kernels/particle_exchange.hpp"
#include <cstdint>
#include <memory>
#include <mpi.h>
#include <string>
#include <vector>

namespace ipg {

// Node fields to sum over ranks, by kind.
struct SharedFields {
  std::vector<DeviceView<double*>> scalars;
  std::vector<DeviceView<double* [3]>> vectors;
  std::vector<DeviceView<double* [3][3]>> tensors;
};

class DomainDecomposition {
public:
  // Boxes balanced for the particles however they are spread over the ranks (at set-up
  // all on rank 0), then each particle sent to its owner (collective). `method`:
  // "slabs" or "bisection".
  DomainDecomposition(MPI_Comm comm, const Grid& grid, Particles& particles, std::vector<MaterialRange>& materials,
                      const std::string& method = "slabs");
  ~DomainDecomposition();
  int rank() const { return rank_; }
  int size() const { return size_; }
  bool is_root() const { return rank_ == 0; }
  MPI_Comm comm() const { return comm_; }

  // Rank r's cells, and the rank whose box holds a cell.
  const CellBox& box(int r) const { return boxes_[r]; }
  int owner_of_cell(const int cell[3]) const;

  // Moves every particle to the rank owning its cell (collective), the receiver keeping
  // its particles grouped by material. First re-cuts the boxes when a rank holds more
  // than 20 % more or fewer particles than the mean and a new cut is better. Returns
  // whether this rank's particles changed (indices then name other particles).
  bool migrate(const Grid& grid, Particles& particles, std::vector<MaterialRange>& materials);

  // Sums the nodes that two ranks may both hold across ranks (collective, after a
  // scatter such as P2G); every rank holding one gets the total. Each field once per
  // scatter: a second sum would add the other ranks' shares again.
  void sum_shared_nodes(const Grid& grid, const SharedFields& fields);

  // Collective reductions.
  double max(double value) const;
  double min(double value) const;
  double sum(double value) const;
  long long sum(long long value) const;
  bool all(bool value) const;
  std::uint64_t wrapping_sum(std::uint64_t value) const;
  // Rank 0's string on every rank.
  std::string broadcast(const std::string& value) const;

  // Every particle on rank 0 in input order (particle q has id q); an empty set on the
  // other ranks (collective).
  Particles gather(const Particles& local) const;

  // What crossed ranks so far.
  struct Traffic {
    long long migrated_particles = 0, migration_bytes = 0;
    long long shared_node_sums = 0, shared_node_bytes = 0; // summed over steps and ranks' sends
    int repartitions = 0, exchange_rebuilds = 0;
  };
  Traffic traffic() const;                        // this rank's share
  double imbalance() const { return imbalance_; } // max |count - mean| / mean at the last migration

private:
  struct SharedNodes; // the Tpetra maps and exporter of the current node layout
  MPI_Comm comm_;
  int rank_ = 0, size_ = 1;
  std::string method_;
  std::vector<CellBox> boxes_;        // per rank
  DeviceView<CellBox*> boxes_device_; // the same, for the kernels
  std::unique_ptr<SharedNodes> shared_;
  Traffic traffic_;
  double imbalance_ = 0;
  int steps_since_balance_attempt_ = 0;
  // A new cut for the particles where they are now (collective).
  std::vector<CellBox> cut(const Grid& grid, const Particles& particles) const;
  std::vector<CellBox> slabs(const std::vector<long long>& per_layer) const;
  void bisect(const Grid& grid, const Particles& particles, const CellBox& box, int first_rank, int ranks,
              std::vector<CellBox>& boxes) const;
  std::vector<long long> global_layers(const Grid& grid, const Particles& particles, int axis,
                                       const CellBox* within) const;
  void set_boxes(const std::vector<CellBox>& boxes);
  double imbalance_of(const std::vector<long long>& per_rank) const;
  std::vector<long long> per_rank_counts(int local_count) const;
};

} // namespace ipg

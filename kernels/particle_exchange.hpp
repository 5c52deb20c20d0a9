#pragma once
// Whole particles as rows of doubles, for moving them between MPI ranks: every
// per-particle array in for_each_particle_array's order (ints and floats are exact in a
// double), and the per-particle queries a domain decomposition needs.
#include "core/grid.hpp"
#include "core/particles.hpp"
#include <vector>

namespace ipg {

// Doubles per particle row: the colour coefficients and the plastic state included
// where the set has them.
int particle_row_width(const Particles& particles);

// Writes particles rows(0 .. rows.extent(0) - 1), one row each, into buffer (row i at
// i * particle_row_width).
void pack_particle_rows(const Particles& particles, const DeviceView<int*>& rows,
                        const DeviceView<double*>& buffer);
// A set of `count` particles read from rows written by pack_particle_rows of a set laid
// out like `like` (colour coefficients, plastic state).
Particles unpack_particle_rows(const DeviceView<double*>& buffer, int count, const Particles& like);

// Particles picked from a followed by b (laid out alike), in one pass: row q is a's
// particle order(q) when order(q) < a.count, else b's particle order(q) - a.count.
Particles pick_particles(const Particles& a, const Particles& b, const DeviceView<int*>& order);

// A box of cells [lo, hi) per axis: one rank's part of the grid.
struct CellBox {
  int lo[3] = {0, 0, 0}, hi[3] = {0, 0, 0};
  KOKKOS_INLINE_FUNCTION bool contains(const int cell[3]) const {
    return cell[0] >= lo[0] && cell[0] < hi[0] && cell[1] >= lo[1] && cell[1] < hi[1] && cell[2] >= lo[2] &&
           cell[2] < hi[2];
  }
};

// Particles per layer of cells along `axis` (grid.n of them), counting only those whose
// cell lies in `within` (null: all). A cell index is clamped into the grid.
std::vector<long long> particles_per_layer(const Grid& grid, const Particles& particles, int axis = 0,
                                           const CellBox* within = nullptr);

// The rank each particle belongs to, the one whose box holds its (clamped) cell, into
// destination; returns how many particles go to each of the `ranks` ranks.
std::vector<int> particle_destinations(const Grid& grid, const Particles& particles,
                                       const DeviceView<CellBox*>& boxes, DeviceView<int*>& destination);
// The indices of the particles whose destination is not `me`, grouped by destination
// (index order within one); first[r] is where destination r's group starts.
DeviceView<int*> rows_leaving(const DeviceView<int*>& destination, int me, const std::vector<int>& first);
// For the set `mine` followed by `arrived`: keep(q) for mine's particles staying on
// `me` and for every arrival, and each one's material index.
void staying_and_arrived(const Particles& mine, const Particles& arrived, const DeviceView<int*>& destination,
                         int me, DeviceView<int*>& keep, DeviceView<int*>& material);

// The indices q with keep(q) != 0 grouped by their material's range (material(q) is the
// material index), in index order within a range, and the new ranges' bounds: an order
// for Particles::permute or pick_particles.
DeviceView<int*> group_by_material(const DeviceView<int*>& material, const DeviceView<int*>& keep,
                                   std::vector<MaterialRange>& materials);

} // namespace ipg

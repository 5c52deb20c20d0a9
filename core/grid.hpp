#pragma once
// The uniform background grid: nodes (i, j, k) at (i h, j h, k h), 0 <= i <= n, stored
// sparsely. Nodes exist in blocks of kBlock^3 (block (bi, bj, bk) holds nodes 4 bi ..
// 4 bi + 3 along x, and so on) and only the blocks some particle's stencil reaches are
// active (fit_grid_to_particles), so memory and every node loop follow the occupied
// region, not n^3. Active nodes are numbered in lexicographic (i, j, k) order, as a
// dense grid would number them with the empty space left out: node loops, free-DOF
// numbering and matrix columns come out in the same order as on a dense grid, and the
// nodes of a z-line are consecutive.
#include "core/types.hpp"

namespace ipg {

// Where the nodes of one active block are: node (4 bi + a, 4 bj + b, 4 bk + c) has id
// base + a stride_i + b stride_j + c.
struct BlockLayout {
  int base, stride_i, stride_j;
};

struct Grid {
  static constexpr int kBlock = 4, kBlockNodes = kBlock * kBlock * kBlock;
  static constexpr int kInactive = -1, kMarked = -2; // block_slot values besides slots

  int n = 50;       // cells per axis
  double lim = 2.0; // domain edge
  double h = 0.04;  // spacing
  double inv_h = 25.0;
  int blocks_per_axis = 0;
  int active_blocks = 0;
  long long layout_version = 0;         // bumped whenever the set of active blocks changes
  DeviceView<int*> block_slot;          // block id -> slot (index among active blocks) or kInactive
  DeviceView<int*> slot_block;          // slot -> block id, ascending (capacity >= active_blocks)
  DeviceView<BlockLayout*> slot_layout; // per slot
  DeviceView<int* [3]> node_coords;     // node id -> (i, j, k)

  Grid() = default;
  // No block is active until the grid is fitted to particles (or activate_all).
  Grid(int cells, double domain);

  KOKKOS_INLINE_FUNCTION int node_count() const { return active_blocks * kBlockNodes; }
  int block_count() const { return blocks_per_axis * blocks_per_axis * blocks_per_axis; }
  KOKKOS_INLINE_FUNCTION int block_id(int bi, int bj, int bk) const {
    return (bi * blocks_per_axis + bj) * blocks_per_axis + bk;
  }
  // The id of node (i, j, k), which must lie in an active block.
  KOKKOS_INLINE_FUNCTION int node_index(int i, int j, int k) const {
    const BlockLayout b = slot_layout(block_slot(block_id(i / kBlock, j / kBlock, k / kBlock)));
    return b.base + (i % kBlock) * b.stride_i + (j % kBlock) * b.stride_j + k % kBlock;
  }
  // Nodes (i, j, k + c) of active blocks have consecutive ids (a z-line runs on into the
  // next block of its column), so a stencil of S^3 nodes from `base` is S^2 z-lines:
  // line[i][j] is the id of node base + (i, j, 0). Its x and y ranges touch at most two
  // blocks each, so four block lookups at most.
  template <int S> KOKKOS_FORCEINLINE_FUNCTION void stencil_lines(const int base[3], int line[S][S]) const {
    const int bi = base[0] / kBlock, bj = base[1] / kBlock, bk = base[2] / kBlock, lk = base[2] % kBlock;
    BlockLayout layout[2][2];
    for (int a = 0; a <= (base[0] + S - 1) / kBlock - bi; ++a)
      for (int b = 0; b <= (base[1] + S - 1) / kBlock - bj; ++b)
        layout[a][b] = slot_layout(block_slot(block_id(bi + a, bj + b, bk)));
    for (int i = 0; i < S; ++i)
      for (int j = 0; j < S; ++j) {
        const int x = base[0] + i, y = base[1] + j;
        const BlockLayout& l = layout[x / kBlock - bi][y / kBlock - bj];
        line[i][j] = l.base + (x % kBlock) * l.stride_i + (y % kBlock) * l.stride_j + lk;
      }
  }
  // node_index, or -1 when (i, j, k) is outside the grid or its block inactive.
  KOKKOS_INLINE_FUNCTION int find_node(int i, int j, int k) const {
    if (i < 0 || j < 0 || k < 0 || i > n || j > n || k > n) return -1;
    if (block_slot(block_id(i / kBlock, j / kBlock, k / kBlock)) < 0) return -1;
    return node_index(i, j, k);
  }
  KOKKOS_INLINE_FUNCTION void node_ijk(int id, int& i, int& j, int& k) const {
    i = node_coords(id, 0);
    j = node_coords(id, 1);
    k = node_coords(id, 2);
  }
  // Particles must stay where every stencil node exists: [h, lim - h]^3 fits both
  // the quadratic and the cubic B-spline.
  KOKKOS_INLINE_FUNCTION double safe_lo() const { return h; }
  KOKKOS_INLINE_FUNCTION double safe_hi() const { return lim - h; }

  // Re-activation in two halves around a kernel that sets block_slot(b) = kMarked for
  // every block wanted: begin_marking clears the current set (cost: active blocks),
  // end_marking numbers the marked blocks (one pass over the block table) and, when
  // the set changed, rebuilds the layout and bumps layout_version; returns whether it
  // changed.
  void begin_marking();
  bool end_marking();
  void activate_all(); // a dense grid: every block

private:
  DeviceView<int*> previous_blocks_; // the set before begin_marking, to detect changes
  int previous_count_ = 0;
  void rebuild_layout();
};

// Capacity for `needed` entries with headroom, so that a body growing block by block
// does not reallocate node fields at every step.
inline int grown_capacity(int needed) {
  return needed + needed / 4 + Grid::kBlockNodes;
}

// Grid fields, all of length >= the grid's node_count() (`nodes` of them in use).
struct GridFields {
  int nodes = 0;
  DeviceView<double*> mass;
  DeviceView<double* [3]> momentum;       // P2G momentum, then velocity after normalisation
  DeviceView<double* [3]> force;          // explicit: internal + external force
  DeviceView<double* [3]> acceleration;   // implicit: a^n
  DeviceView<double* [3]> external_force; // implicit: f^ext (gravity, impulses)
  DeviceView<double*> prescribed_mass;    // mass of prescribed-motion particles
  DeviceView<double* [3]> prescribed_momentum;

  // Sizes the fields for the grid's active nodes (reallocating only to grow, or to
  // shrink by more than half).
  void fit(const Grid& grid);
};

} // namespace ipg

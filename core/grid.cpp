#include "core/grid.hpp"
#include <climits>
#include <stdexcept>
#include <string>
#include <utility>

namespace ipg {
namespace {

template <class View> auto head(const View& view, int count) {
  return Kokkos::subview(view, std::make_pair(0, count));
}

} // namespace

Grid::Grid(int cells, double domain)
    : n(cells), lim(domain), h(domain / cells), inv_h(cells / domain), blocks_per_axis((cells + kBlock) / kBlock) {
  const long long blocks = static_cast<long long>(blocks_per_axis) * blocks_per_axis * blocks_per_axis;
  if (cells < 1 || blocks > INT_MAX)
    throw std::length_error("grid of " + std::to_string(cells) + " cells per axis: block table too large");
  block_slot = DeviceView<int*>("grid.block_slot", blocks);
  Kokkos::deep_copy(block_slot, kInactive);
}

void Grid::begin_marking() {
  if (static_cast<int>(previous_blocks_.extent(0)) < active_blocks)
    previous_blocks_ = DeviceView<int*>("grid.previous_blocks", slot_block.extent(0));
  Kokkos::deep_copy(head(previous_blocks_, active_blocks), head(slot_block, active_blocks));
  previous_count_ = active_blocks;
  auto table = block_slot, list = slot_block;
  Kokkos::parallel_for(
      "ipg::grid_unmark", Kokkos::RangePolicy<ExecSpace>(0, active_blocks),
      KOKKOS_LAMBDA(const int s) { table(list(s)) = kInactive; });
}

bool Grid::end_marking() {
  auto table = block_slot;
  auto list = slot_block;
  const int capacity = static_cast<int>(list.extent(0));
  int count = 0;
  // Ascending block ids get ascending slots.
  Kokkos::parallel_scan(
      "ipg::grid_number_blocks", Kokkos::RangePolicy<ExecSpace>(0, static_cast<int>(table.extent(0))),
      KOKKOS_LAMBDA(const int b, int& offset, const bool final) {
        if (table(b) != kMarked) return;
        if (final) {
          table(b) = offset;
          if (offset < capacity) list(offset) = b;
        }
        ++offset;
      },
      count);
  // Node ids are ints: refuse a block set whose nodes they cannot number (a dense grid
  // beyond n = 1290, or a body spread over that many blocks) before anything is sized.
  if (static_cast<long long>(count) * kBlockNodes > INT_MAX)
    throw std::length_error("grid: " + std::to_string(count) + " active blocks hold " +
                            std::to_string(static_cast<long long>(count) * kBlockNodes) +
                            " nodes, more than node indices (32-bit) can number");
  if (count > capacity) {
    slot_block = DeviceView<int*>("grid.slot_block", grown_capacity(count));
    list = slot_block;
    Kokkos::parallel_for(
        "ipg::grid_list_blocks", Kokkos::RangePolicy<ExecSpace>(0, static_cast<int>(table.extent(0))),
        KOKKOS_LAMBDA(const int b) {
          if (table(b) >= 0) list(table(b)) = b;
        });
  }
  int differences = count == previous_count_ ? 0 : 1;
  if (differences == 0) {
    auto previous = previous_blocks_;
    Kokkos::parallel_reduce(
        "ipg::grid_compare_blocks", Kokkos::RangePolicy<ExecSpace>(0, count),
        KOKKOS_LAMBDA(const int s, int& diff) { diff += list(s) != previous(s); }, differences);
  }
  active_blocks = count;
  if (differences == 0) return false;
  rebuild_layout();
  ++layout_version;
  return true;
}

void Grid::activate_all() {
  begin_marking();
  Kokkos::deep_copy(block_slot, kMarked);
  end_marking();
}

// Lexicographic node order over the active blocks: slab bi (blocks of one x index),
// then x-plane a within it, then column (bi, bj) within the slab, then y-line b,
// then the column's blocks along z, then c.
void Grid::rebuild_layout() {
  const int count = active_blocks, nb = blocks_per_axis;
  auto blocks = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), head(slot_block, count));
  if (static_cast<int>(slot_layout.extent(0)) < count)
    slot_layout = DeviceView<BlockLayout*>("grid.slot_layout", slot_block.extent(0));
  auto layout = Kokkos::create_mirror_view(slot_layout);
  for (int slab = 0; slab < count;) {
    int slab_end = slab;
    while (slab_end < count && blocks(slab_end) / (nb * nb) == blocks(slab) / (nb * nb))
      ++slab_end;
    for (int column = slab; column < slab_end;) {
      int column_end = column;
      while (column_end < slab_end && blocks(column_end) / nb == blocks(column) / nb)
        ++column_end;
      for (int s = column; s < column_end; ++s)
        layout(s) = BlockLayout{kBlockNodes * slab + kBlock * kBlock * (column - slab) + kBlock * (s - column),
                                kBlock * kBlock * (slab_end - slab), kBlock * (column_end - column)};
      column = column_end;
    }
    slab = slab_end;
  }
  Kokkos::deep_copy(slot_layout, layout);
  if (static_cast<int>(node_coords.extent(0)) < node_count())
    node_coords = DeviceView<int* [3]>("grid.node_coords", kBlockNodes * static_cast<int>(slot_block.extent(0)));
  auto coords = node_coords;
  auto list = slot_block;
  auto layouts = slot_layout;
  Kokkos::parallel_for(
      "ipg::grid_node_coords", Kokkos::RangePolicy<ExecSpace>(0, node_count()), KOKKOS_LAMBDA(const int t) {
        const int s = t / kBlockNodes, local = t % kBlockNodes;
        const int a = local / (kBlock * kBlock), b = (local / kBlock) % kBlock, c = local % kBlock;
        const int block = list(s);
        const BlockLayout l = layouts(s);
        const int id = l.base + a * l.stride_i + b * l.stride_j + c;
        coords(id, 0) = kBlock * (block / (nb * nb)) + a;
        coords(id, 1) = kBlock * ((block / nb) % nb) + b;
        coords(id, 2) = kBlock * (block % nb) + c;
      });
}

void GridFields::fit(const Grid& grid) {
  nodes = grid.node_count();
  const int have = static_cast<int>(mass.extent(0));
  if (have >= nodes && have <= 2 * nodes + Grid::kBlockNodes) return;
  const int n = grown_capacity(nodes);
  mass = decltype(mass)("grid.mass", n);
  momentum = decltype(momentum)("grid.momentum", n);
  force = decltype(force)("grid.force", n);
  acceleration = decltype(acceleration)("grid.acceleration", n);
  external_force = decltype(external_force)("grid.external_force", n);
  prescribed_mass = decltype(prescribed_mass)("grid.prescribed_mass", n);
  prescribed_momentum = decltype(prescribed_momentum)("grid.prescribed_momentum", n);
}

} // namespace ipg

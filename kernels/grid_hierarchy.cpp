#include "kernels/grid_hierarchy.hpp"
#include "kernels/implicit_kernels.hpp"
#include <algorithm>
#include <utility>

namespace ipg {

std::vector<NodeIndex3> free_node_indices(const Grid& grid, const ImplicitGrid& ig) {
  auto free_nodes = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), ig.free_nodes);
  std::vector<NodeIndex3> nodes(ig.free_node_count);
  for (int fi = 0; fi < ig.free_node_count; ++fi)
    grid.node_ijk(free_nodes(fi), nodes[fi][0], nodes[fi][1], nodes[fi][2]);
  return nodes;
}

namespace {

// One coarsening step: coarse nodes are those interpolating some fine node; a fine
// index i is coarse index i / 2 when even, the mean of (i -+ 1) / 2 when odd.
HierarchyLevel coarsen(const std::vector<NodeIndex3>& fine, double fine_spacing, const std::vector<char>& fixed) {
  HierarchyLevel coarse;
  coarse.spacing = 2 * fine_spacing;
  NodeIndex3 extent = {0, 0, 0};
  for (const NodeIndex3& n : fine)
    for (int d = 0; d < 3; ++d)
      extent[d] = std::max(extent[d], n[d] / 2 + 2);
  std::vector<int> number(static_cast<std::size_t>(extent[0]) * extent[1] * extent[2], -1);
  auto slot = [&](const NodeIndex3& c) { return (static_cast<std::size_t>(c[0]) * extent[1] + c[1]) * extent[2] + c[2]; };

  // Per fine node: up to 8 (coarse node, weight) pairs.
  std::vector<std::vector<std::pair<int, double>>> stencil(fine.size());
  for (std::size_t f = 0; f < fine.size(); ++f) {
    int lo[3], hi[3];
    for (int d = 0; d < 3; ++d) {
      lo[d] = fine[f][d] / 2;
      hi[d] = fine[f][d] % 2 ? lo[d] + 1 : lo[d];
    }
    for (int a = lo[0]; a <= hi[0]; ++a)
      for (int b = lo[1]; b <= hi[1]; ++b)
        for (int c = lo[2]; c <= hi[2]; ++c) {
          const NodeIndex3 node = {a, b, c};
          int& id = number[slot(node)];
          if (id < 0) {
            id = static_cast<int>(coarse.nodes.size());
            coarse.nodes.push_back(node);
          }
          double w = 1;
          w *= lo[0] == hi[0] ? 1.0 : 0.5;
          w *= lo[1] == hi[1] ? 1.0 : 0.5;
          w *= lo[2] == hi[2] ? 1.0 : 0.5;
          stencil[f].emplace_back(id, w);
        }
    std::sort(stencil[f].begin(), stencil[f].end());
  }
  Prolongator& p = coarse.prolongator;
  p.rows = 3 * static_cast<int>(fine.size());
  p.columns = 3 * static_cast<int>(coarse.nodes.size());
  p.row_offsets.assign(p.rows + 1, 0);
  for (std::size_t f = 0; f < fine.size(); ++f)
    for (int a = 0; a < 3; ++a) {
      const std::size_t row = 3 * f + a;
      const bool zero_row = !fixed.empty() && fixed[row];
      if (!zero_row)
        for (const auto& [c, w] : stencil[f]) {
          p.column_index.push_back(3 * c + a);
          p.values.push_back(w);
        }
      p.row_offsets[row + 1] = p.column_index.size();
    }
  return coarse;
}

} // namespace

std::vector<HierarchyLevel> build_grid_hierarchy(const std::vector<NodeIndex3>& fine_nodes, double h,
                                                 const std::vector<char>& fixed, int max_levels, int coarse_dofs) {
  std::vector<HierarchyLevel> levels(1);
  levels[0].nodes = fine_nodes;
  levels[0].spacing = h;
  while (static_cast<int>(levels.size()) < max_levels &&
         3 * static_cast<long long>(levels.back().nodes.size()) > coarse_dofs) {
    const HierarchyLevel& fine = levels.back();
    HierarchyLevel next = coarsen(fine.nodes, fine.spacing, levels.size() == 1 ? fixed : std::vector<char>());
    if (4 * next.nodes.size() > 3 * fine.nodes.size()) break; // no longer coarsening
    levels.push_back(std::move(next));
  }
  return levels;
}

void rigid_body_modes(const std::vector<NodeIndex3>& nodes, double spacing, double* modes) {
  const std::size_t n = nodes.size(), ld = 3 * n;
  double centre[3] = {0, 0, 0};
  for (const NodeIndex3& node : nodes)
    for (int d = 0; d < 3; ++d)
      centre[d] += node[d] * spacing / static_cast<double>(n);
  std::fill(modes, modes + 6 * ld, 0.0);
  for (std::size_t i = 0; i < n; ++i) {
    const double r[3] = {nodes[i][0] * spacing - centre[0], nodes[i][1] * spacing - centre[1],
                         nodes[i][2] * spacing - centre[2]};
    auto at = [&](int a, int mode) -> double& { return modes[mode * ld + 3 * i + a]; };
    for (int a = 0; a < 3; ++a)
      at(a, a) = 1.0;
    // omega x r for omega = e_x, e_y, e_z.
    at(1, 3) = -r[2];
    at(2, 3) = r[1];
    at(0, 4) = r[2];
    at(2, 4) = -r[0];
    at(0, 5) = -r[1];
    at(1, 5) = r[0];
  }
}

std::vector<double> prolongate(const Prolongator& p, const std::vector<double>& coarse) {
  std::vector<double> fine(p.rows, 0.0);
  for (int r = 0; r < p.rows; ++r)
    for (std::size_t k = p.row_offsets[r]; k < p.row_offsets[r + 1]; ++k)
      fine[r] += p.values[k] * coarse[p.column_index[k]];
  return fine;
}

} // namespace ipg

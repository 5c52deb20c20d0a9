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

HierarchyLevel fine_level(const std::vector<NodeIndex3>& nodes, double h) {
  HierarchyLevel level;
  level.nodes = nodes;
  level.spacing = h;
  level.unknowns = 3 * static_cast<int>(nodes.size());
  level.unknown.resize(level.unknowns);
  for (int i = 0; i < level.unknowns; ++i)
    level.unknown[i] = i;
  return level;
}

namespace {

// One coarsening step: coarse nodes are those interpolating some fine node; a fine
// index i is coarse index i / 2 when even, the mean of (i -+ 1) / 2 when odd.
// `active` (3 per fine node) says which fine unknowns take part (not Dirichlet).
HierarchyLevel coarsen(const HierarchyLevel& fine, const std::vector<char>& active) {
  HierarchyLevel coarse;
  coarse.spacing = 2 * fine.spacing;
  NodeIndex3 extent = {0, 0, 0};
  for (const NodeIndex3& n : fine.nodes)
    for (int d = 0; d < 3; ++d)
      extent[d] = std::max(extent[d], n[d] / 2 + 2);
  std::vector<int> number(static_cast<std::size_t>(extent[0]) * extent[1] * extent[2], -1);
  auto slot = [&](const NodeIndex3& c) {
    return (static_cast<std::size_t>(c[0]) * extent[1] + c[1]) * extent[2] + c[2];
  };
  // Per fine node: up to 8 (coarse node, weight) pairs.
  std::vector<std::vector<std::pair<int, double>>> stencil(fine.nodes.size());
  for (std::size_t f = 0; f < fine.nodes.size(); ++f) {
    int lo[3], hi[3];
    for (int d = 0; d < 3; ++d) {
      lo[d] = fine.nodes[f][d] / 2;
      hi[d] = fine.nodes[f][d] % 2 ? lo[d] + 1 : lo[d];
    }
    const double w = (lo[0] == hi[0] ? 1.0 : 0.5) * (lo[1] == hi[1] ? 1.0 : 0.5) * (lo[2] == hi[2] ? 1.0 : 0.5);
    for (int a = lo[0]; a <= hi[0]; ++a)
      for (int b = lo[1]; b <= hi[1]; ++b)
        for (int c = lo[2]; c <= hi[2]; ++c) {
          const NodeIndex3 node = {a, b, c};
          int& id = number[slot(node)];
          if (id < 0) {
            id = static_cast<int>(coarse.nodes.size());
            coarse.nodes.push_back(node);
          }
          stencil[f].emplace_back(id, w);
        }
    std::sort(stencil[f].begin(), stencil[f].end());
  }
  // Coarse unknowns: the components some active fine unknown interpolates from (a
  // coarse unknown no free DOF touches would be a zero row of P^T A P). On a ragged
  // fringe P can lose column rank, so P^T A P may be semi-definite: the coarsest
  // level is smoothed (Chebyshev), not factorised.
  coarse.unknown.assign(3 * coarse.nodes.size(), -1);
  for (std::size_t f = 0; f < fine.nodes.size(); ++f)
    for (int a = 0; a < 3; ++a)
      if (fine.unknown[3 * f + a] >= 0 && active[3 * f + a])
        for (const auto& entry : stencil[f])
          coarse.unknown[3 * entry.first + a] = 0;
  for (int& u : coarse.unknown)
    if (u == 0) u = coarse.unknowns++;

  Prolongator& p = coarse.prolongator;
  p.rows = fine.unknowns;
  p.columns = coarse.unknowns;
  p.row_offsets.assign(p.rows + 1, 0);
  std::vector<std::pair<int, double>> row;
  for (std::size_t f = 0; f < fine.nodes.size(); ++f)
    for (int a = 0; a < 3; ++a) {
      const int r = fine.unknown[3 * f + a];
      if (r < 0) continue;
      row.clear();
      if (active[3 * f + a])
        for (const auto& [c, w] : stencil[f])
          row.emplace_back(coarse.unknown[3 * c + a], w);
      std::sort(row.begin(), row.end());
      for (const auto& [column, w] : row) {
        p.column_index.push_back(column);
        p.values.push_back(w);
      }
      p.row_offsets[r + 1] = row.size();
    }
  for (int r = 0; r < p.rows; ++r)
    p.row_offsets[r + 1] += p.row_offsets[r];
  return coarse;
}

} // namespace

std::vector<HierarchyLevel> build_grid_hierarchy(const std::vector<NodeIndex3>& fine_nodes, double h,
                                                 const std::vector<char>& fixed, int max_levels, int coarse_dofs) {
  std::vector<HierarchyLevel> levels = {fine_level(fine_nodes, h)};
  while (static_cast<int>(levels.size()) < max_levels && levels.back().unknowns > coarse_dofs) {
    const HierarchyLevel& fine = levels.back();
    std::vector<char> active(3 * fine.nodes.size(), 1);
    if (levels.size() == 1 && !fixed.empty())
      for (std::size_t i = 0; i < active.size(); ++i)
        active[i] = !fixed[i];
    HierarchyLevel next = coarsen(fine, active);
    if (4 * static_cast<long long>(next.unknowns) > 3 * static_cast<long long>(fine.unknowns))
      break; // no longer coarsening
    levels.push_back(std::move(next));
  }
  return levels;
}

void rigid_body_modes(const HierarchyLevel& level, double* modes) {
  const std::size_t n = level.nodes.size(), ld = level.unknowns;
  double centre[3] = {0, 0, 0};
  for (const NodeIndex3& node : level.nodes)
    for (int d = 0; d < 3; ++d)
      centre[d] += node[d] * level.spacing / static_cast<double>(n);
  std::fill(modes, modes + 6 * ld, 0.0);
  for (std::size_t i = 0; i < n; ++i) {
    const double r[3] = {level.nodes[i][0] * level.spacing - centre[0],
                         level.nodes[i][1] * level.spacing - centre[1],
                         level.nodes[i][2] * level.spacing - centre[2]};
    auto set = [&](int a, int mode, double value) {
      const int u = level.unknown[3 * i + a];
      if (u >= 0) modes[mode * ld + u] = value;
    };
    for (int a = 0; a < 3; ++a)
      set(a, a, 1.0);
    // omega x r for omega = e_x, e_y, e_z.
    set(1, 3, -r[2]);
    set(2, 3, r[1]);
    set(0, 4, r[2]);
    set(2, 4, -r[0]);
    set(0, 5, -r[1]);
    set(1, 5, r[0]);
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

#pragma once
// The MPM grid's own multigrid hierarchy (HOT, Wang et al. 2020): level l + 1 has the
// nodes of spacing 2^(l+1) h that interpolate level l's nodes, and the prolongator is
// trilinear interpolation of node values (exact for linear fields), per component
// in the node-block layout (3 unknowns per node). Built on the host once per DOF
// layout; the solver layer turns the CSR arrays into Tpetra matrices.
#include "core/grid.hpp"
#include <array>
#include <cstddef>
#include <vector>

namespace ipg {

struct ImplicitGrid;

using NodeIndex3 = std::array<int, 3>;

// CSR from a level's unknowns (rows) to the next coarser level's (columns).
struct Prolongator {
  int rows = 0, columns = 0;
  std::vector<std::size_t> row_offsets;
  std::vector<int> column_index;
  std::vector<double> values;
};

struct HierarchyLevel {
  std::vector<NodeIndex3> nodes; // integer coordinates in units of this level's spacing
  double spacing = 0;
  // Unknown of (node, component): 3 node + component on level 0 (the node-block
  // layout, Dirichlet components included as decoupled rows); on coarser levels only
  // the components some active finer unknown interpolates from, numbered in order,
  // -1 for the others (a coarse unknown no free DOF touches would be a zero row of
  // P^T A P, which no smoother or direct solver survives).
  std::vector<int> unknown;
  int unknowns = 0;
  Prolongator prolongator; // from this level to the previous (finer) one; empty on level 0
};
// The free nodes of the implicit grid, in free-node order (host copy).
std::vector<NodeIndex3> free_node_indices(const Grid& grid, const ImplicitGrid& ig);

// Level 0 holds `fine_nodes`; coarser levels are added while a level has more than
// `coarse_dofs` unknowns, up to `max_levels` in all, and while coarsening still
// shrinks the level by at least a quarter. `fixed` (3 per fine node, may be empty)
// marks Dirichlet components: their prolongator rows are zero, so they stay
// decoupled on every level.
// Level 0 alone (its unknowns numbered 3 node + component), for the rigid-body modes.
HierarchyLevel fine_level(const std::vector<NodeIndex3>& nodes, double h);
std::vector<HierarchyLevel> build_grid_hierarchy(const std::vector<NodeIndex3>& fine_nodes, double h,
                                                 const std::vector<char>& fixed, int max_levels, int coarse_dofs);

// Six rigid-body modes (translations, rotations about the nodes' centroid) at node
// coordinates spacing * nodes[i], for the level's unknowns: column-major with leading
// dimension level.unknowns.
void rigid_body_modes(const HierarchyLevel& level, double* modes);

// y = P x (host vectors), for tests and diagnostics.
std::vector<double> prolongate(const Prolongator& p, const std::vector<double>& coarse);

} // namespace ipg

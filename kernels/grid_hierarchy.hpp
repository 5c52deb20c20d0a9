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

// Node-block CSR: row 3 f + a (fine node f, component a), column 3 c + a.
struct Prolongator {
  int rows = 0, columns = 0;
  std::vector<std::size_t> row_offsets;
  std::vector<int> column_index;
  std::vector<double> values;
};

struct HierarchyLevel {
  std::vector<NodeIndex3> nodes; // integer coordinates in units of this level's spacing
  double spacing = 0;
  Prolongator prolongator; // from this level to the previous (finer) one; empty on level 0
};

// The free nodes of the implicit grid, in free-node order (host copy).
std::vector<NodeIndex3> free_node_indices(const Grid& grid, const ImplicitGrid& ig);

// Level 0 holds `fine_nodes`; coarser levels are added while a level has more than
// `coarse_dofs` unknowns, up to `max_levels` in all, and while coarsening still
// shrinks the level by at least a quarter. `fixed` (3 per fine node, may be empty)
// marks Dirichlet components: their prolongator rows are zero, so they stay
// decoupled on every level.
std::vector<HierarchyLevel> build_grid_hierarchy(const std::vector<NodeIndex3>& fine_nodes, double h,
                                                 const std::vector<char>& fixed, int max_levels, int coarse_dofs);

// Six rigid-body modes (translations, rotations about the nodes' centroid) at node
// coordinates spacing * nodes[i], column-major with leading dimension 3 * nodes.size().
void rigid_body_modes(const std::vector<NodeIndex3>& nodes, double spacing, double* modes);

// y = P x for a node-block prolongator (host vectors), for tests and diagnostics.
std::vector<double> prolongate(const Prolongator& p, const std::vector<double>& coarse);

} // namespace ipg

#pragma once
// The uniform background grid: nodes (i, j, k) at (i h, j h, k h), 0 <= i <= n.
#include "core/types.hpp"

namespace ipg {

struct Grid {
  int n = 50;       // cells per axis
  double lim = 2.0; // domain edge
  double h = 0.04;  // spacing
  double inv_h = 25.0;

  Grid() = default;
  Grid(int cells, double domain) : n(cells), lim(domain), h(domain / cells), inv_h(cells / domain) {}
  KOKKOS_INLINE_FUNCTION int node_count() const { return (n + 1) * (n + 1) * (n + 1); }
  KOKKOS_INLINE_FUNCTION int node_index(int i, int j, int k) const { return (i * (n + 1) + j) * (n + 1) + k; }
  KOKKOS_INLINE_FUNCTION void node_ijk(int id, int& i, int& j, int& k) const {
    k = id % (n + 1);
    j = (id / (n + 1)) % (n + 1);
    i = id / ((n + 1) * (n + 1));
  }
  // Particles must stay where every stencil node exists: [h, lim - h]^3 fits both
  // the quadratic and the cubic B-spline.
  KOKKOS_INLINE_FUNCTION double safe_lo() const { return h; }
  KOKKOS_INLINE_FUNCTION double safe_hi() const { return lim - h; }
};

// Grid fields, all of length node_count().
struct GridFields {
  DeviceView<double*> mass;
  DeviceView<double* [3]> momentum;       // P2G momentum, then velocity after normalisation
  DeviceView<double* [3]> force;          // explicit: internal + external force
  DeviceView<double* [3]> acceleration;   // implicit: a^n
  DeviceView<double* [3]> external_force; // implicit: f^ext (gravity, impulses)
  DeviceView<double*> prescribed_mass;    // mass of prescribed-motion particles
  DeviceView<double* [3]> prescribed_momentum;

  void allocate(const Grid& grid);
};

} // namespace ipg

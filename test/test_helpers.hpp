#pragma once
// Small builders shared by the tests.
#include "core/grid.hpp"
#include "core/particles.hpp"
#include "core/scene.hpp"
#include <random>
#include <vector>

namespace ipg::test_support {

// n particles uniformly in [lo, hi]^3 with random mass, velocity, C (host-filled).
inline Particles random_particles(int n, double lo, double hi, unsigned seed, double c_scale = 1.0) {
  Particles p;
  p.allocate(n);
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> pos(lo, hi), val(-1.0, 1.0), m(0.5, 2.0);
  auto x = Kokkos::create_mirror_view(p.x);
  auto v = Kokkos::create_mirror_view(p.v);
  auto c = Kokkos::create_mirror_view(p.C);
  auto f = Kokkos::create_mirror_view(p.F);
  auto mass = Kokkos::create_mirror_view(p.mass);
  auto vol = Kokkos::create_mirror_view(p.volume0);
  for (int i = 0; i < n; ++i) {
    for (int d = 0; d < 3; ++d) {
      x(i, d) = pos(rng);
      v(i, d) = val(rng);
      for (int e = 0; e < 3; ++e) {
        c(i, d, e) = c_scale * val(rng);
        f(i, d, e) = d == e ? 1.0 : 0.0;
      }
    }
    mass(i) = m(rng);
    vol(i) = 1e-3;
  }
  Kokkos::deep_copy(p.x, x);
  Kokkos::deep_copy(p.v, v);
  Kokkos::deep_copy(p.C, c);
  Kokkos::deep_copy(p.F, f);
  Kokkos::deep_copy(p.mass, mass);
  Kokkos::deep_copy(p.volume0, vol);
  return p;
}

// A copy of the particles' kinematic state (x, v, C, F, a) and masses, for comparing
// two kernels on the same input.
inline Particles copy_particles(const Particles& p) {
  Particles q;
  q.allocate(p.count);
  Kokkos::deep_copy(q.x, p.x);
  Kokkos::deep_copy(q.v, p.v);
  Kokkos::deep_copy(q.C, p.C);
  Kokkos::deep_copy(q.F, p.F);
  Kokkos::deep_copy(q.a, p.a);
  Kokkos::deep_copy(q.mass, p.mass);
  Kokkos::deep_copy(q.volume0, p.volume0);
  return q;
}

// A host copy of the particle positions, x[3 p + d] (never an alias of the device data).
// Positions in input order (row i: the particle of id i), however a run stores them
// (it sorts them again as they move); on one rank.
inline std::vector<double> host_positions(const Particles& p) {
  return host_rows_by_id(p.x, p);
}

// The mean displacement along `axis` between two host_positions copies.
inline double mean_shift(const std::vector<double>& before, const std::vector<double>& after, int axis) {
  double shift = 0;
  const std::size_t count = before.size() / 3;
  for (std::size_t p = 0; p < count; ++p)
    shift += (after[3 * p + axis] - before[3 * p + axis]) / static_cast<double>(count);
  return shift;
}

inline std::vector<MaterialRange> one_range(int n) {
  MaterialRange r;
  r.model = ElasticModel::FixedCorotated;
  r.begin = 0;
  r.end = n;
  return {r};
}

// A jelly cube scene (no boundary conditions unless added).
inline SceneDescription cube_scene(double E = 1e4, double dt = 1e-3) {
  SceneDescription scene;
  scene.name = "test_cube";
  scene.n_grid = 20;
  scene.grid_lim = 2.0;
  scene.substep_dt = dt;
  scene.frame_dt = 0.05;
  scene.frame_num = 2;
  MaterialParams m;
  m.E = E;
  m.nu = 0.3;
  m.density = 1000;
  scene.materials = {m};
  ShapeSource cube;
  cube.center = {1.0, 1.0, 1.2};
  cube.half_size = {0.2, 0.2, 0.2};
  cube.particles_per_cell = 2;
  scene.shapes = {cube};
  return scene;
}

} // namespace ipg::test_support

#pragma once
// Particles (one per Gaussian) as a structure of Kokkos Views.
#include "core/plasticity_parameters.hpp"
#include "core/types.hpp"
#include <algorithm>
#include <string>
#include <vector>

namespace ipg {

enum class ElasticModel;

struct Particles {
  int count = 0;
  int colour_coefficients = 3;    // SH coefficients per particle (3 = RGB DC term only)
  DeviceView<double*[3]> x, v, a; // position, velocity, acceleration (Newmark)
  DeviceView<double* [3][3]> C;   // APIC affine velocity matrix
  DeviceView<double* [3][3]> F;   // elastic deformation gradient
  // Plastic state (kernels/plasticity.hpp); allocated only when a material has a return map.
  DeviceView<double*> plastic;
  // The Kirchhoff stress of the committed F_E (xx, yy, zz, yz, xz, xy), written by the
  // return map from its own SVD so that the next P2G does not decompose F_E again.
  DeviceView<double* [6]> plastic_stress;
  bool has_plastic_state = false; // plastic and plastic_stress are allocated (maybe 0 rows)
  DeviceView<double*> volume0, mass;
  DeviceView<double*> mu, lambda; // Lame parameters (regions may override per particle)
  DeviceView<int*> material;
  DeviceView<double* [3][3]> cov0; // Gaussian rest covariance
  DeviceView<float*> opacity;
  DeviceView<float**> colour;             // count x colour_coefficients
  DeviceView<double* [3]> external_force; // per-step particle forces (impulses)
  // Prescribed motion (enforce_particle_translation): flag and velocity, per step.
  DeviceView<int*> prescribed;
  DeviceView<double* [3]> prescribed_velocity;
  // The particle's index in the input (the scene's filling or the model): particles are
  // stored in grid-block order for the kernels, outputs are written in input order.
  DeviceView<int*> id;

  void allocate(int n, int n_colour = 3);
  void allocate_plastic_state(); // zeroed (the stress of F = I)
  // Reorders every per-particle array (id too): particle q becomes the old particle
  // order(q); order may pick a subset (count becomes order's length).
  void permute(const DeviceView<int*>& order);
  // The same for a permutation of all particles, in the arrays themselves (their views
  // stay, so whoever shares them sees the new order) through `scratch`, kept by the
  // caller: no fresh memory to fault in, which costs more than the copying here.
  void permute_in_place(const DeviceView<int*>& order, DeviceView<double*>& scratch);
};

// Calls visit(name, a.f, b.f, ...) for every per-particle array f of the given particle
// sets, so that code moving whole particles (permutation, migration, gathering) cannot
// miss one. The plastic arrays (is_plastic_array) exist only where has_plastic_state.
template <class Visit, class... Sets> void for_each_particle_array(const Visit& visit, Sets&... sets) {
  visit("x", sets.x...);
  visit("v", sets.v...);
  visit("a", sets.a...);
  visit("C", sets.C...);
  visit("F", sets.F...);
  visit("plastic", sets.plastic...);
  visit("plastic_stress", sets.plastic_stress...);
  visit("volume0", sets.volume0...);
  visit("mass", sets.mass...);
  visit("mu", sets.mu...);
  visit("lambda", sets.lambda...);
  visit("material", sets.material...);
  visit("cov0", sets.cov0...);
  visit("opacity", sets.opacity...);
  visit("colour", sets.colour...);
  visit("external_force", sets.external_force...);
  visit("prescribed", sets.prescribed...);
  visit("prescribed_velocity", sets.prescribed_velocity...);
  visit("id", sets.id...);
}

// A host copy of a per-particle array, flat: row q holding stored particle q, or with
// `by_id` stored particle q's row at id(q) (`id`: a host copy of the particles' ids).
template <class View, class Ids>
std::vector<typename View::non_const_value_type> host_rows(const View& view, const Ids& id, bool by_id) {
  const auto stored = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), view);
  std::vector<typename View::non_const_value_type> out(stored.size());
  const std::size_t row = stored.extent(0) > 0 ? stored.size() / stored.extent(0) : 0;
  for (std::size_t q = 0; q < stored.extent(0); ++q)
    std::copy_n(stored.data() + q * row, row, out.data() + (by_id ? static_cast<std::size_t>(id(q)) : q) * row);
  return out;
}

// The same in input order (row i: the particle of id i), whatever order the particles
// are stored in; for the particles of one rank.
template <class View>
std::vector<typename View::non_const_value_type> host_rows_by_id(const View& view, const Particles& particles) {
  return host_rows(view, Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), particles.id), true);
}

inline bool is_plastic_array(const std::string& name) {
  return name == "plastic" || name == "plastic_stress";
}

// Particles [begin, end) share one material (particles are built material by
// material), so kernels are dispatched once per material, outside the particle loop.
struct MaterialRange {
  int material = 0;
  ElasticModel model;
  Plasticity plasticity = Plasticity::None;
  PlasticParameters plastic;
  int begin = 0, end = 0;
  double max_wave_speed = 0; // sqrt((lambda + 2 mu) / rho), for the CFL estimate
};

} // namespace ipg

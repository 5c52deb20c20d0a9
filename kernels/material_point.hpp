#pragma once
// One material's constitutive law as the particle kernels call it: a small object
// captured by value, made per material range outside the particle loop, so that a
// kernel is instantiated per law and an elastic scene runs no plasticity code.
//  - kirchhoff(p, F): tau of a committed (elastic) F, for the explicit P2G (a plastic
//    point's was stored by the return map that committed F: no second SVD);
//  - trial_first_piola(p, F), trial_tangent(p, F, clamp, A): the stress of a trial F
//    after the return map (with the committed plastic state) and its derivative, for
//    the implicit residual and Jacobian;
//  - energy(p, F): the elastic energy (a potential only when `plastic` is false);
//    trial_first_piola_and_energy(p, F, e): both, sharing what they can.
#include "core/particles.hpp"
#include "core/scene.hpp"
#include "kernels/constitutive.hpp"
#include "kernels/plasticity.hpp"
#include "kernels/view_access.hpp"
#include <type_traits>

namespace ipg {

template <class Model> struct ElasticPoint {
  static constexpr bool plastic = false;
  DeviceView<double*> mu, lambda;
  explicit ElasticPoint(const Particles& particles) : mu(particles.mu), lambda(particles.lambda) {}
  KOKKOS_INLINE_FUNCTION Mat3 kirchhoff(int p, const Mat3& f) const {
    return Model::kirchhoff(f, mu(p), lambda(p));
  }
  KOKKOS_INLINE_FUNCTION double energy(int p, const Mat3& f) const { return Model::energy(f, mu(p), lambda(p)); }
  KOKKOS_INLINE_FUNCTION Mat3 trial_first_piola(int p, const Mat3& f) const {
    return Model::first_piola(f, mu(p), lambda(p));
  }
  KOKKOS_INLINE_FUNCTION Mat3 trial_first_piola_and_energy(int p, const Mat3& f, double& e) const {
    return Model::first_piola_and_energy(f, mu(p), lambda(p), e);
  }
  KOKKOS_INLINE_FUNCTION void trial_tangent(int p, const Mat3& f, bool clamp, double a[9][9]) const {
    if (clamp)
      projected_stress_tangent<Model>(f, mu(p), lambda(p), a);
    else
      stress_tangent<Model>(f, mu(p), lambda(p), a);
  }
};

// 2 sym(A) - 2/3 tr(A) I: the deviatoric strain rate of a velocity gradient A, doubled.
KOKKOS_INLINE_FUNCTION Mat3 twice_deviatoric_symmetric(const Mat3& a) {
  return a + transpose(a) - (2.0 / 3.0 * trace(a)) * identity_mat3();
}

template <class Law> struct PlasticPoint {
  static constexpr bool plastic = true;
  // A fluid's Newtonian viscosity eta: Kirchhoff tau_v = eta J 2 dev sym(grad v), from
  // the APIC matrix C in the explicit P2G, from the step's grad du / dt in the
  // implicit residual (F_E = J^(1/3) I, so P_v = eta J_n^(1/3) / dt 2 dev sym(F - F_n)).
  static constexpr bool viscous = std::is_same_v<Law, WeaklyCompressibleFluid>;
  DeviceView<double*> mu, lambda, state;
  DeviceView<double*[3][3]> committed_f, c_apic;
  DeviceView<double* [6]> stress;
  PlasticParameters parameters;
  double dt;
  PlasticPoint(const Particles& particles, const MaterialRange& range, double step)
      : mu(particles.mu), lambda(particles.lambda), state(particles.plastic), committed_f(particles.F),
        c_apic(particles.C), stress(particles.plastic_stress), parameters(range.plastic), dt(step) {}
  KOKKOS_INLINE_FUNCTION PlasticPointState at(int p) const {
    return PlasticPointState{mu(p), lambda(p), state(p)};
  }
  KOKKOS_INLINE_FUNCTION bool has_viscosity() const { return viscous && parameters.fluid_viscosity > 0; }
  // eta J_n^(1/3) / dt: the implicit viscous stress per unit of F - F_n.
  KOKKOS_INLINE_FUNCTION double viscous_scale(int p) const {
    return parameters.fluid_viscosity * kmath::cbrt(kmath::fabs(determinant(mat3_at(committed_f, p)))) / dt;
  }
  KOKKOS_INLINE_FUNCTION Mat3 kirchhoff(int p, const Mat3& f) const {
    Mat3 tau = symmetric_at(stress, p);
    if (has_viscosity())
      tau = tau + (parameters.fluid_viscosity * determinant(f)) * twice_deviatoric_symmetric(mat3_at(c_apic, p));
    return tau;
  }
  KOKKOS_INLINE_FUNCTION double energy(int p, const Mat3& f) const {
    Mat3 u, v;
    Vec3 s;
    svd3(f, u, s, v);
    return Law::energy(s, parameters, at(p));
  }
  KOKKOS_INLINE_FUNCTION Mat3 trial_first_piola_and_energy(int p, const Mat3& f, double& e) const {
    e = energy(p, f);
    return trial_first_piola(p, f);
  }
  KOKKOS_INLINE_FUNCTION Mat3 trial_first_piola(int p, const Mat3& f) const {
    const Mat3 stress = plastic_first_piola<Law>(f, parameters, at(p), dt);
    if (!has_viscosity()) return stress;
    return stress + viscous_scale(p) * twice_deviatoric_symmetric(f - mat3_at(committed_f, p));
  }
  KOKKOS_INLINE_FUNCTION void trial_tangent(int p, const Mat3& f, bool clamp, double a[9][9]) const {
    plastic_tangent<Law>(f, parameters, at(p), dt, clamp, a);
    if (!has_viscosity()) return;
    // d(2 dev sym dF) / dF: delta_ik delta_jl + delta_il delta_jk - 2/3 delta_ij delta_kl (PSD).
    const double c = viscous_scale(p);
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j)
        for (int k = 0; k < 3; ++k)
          for (int l = 0; l < 3; ++l)
            a[3 * i + j][3 * k + l] +=
                c * ((i == k && j == l) + (i == l && j == k) - (i == j && k == l ? 2.0 / 3.0 : 0.0));
  }
  // Commits the return map of F: returns F_E and stores the new plastic state and F_E's stress.
  KOKKOS_INLINE_FUNCTION Mat3 commit(int p, const Mat3& f) const {
    double next = 0;
    Mat3 tau;
    const Mat3 elastic = plastic_return<Law>(f, parameters, at(p), dt, next, tau);
    state(p) = next;
    store_symmetric(stress, p, tau);
    return elastic;
  }
  // Stores the stress of the committed F_E (when F was set without a return map).
  KOKKOS_INLINE_FUNCTION void refresh_stress(int p, const Mat3& f_e) const {
    store_symmetric(stress, p, elastic_state_kirchhoff<Law>(f_e, parameters, at(p)));
  }
};

// Calls body(point) with the material point of `range` (dt: the step, for rate laws).
template <class Body>
void with_material_point(const Particles& particles, const MaterialRange& range, double dt, Body&& body) {
  switch (range.plasticity) {
  case Plasticity::None:
    if (range.model == ElasticModel::NeoHookean)
      body(ElasticPoint<NeoHookean>(particles));
    else
      body(ElasticPoint<FixedCorotated>(particles));
    return;
  case Plasticity::VonMises:
    body(PlasticPoint<VonMisesHencky>(particles, range, dt));
    return;
  case Plasticity::DruckerPrager:
    body(PlasticPoint<DruckerPragerHencky>(particles, range, dt));
    return;
  case Plasticity::Snow:
    body(PlasticPoint<SnowStomakhin>(particles, range, dt));
    return;
  case Plasticity::Fluid:
    body(PlasticPoint<WeaklyCompressibleFluid>(particles, range, dt));
    return;
  }
}

} // namespace ipg

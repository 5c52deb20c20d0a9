#pragma once
// One material's constitutive law as the particle kernels call it: a small object
// captured by value, made per material range outside the particle loop, so that a
// kernel is instantiated per law and an elastic scene runs no plasticity code.
//  - kirchhoff(p, F): tau of a committed (elastic) F, for the explicit P2G;
//  - trial_first_piola(p, F), trial_tangent(p, F, clamp, A): the stress of a trial F
//    after the return map (with the committed plastic state) and its derivative, for
//    the implicit residual and Jacobian;
//  - energy(p, F): the elastic energy (a potential only when `plastic` is false).
#include "core/particles.hpp"
#include "core/scene.hpp"
#include "kernels/constitutive.hpp"
#include "kernels/plasticity.hpp"

namespace ipg {

template <class Model> struct ElasticPoint {
  static constexpr bool plastic = false;
  DeviceView<double*> mu, lambda;
  explicit ElasticPoint(const Particles& particles) : mu(particles.mu), lambda(particles.lambda) {}
  KOKKOS_INLINE_FUNCTION Mat3 kirchhoff(int p, const Mat3& f) const {
    return Model::first_piola(f, mu(p), lambda(p)) * transpose(f);
  }
  KOKKOS_INLINE_FUNCTION double energy(int p, const Mat3& f) const { return Model::energy(f, mu(p), lambda(p)); }
  KOKKOS_INLINE_FUNCTION Mat3 trial_first_piola(int p, const Mat3& f) const {
    return Model::first_piola(f, mu(p), lambda(p));
  }
  KOKKOS_INLINE_FUNCTION void trial_tangent(int p, const Mat3& f, bool clamp, double a[9][9]) const {
    if (clamp)
      projected_stress_tangent<Model>(f, mu(p), lambda(p), a);
    else
      stress_tangent<Model>(f, mu(p), lambda(p), a);
  }
};

template <class Law> struct PlasticPoint {
  static constexpr bool plastic = true;
  DeviceView<double*> mu, lambda, state;
  PlasticParameters parameters;
  double dt;
  PlasticPoint(const Particles& particles, const MaterialRange& range, double step)
      : mu(particles.mu), lambda(particles.lambda), state(particles.plastic), parameters(range.plastic), dt(step) {
  }
  KOKKOS_INLINE_FUNCTION PlasticPointState at(int p) const {
    return PlasticPointState{mu(p), lambda(p), state(p)};
  }
  KOKKOS_INLINE_FUNCTION Mat3 kirchhoff(int p, const Mat3& f) const {
    Mat3 u, v;
    Vec3 s;
    svd3(f, u, s, v);
    return u * diagonal_mat3(Law::kirchhoff(s, parameters, at(p))) * transpose(u);
  }
  KOKKOS_INLINE_FUNCTION double energy(int p, const Mat3& f) const {
    Mat3 u, v;
    Vec3 s;
    svd3(f, u, s, v);
    return Law::energy(s, parameters, at(p));
  }
  KOKKOS_INLINE_FUNCTION Mat3 trial_first_piola(int p, const Mat3& f) const {
    return plastic_first_piola<Law>(f, parameters, at(p), dt);
  }
  KOKKOS_INLINE_FUNCTION void trial_tangent(int p, const Mat3& f, bool clamp, double a[9][9]) const {
    plastic_tangent<Law>(f, parameters, at(p), dt, clamp, a);
  }
  // Commits the return map of F: returns F_E and stores the new plastic state.
  KOKKOS_INLINE_FUNCTION Mat3 commit(int p, const Mat3& f) const {
    double next = 0;
    const Mat3 elastic = plastic_return<Law>(f, parameters, at(p), dt, next);
    state(p) = next;
    return elastic;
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

#pragma once
// What a material's return map needs, in plain data that kernels capture by value.
// Filled from a scene's MaterialParams (core/particle_builder.cpp).

namespace ipg {

// The plastic law of a material (METHOD.md section 4); None: elastic (jelly).
enum class Plasticity { None, VonMises, DruckerPrager, Snow, Fluid };

struct PlasticParameters {
  // von Mises (metal, foam, plasticine): uniaxial yield stress, hardening xi (active
  // when hardening != 0: the yield stress grows by 2 mu xi per unit of deviatoric
  // log strain returned, PhysGaussian's rule), softening (it drops by `softening`
  // per unit), viscosity [Pa s] (Perzyna-type rate dependence, foam), damage
  // (plasticine: a particle whose yield stress reached zero carries no stress).
  double yield_stress = 0, hardening_xi = 0, softening = 0, viscosity = 0;
  bool damage = false;
  // Drucker-Prager (sand): alpha = sqrt(2/3) 2 sin(phi) / (3 - sin(phi)) from the
  // friction angle phi; cohesion [Pa]: the mean tensile stress the cone's apex
  // carries; volume correction (Tampubolon et al. 2017): volume lost to the apex
  // projection is given back before the next compression builds pressure.
  double friction_alpha = 0, cohesion = 0;
  bool volume_correction = true;
  // Snow (Stomakhin et al. 2013): singular values of F_E clamped to
  // [1 - critical_compression, 1 + critical_stretch]; moduli scaled by
  // exp(xi (1 - J_P)).
  double critical_compression = 2.5e-2, critical_stretch = 7.5e-3, snow_hardening = 10;
  // Fluid: Newtonian viscosity [Pa s] on top of the pressure.
  double fluid_viscosity = 0;
};

} // namespace ipg

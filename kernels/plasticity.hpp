#pragma once
// Elastoplastic materials (METHOD.md section 4) in the principal frame. A trial
// deformation F = U diag(s) V^T (U, V rotations, s from svd3) is returned to the
// elastic F_E = U diag(s_E) V^T by a law's return map s -> s_E; the stress is the
// elastic state's principal Kirchhoff stress tau(s_E). The implicit residual needs
// the stress as a function of the trial F: P(F) = tau F^{-T} = U diag(tau / s) V^T,
// again isotropic in F, so its derivative has the closed eigen-form of
// eigensystem_tangent (constitutive.hpp) with the 3x3 principal block dp/ds taken
// through the return map: the consistent tangent.
//
// Per-particle plastic state, one scalar starting at 0:
//   von Mises: the deviatoric log strain returned so far (it moves the yield stress);
//   Drucker-Prager: the volume correction, log J lost to tension;
//   snow: log J_P; fluid: unused.
#include "core/math3.hpp"
#include "core/plasticity_parameters.hpp"
#include "kernels/constitutive.hpp"

namespace ipg {

// Below this stretch the log strain is capped (an inverted or crushed particle),
// as PhysGaussian's StVK-Hencky stress does.
constexpr double kMinPlasticStretch = 1e-2;

KOKKOS_INLINE_FUNCTION Vec3 hencky_strain(const Vec3& s) {
  Vec3 e;
  for (int i = 0; i < 3; ++i)
    e[i] = kmath::log(s[i] > kMinPlasticStretch ? s[i] : kMinPlasticStretch);
  return e;
}

KOKKOS_INLINE_FUNCTION Vec3 exp3(const Vec3& e) {
  return vec3(kmath::exp(e[0]), kmath::exp(e[1]), kmath::exp(e[2]));
}

// StVK with Hencky strain: tau = 2 mu eps + lambda tr(eps) 1, Psi = mu |eps|^2 + lambda/2 tr(eps)^2.
KOKKOS_INLINE_FUNCTION Vec3 hencky_kirchhoff(const Vec3& s, double mu, double lambda) {
  const Vec3 e = hencky_strain(s);
  const double tr = e[0] + e[1] + e[2];
  return vec3(2 * mu * e[0] + lambda * tr, 2 * mu * e[1] + lambda * tr, 2 * mu * e[2] + lambda * tr);
}
KOKKOS_INLINE_FUNCTION double hencky_energy(const Vec3& s, double mu, double lambda) {
  const Vec3 e = hencky_strain(s);
  const double tr = e[0] + e[1] + e[2];
  return mu * dot(e, e) + 0.5 * lambda * tr * tr;
}

// Which branch of its return map a law took (elastic, flow, apex, ...), for
// derivatives that must not straddle a kink; `regime` may be null.
KOKKOS_INLINE_FUNCTION void set_regime(int* regime, int value) {
  if (regime) *regime = value;
}

// What a law sees of a particle: its Lame parameters and committed plastic state.
// `committed`: the state at the step's start when `state` is a trial's returned one
// (kSameState: the same as `state`); plasticine's damage is decided on it, so that a trial
// residual stays continuous (the step that drives the yield stress to zero commits
// the damage for the next).
constexpr double kSameState = -1e300;
struct PlasticPointState {
  double mu, lambda, state;
  double committed = kSameState;
  KOKKOS_INLINE_FUNCTION double committed_state() const { return committed != kSameState ? committed : state; }
};

// von Mises (J2) flow on Hencky strain: metal (with hardening), foam (viscous),
// plasticine (softening, damage). Yield when sqrt(3/2) |dev tau| > sigma_y, the
// uniaxial yield stress; PhysGaussian's metal compares |dev tau| itself (a uniaxial
// yield at 1.22 yield_stress) and its foam uses this form.
struct VonMisesHencky {
  KOKKOS_INLINE_FUNCTION static double slope(const PlasticParameters& q, double mu) {
    return 2.0 * mu * q.hardening_xi - q.softening;
  }
  KOKKOS_INLINE_FUNCTION static double yield_stress(const PlasticParameters& q, double mu, double state) {
    const double y = q.yield_stress + slope(q, mu) * state;
    return y > 0 ? y : 0.0;
  }
  KOKKOS_INLINE_FUNCTION static bool damaged(const PlasticParameters& q, double mu, double state) {
    return q.damage && q.yield_stress > 0 && yield_stress(q, mu, state) <= 0;
  }
  KOKKOS_INLINE_FUNCTION static Vec3 return_map(const Vec3& s, const PlasticParameters& q,
                                                const PlasticPointState& m, double dt, double& state_out,
                                                int* regime = nullptr) {
    state_out = m.state;
    set_regime(regime, 0);
    if (damaged(q, m.mu, m.state)) return s;
    const Vec3 e = hencky_strain(s);
    const double mean = (e[0] + e[1] + e[2]) / 3.0;
    const Vec3 dev = vec3(e[0] - mean, e[1] - mean, e[2] - mean);
    const double norm = kmath::sqrt(dot(dev, dev));
    // |dev tau| = 2 mu |dev eps| against sqrt(2/3) sigma_y.
    const double overstress = 2.0 * m.mu * norm - kmath::sqrt(2.0 / 3.0) * yield_stress(q, m.mu, m.state);
    if (overstress <= 0) return s;
    // Backward Euler: the returned state meets the (hardened) yield surface, or with
    // viscosity eta exceeds it by eta times the plastic strain rate.
    const double denominator = 2.0 * m.mu + kmath::sqrt(2.0 / 3.0) * slope(q, m.mu) + q.viscosity / dt;
    double gamma = denominator > 0 ? overstress / denominator : norm;
    set_regime(regime, gamma < norm ? 1 : 2);
    gamma = gamma < norm ? gamma : norm;
    state_out = m.state + gamma;
    const double keep = 1.0 - gamma / norm;
    return exp3(vec3(mean + keep * dev[0], mean + keep * dev[1], mean + keep * dev[2]));
  }
  KOKKOS_INLINE_FUNCTION static Vec3 kirchhoff(const Vec3& s_e, const PlasticParameters& q,
                                               const PlasticPointState& m) {
    if (damaged(q, m.mu, m.committed_state())) return zero_vec3();
    return hencky_kirchhoff(s_e, m.mu, m.lambda);
  }
  KOKKOS_INLINE_FUNCTION static double energy(const Vec3& s_e, const PlasticParameters& q,
                                              const PlasticPointState& m) {
    return damaged(q, m.mu, m.committed_state()) ? 0.0 : hencky_energy(s_e, m.mu, m.lambda);
  }
};

// Drucker-Prager on Hencky strain (Klar et al. 2016): sand. Tension beyond the
// cohesion goes to the cone's apex; outside the cone the deviatoric strain shrinks
// at constant volume (non-associative flow).
struct DruckerPragerHencky {
  KOKKOS_INLINE_FUNCTION static Vec3 return_map(const Vec3& s, const PlasticParameters& q,
                                                const PlasticPointState& m, double, double& state_out,
                                                int* regime = nullptr) {
    Vec3 e = hencky_strain(s);
    const double trial_trace = e[0] + e[1] + e[2];
    if (q.volume_correction)
      for (int i = 0; i < 3; ++i)
        e[i] += m.state / 3.0;
    const double bulk3 = 3.0 * m.lambda + 2.0 * m.mu; // tr tau = bulk3 tr eps
    const double apex_trace = 3.0 * q.cohesion / bulk3;
    const double trace = e[0] + e[1] + e[2];
    const double mean = trace / 3.0;
    const Vec3 dev = vec3(e[0] - mean, e[1] - mean, e[2] - mean);
    const double norm = kmath::sqrt(dot(dev, dev));
    Vec3 returned = e;
    set_regime(regime, 0);
    if (trace > apex_trace) {
      set_regime(regime, 2);
      returned = vec3(apex_trace / 3.0, apex_trace / 3.0, apex_trace / 3.0);
    } else {
      const double gamma = norm + bulk3 / (2.0 * m.mu) * q.friction_alpha * (trace - apex_trace);
      if (gamma > 0) {
        set_regime(regime, 1);
        const double keep = 1.0 - gamma / norm; // norm >= gamma > 0 here
        returned = vec3(mean + keep * dev[0], mean + keep * dev[1], mean + keep * dev[2]);
      }
    }
    // log J_lost += log det F_trial - log det F_E (Tampubolon et al. 2017).
    state_out = q.volume_correction ? m.state + trial_trace - (returned[0] + returned[1] + returned[2]) : 0.0;
    return exp3(returned);
  }
  KOKKOS_INLINE_FUNCTION static Vec3 kirchhoff(const Vec3& s_e, const PlasticParameters&,
                                               const PlasticPointState& m) {
    return hencky_kirchhoff(s_e, m.mu, m.lambda);
  }
  KOKKOS_INLINE_FUNCTION static double energy(const Vec3& s_e, const PlasticParameters&,
                                              const PlasticPointState& m) {
    return hencky_energy(s_e, m.mu, m.lambda);
  }
};

// Snow (Stomakhin et al. 2013): fixed-corotated elasticity on F_E, whose singular
// values are clamped to [1 - theta_c, 1 + theta_s]; the rest goes to F_P, and the
// moduli harden (or soften) by exp(xi (1 - J_P)).
struct SnowStomakhin {
  KOKKOS_INLINE_FUNCTION static double hardening(const PlasticParameters& q, double log_jp) {
    double exponent = q.snow_hardening * (1.0 - kmath::exp(log_jp));
    exponent = exponent < 10.0 ? exponent : 10.0; // a crushed particle stays finite
    return kmath::exp(exponent);
  }
  KOKKOS_INLINE_FUNCTION static Vec3 return_map(const Vec3& s, const PlasticParameters& q,
                                                const PlasticPointState& m, double, double& state_out,
                                                int* regime = nullptr) {
    const double lo = 1.0 - q.critical_compression, hi = 1.0 + q.critical_stretch;
    Vec3 r;
    double log_ratio = 0;
    int clamped = 0;
    for (int i = 0; i < 3; ++i) {
      r[i] = s[i] < lo ? lo : (s[i] > hi ? hi : s[i]);
      clamped = 3 * clamped + (s[i] < lo ? 1 : (s[i] > hi ? 2 : 0));
      const double trial = s[i] > kMinPlasticStretch ? s[i] : kMinPlasticStretch;
      log_ratio += kmath::log(trial) - kmath::log(r[i]);
    }
    set_regime(regime, clamped);
    state_out = m.state + log_ratio; // J_P picks up what F_E gave away
    return r;
  }
  KOKKOS_INLINE_FUNCTION static Vec3 kirchhoff(const Vec3& s_e, const PlasticParameters& q,
                                               const PlasticPointState& m) {
    const double h = hardening(q, m.state), mu = h * m.mu, lambda = h * m.lambda;
    const double j = s_e[0] * s_e[1] * s_e[2];
    Vec3 tau;
    for (int i = 0; i < 3; ++i)
      tau[i] = 2.0 * mu * (s_e[i] - 1.0) * s_e[i] + lambda * (j - 1.0) * j;
    return tau;
  }
  KOKKOS_INLINE_FUNCTION static double energy(const Vec3& s_e, const PlasticParameters& q,
                                              const PlasticPointState& m) {
    const double h = hardening(q, m.state);
    const double j = s_e[0] * s_e[1] * s_e[2];
    double e = 0;
    for (int i = 0; i < 3; ++i)
      e += (s_e[i] - 1.0) * (s_e[i] - 1.0);
    return h * (m.mu * e + 0.5 * m.lambda * (j - 1.0) * (j - 1.0));
  }
};

// Weakly compressible fluid: F_E keeps only its volume (J^(1/3) I), the pressure is
// J-based with the bulk modulus K = lambda + 2 mu / 3: tau = K (J - 1) J 1.
struct WeaklyCompressibleFluid {
  KOKKOS_INLINE_FUNCTION static Vec3 return_map(const Vec3& s, const PlasticParameters&,
                                                const PlasticPointState& m, double, double& state_out,
                                                int* regime = nullptr) {
    state_out = m.state;
    set_regime(regime, 0);
    double j = s[0] * s[1] * s[2];
    j = j > 1e-6 ? j : 1e-6; // an inverted particle is a crushed one
    const double c = kmath::cbrt(j);
    return vec3(c, c, c);
  }
  KOKKOS_INLINE_FUNCTION static Vec3 kirchhoff(const Vec3& s_e, const PlasticParameters&,
                                               const PlasticPointState& m) {
    const double bulk = m.lambda + 2.0 * m.mu / 3.0, j = s_e[0] * s_e[1] * s_e[2];
    const double tau = bulk * (j - 1.0) * j;
    return vec3(tau, tau, tau);
  }
  KOKKOS_INLINE_FUNCTION static double energy(const Vec3& s_e, const PlasticParameters&,
                                              const PlasticPointState& m) {
    const double bulk = m.lambda + 2.0 * m.mu / 3.0, j = s_e[0] * s_e[1] * s_e[2];
    return 0.5 * bulk * (j - 1.0) * (j - 1.0);
  }
};

// The principal stress of the trial deformation, p_i = tau_i(s_E) / s_i (s_i capped
// below as the strain is).
template <class Law>
KOKKOS_INLINE_FUNCTION Vec3 trial_principal_stress(const Vec3& s, const PlasticParameters& q,
                                                   const PlasticPointState& m, double dt, int* regime = nullptr) {
  PlasticPointState returned = m;
  returned.committed = m.committed_state();
  const Vec3 s_e = Law::return_map(s, q, m, dt, returned.state, regime);
  const Vec3 tau = Law::kirchhoff(s_e, q, returned);
  Vec3 p;
  for (int i = 0; i < 3; ++i)
    p[i] = tau[i] / (s[i] > kMinPlasticStretch ? s[i] : kMinPlasticStretch);
  return p;
}

template <class Law>
KOKKOS_INLINE_FUNCTION Mat3 plastic_first_piola(const Mat3& f, const PlasticParameters& q,
                                                const PlasticPointState& m, double dt) {
  Mat3 u, v;
  Vec3 s;
  svd3(f, u, s, v);
  return u * diagonal_mat3(trial_principal_stress<Law>(s, q, m, dt)) * transpose(v);
}

// F_E = U diag(s_E) V^T and the new state: what a step commits; with it the Kirchhoff
// stress of F_E, U diag(tau(s_E)) U^T, from the same decomposition.
template <class Law>
KOKKOS_INLINE_FUNCTION Mat3 plastic_return(const Mat3& f, const PlasticParameters& q, const PlasticPointState& m,
                                           double dt, double& state_out, Mat3& elastic_kirchhoff) {
  Mat3 u, v;
  Vec3 s;
  svd3(f, u, s, v);
  const Vec3 s_e = Law::return_map(s, q, m, dt, state_out);
  const PlasticPointState returned{m.mu, m.lambda, state_out};
  elastic_kirchhoff = u * diagonal_mat3(Law::kirchhoff(s_e, q, returned)) * transpose(u);
  return u * diagonal_mat3(s_e) * transpose(v);
}

// The Kirchhoff stress of a committed F_E with its committed state (no return map).
template <class Law>
KOKKOS_INLINE_FUNCTION Mat3 elastic_state_kirchhoff(const Mat3& f_e, const PlasticParameters& q,
                                                    const PlasticPointState& m) {
  Mat3 u, v;
  Vec3 s;
  svd3(f_e, u, s, v);
  return u * diagonal_mat3(Law::kirchhoff(s, q, m)) * transpose(u);
}

// dP/dF of plastic_first_piola (the consistent tangent), optionally projected onto
// the positive semi-definite cone (the principal block symmetrised first: the
// Drucker-Prager flow is non-associative). The principal block dp/ds is a difference
// in the three singular values (a cheap scalar function); the twist and
// shear eigenvalues are the closed forms (p_k + p_l)/(s_k + s_l) and
// (p_k - p_l)/(s_k - s_l), the latter's limit dp_k/ds_k - dp_k/ds_l for equal values.
template <class Law>
KOKKOS_INLINE_FUNCTION void plastic_tangent(const Mat3& f, const PlasticParameters& q, const PlasticPointState& m,
                                            double dt, bool clamp, double tangent[9][9]) {
  Mat3 u, v;
  Vec3 s;
  svd3(f, u, s, v);
  int regime = 0;
  const Vec3 p = trial_principal_stress<Law>(s, q, m, dt, &regime);
  // Central differences, or one-sided ones on the side that stays on the centre's
  // branch when the centre sits within h of a kink (a free surface of sand is at
  // the apex's edge): the derivative of the branch Newton is on.
  Mat3 dpds;
  for (int j = 0; j < 3; ++j) {
    const double h = 1e-7 * (kmath::fabs(s[j]) > 1.0 ? kmath::fabs(s[j]) : 1.0);
    Vec3 plus = s, minus = s;
    plus[j] += h;
    minus[j] -= h;
    int regime_plus = 0, regime_minus = 0;
    const Vec3 pp = trial_principal_stress<Law>(plus, q, m, dt, &regime_plus);
    const Vec3 pm = trial_principal_stress<Law>(minus, q, m, dt, &regime_minus);
    const bool use_plus = regime_plus == regime, use_minus = regime_minus == regime;
    for (int i = 0; i < 3; ++i)
      dpds.m[i][j] = use_plus == use_minus ? (pp[i] - pm[i]) / (2.0 * h)
                     : use_plus            ? (pp[i] - p[i]) / h
                                           : (p[i] - pm[i]) / h;
  }
  for (int a = 0; a < 9; ++a)
    for (int b = 0; b < 9; ++b)
      tangent[a][b] = 0;
  auto add_outer = [&](double weight, const Mat3& ea, const Mat3& eb) {
    if (weight == 0) return;
    const Mat3 qa = u * ea * transpose(v), qb = u * eb * transpose(v);
    for (int a = 0; a < 9; ++a) {
      const double wa = weight * qa.m[a / 3][a % 3];
      for (int b = 0; b < 9; ++b)
        tangent[a][b] += wa * qb.m[b / 3][b % 3];
    }
  };
  auto unit = [](int i, int j) {
    Mat3 e = zero_mat3();
    e.m[i][j] = 1.0;
    return e;
  };
  if (clamp) {
    const Mat3 sym = 0.5 * (dpds + transpose(dpds));
    Vec3 eigenvalues;
    Mat3 modes;
    symmetric_eigen(sym, eigenvalues, modes);
    for (int k = 0; k < 3; ++k) {
      const Mat3 e = diagonal_mat3(vec3(modes.m[0][k], modes.m[1][k], modes.m[2][k]));
      add_outer(eigenvalues[k] > 0 ? eigenvalues[k] : 0.0, e, e);
    }
  } else {
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j)
        add_outer(dpds.m[i][j], unit(i, i), unit(j, j));
  }
  const double r = 1.0 / kmath::sqrt(2.0);
  for (int i = 0; i < 3; ++i) {
    const int k = (i + 1) % 3, l = (i + 2) % 3;
    const double difference = s[k] - s[l];
    const double shear = kmath::fabs(difference) > 1e-6 * (kmath::fabs(s[k]) + kmath::fabs(s[l]) + 1e-300)
                             ? (p[k] - p[l]) / difference
                             : dpds.m[k][k] - dpds.m[k][l];
    double twist = (p[k] + p[l]) / away_from_zero(s[k] + s[l]);
    double shear_value = shear;
    if (clamp) {
      twist = twist > 0 ? twist : 0.0;
      shear_value = shear_value > 0 ? shear_value : 0.0;
    }
    Mat3 t = zero_mat3(), h = zero_mat3();
    t.m[k][l] = r;
    t.m[l][k] = -r;
    h.m[k][l] = h.m[l][k] = r;
    add_outer(twist, t, t);
    add_outer(shear_value, h, h);
  }
}

} // namespace ipg

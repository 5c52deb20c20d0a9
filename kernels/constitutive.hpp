#pragma once
// Hyperelastic models: energy density Psi(F), first Piola-Kirchhoff stress
// P = dPsi/dF and its differential dP = (dP/dF) : dF (the implicit solver's tangent).
#include "core/math3.hpp"
#include <type_traits>

namespace ipg {

// cof(F) = J F^{-T}, written with cross products of F's columns so that it stays
// defined (and smooth) for singular and inverted F.
KOKKOS_INLINE_FUNCTION Mat3 cofactor(const Mat3& f) {
  const Vec3 c0 = vec3(f(0, 0), f(1, 0), f(2, 0));
  const Vec3 c1 = vec3(f(0, 1), f(1, 1), f(2, 1));
  const Vec3 c2 = vec3(f(0, 2), f(1, 2), f(2, 2));
  const Vec3 k0 = cross(c1, c2), k1 = cross(c2, c0), k2 = cross(c0, c1);
  Mat3 r;
  for (int i = 0; i < 3; ++i) {
    r(i, 0) = k0[i];
    r(i, 1) = k1[i];
    r(i, 2) = k2[i];
  }
  return r;
}
// d cof(F) in direction dF (cof is quadratic in F).
KOKKOS_FORCEINLINE_FUNCTION Mat3 cofactor_differential(const Mat3& f, const Mat3& df) {
  Vec3 c[3], d[3];
  for (int j = 0; j < 3; ++j) {
    c[j] = vec3(f(0, j), f(1, j), f(2, j));
    d[j] = vec3(df(0, j), df(1, j), df(2, j));
  }
  const Vec3 k0 = cross(d[1], c[2]) + cross(c[1], d[2]);
  const Vec3 k1 = cross(d[2], c[0]) + cross(c[2], d[0]);
  const Vec3 k2 = cross(d[0], c[1]) + cross(c[0], d[1]);
  Mat3 r;
  for (int i = 0; i < 3; ++i) {
    r(i, 0) = k0[i];
    r(i, 1) = k1[i];
    r(i, 2) = k2[i];
  }
  return r;
}

// The rotation R of the polar decomposition F = R S, by Higham's scaled Newton
// iteration X <- (g X + X^-T / g) / 2, g = (|X^-1| / |X|)^(1/2): quadratic, a few
// 3x3 inverses where the Jacobi SVD needs several sweeps of rotations. Returns false
// (r untouched) when det F is not clearly positive: an inverted F needs the
// inversion-aware SVD's proper rotation U V^T, not the orthogonal polar factor.
// Once a step is below 1e-2 the optimal scale is 1 to second order, and the iteration
// goes on unscaled (Higham's switch): no norms, no roots.
KOKKOS_INLINE_FUNCTION bool newton_polar_rotation(const Mat3& f, Mat3& r) {
  Mat3 x = f;
  const double scale = ddot(f, f), singular = 1e-12 * scale * kmath::sqrt(scale);
  bool scaled = true;
  for (int iteration = 0; iteration < 20; ++iteration) {
    const Mat3 cof = cofactor(x); // det(X) X^-T
    const double det = x.m[0][0] * cof.m[0][0] + x.m[0][1] * cof.m[0][1] + x.m[0][2] * cof.m[0][2];
    if (!(det > singular)) return false;
    const double inv_det = 1.0 / det;
    const double g = scaled ? kmath::sqrt(kmath::sqrt(ddot(cof, cof) * inv_det * inv_det / ddot(x, x))) : 1.0;
    const Mat3 next = (0.5 * g) * x + (0.5 * inv_det / g) * cof;
    const Mat3 step = next - x;
    x = next;
    // The error after a step is about the step squared.
    const double step_squared = ddot(step, step);
    if (step_squared < 1e-20) {
      r = x;
      return true;
    }
    scaled = step_squared >= 1e-4;
  }
  return false;
}

// A sum of two signed singular values as a divisor: inverted F can make it vanish.
KOKKOS_INLINE_FUNCTION double away_from_zero(double sum) {
  return kmath::fabs(sum) < 1e-12 ? (sum < 0 ? -1e-12 : 1e-12) : sum;
}

// Fixed corotated (Stomakhin et al. 2012), PhysGaussian's jelly:
// Psi = mu |F - R|^2 + lambda/2 (J - 1)^2,  P = 2 mu (F - R) + lambda (J - 1) cof(F).
struct FixedCorotated {
  KOKKOS_INLINE_FUNCTION static double energy(const Mat3& f, double mu, double lambda) {
    Mat3 u, v;
    Vec3 s;
    svd3(f, u, s, v);
    const double j = determinant(f);
    double e = 0;
    for (int i = 0; i < 3; ++i)
      e += (s[i] - 1.0) * (s[i] - 1.0);
    return mu * e + 0.5 * lambda * (j - 1.0) * (j - 1.0);
  }
  // R: the polar factor, or the SVD's proper rotation U V^T for an inverted or
  // near-singular F.
  KOKKOS_INLINE_FUNCTION static Mat3 rotation(const Mat3& f) {
    Mat3 r;
    if (!newton_polar_rotation(f, r)) {
      Mat3 u, v;
      Vec3 s;
      svd3(f, u, s, v);
      r = u * transpose(v);
    }
    return r;
  }
  KOKKOS_INLINE_FUNCTION static Mat3 first_piola(const Mat3& f, double mu, double lambda) {
    const double j = determinant(f);
    return 2.0 * mu * (f - rotation(f)) + (lambda * (j - 1.0)) * cofactor(f);
  }
  // P and Psi from one rotation: |F - R|^2 = |S - I|^2 = sum (s_i - 1)^2 (with the
  // signed singular values for an inverted F), so the energy needs no SVD of its own.
  KOKKOS_INLINE_FUNCTION static Mat3 first_piola_and_energy(const Mat3& f, double mu, double lambda,
                                                            double& energy) {
    const double j = determinant(f);
    const Mat3 f_minus_r = f - rotation(f);
    energy = mu * ddot(f_minus_r, f_minus_r) + 0.5 * lambda * (j - 1.0) * (j - 1.0);
    return 2.0 * mu * f_minus_r + (lambda * (j - 1.0)) * cofactor(f);
  }
  // tau = P F^T = 2 mu (F - R) F^T + lambda (J - 1) J I (cof(F) F^T = J I).
  KOKKOS_INLINE_FUNCTION static Mat3 kirchhoff(const Mat3& f, double mu, double lambda) {
    const double j = determinant(f);
    Mat3 tau = (2.0 * mu) * ((f - rotation(f)) * transpose(f));
    for (int d = 0; d < 3; ++d)
      tau.m[d][d] += lambda * (j - 1.0) * j;
    return tau;
  }
  // What the differential needs of F, computed once for many directions: R and
  // (tr S I - S)^-1 for the polar F = R S.
  struct Linearisation {
    Mat3 f, r, rotation_solve, cof;
    double j;
  };
  KOKKOS_INLINE_FUNCTION static Linearisation linearise(const Mat3& f) {
    Linearisation l;
    l.f = f;
    l.cof = cofactor(f);
    l.j = determinant(f);
    if (newton_polar_rotation(f, l.r)) {
      const Mat3 s = transpose(l.r) * f;
      const Mat3 sym = 0.5 * (s + transpose(s));
      // Eigenvalues s_j + s_k > 0: S is positive definite when the polar iteration converged.
      l.rotation_solve = inverse(trace(sym) * identity_mat3() - sym);
      return l;
    }
    // Inverted or near-singular F: the inversion-aware SVD, S = V Sigma V^T with a
    // signed sigma, and the eigenvalues s_j + s_k kept away from zero.
    Mat3 u, v;
    Vec3 sigma;
    svd3(f, u, sigma, v);
    l.r = u * transpose(v);
    Vec3 inverse_sums;
    for (int i = 0; i < 3; ++i)
      inverse_sums[i] = 1.0 / away_from_zero(sigma[(i + 1) % 3] + sigma[(i + 2) % 3]);
    l.rotation_solve = v * diagonal_mat3(inverse_sums) * transpose(v);
    return l;
  }
  // dP = 2 mu (dF - dR) + lambda (cof:dF) cof + lambda (J - 1) dcof, with
  // dR = R W, W skew solving W S + S W = R^T dF - dF^T R, i.e. its axial vector
  // w = (tr S I - S)^-1 axial(R^T dF - dF^T R).
  KOKKOS_FORCEINLINE_FUNCTION static Mat3 differential(const Linearisation& l, const Mat3& df, double mu,
                                                       double lambda) {
    const Mat3 rt_df = transpose(l.r) * df;
    const Vec3 w = l.rotation_solve * axial(rt_df - transpose(rt_df));
    const Mat3 dr = l.r * skew(w);
    return 2.0 * mu * (df - dr) + (lambda * ddot(l.cof, df)) * l.cof +
           (lambda * (l.j - 1.0)) * cofactor_differential(l.f, df);
  }
  KOKKOS_INLINE_FUNCTION static Mat3 first_piola_differential(const Mat3& f, const Mat3& df, double mu,
                                                              double lambda) {
    return differential(linearise(f), df, mu, lambda);
  }
  // The tangent from its eigensystem (Teran et al. 2005; Smith et al. 2019), each
  // eigenvalue clamped at zero when `clamp`: the closed form of the positive-definite
  // projection. In the frame of F = U Sigma V^T the nine eigenmatrices are U E V^T
  // with E: three diagonal modes (eigenvectors of the 3x3 Hessian in sigma) and, per
  // pair (i, j), the twist (E_ij - E_ji)/sqrt 2 with eigenvalue
  // (psi_i + psi_j)/(s_i + s_j) and the shear (E_ij + E_ji)/sqrt 2 with
  // (psi_i - psi_j)/(s_i - s_j) = 2 mu - lambda (J - 1) s_k, psi_i = dPsi/ds_i.
  KOKKOS_INLINE_FUNCTION static void eigensystem_tangent(const Mat3& f, double mu, double lambda, bool clamp,
                                                         double tangent[9][9]) {
    Mat3 u, v;
    Vec3 s;
    svd3(f, u, s, v);
    const double j = s[0] * s[1] * s[2];
    const Vec3 others = vec3(s[1] * s[2], s[0] * s[2], s[0] * s[1]); // dJ/ds_i
    Vec3 psi;
    Mat3 hessian; // d2 Psi / ds_i ds_j
    for (int i = 0; i < 3; ++i) {
      psi[i] = 2.0 * mu * (s[i] - 1.0) + lambda * (j - 1.0) * others[i];
      for (int k = 0; k < 3; ++k)
        hessian.m[i][k] = lambda * others[i] * others[k] + (i == k ? 2.0 * mu : lambda * (j - 1.0) * s[3 - i - k]);
    }
    Vec3 scaling_eigenvalues;
    Mat3 scaling_modes;
    symmetric_eigen(hessian, scaling_eigenvalues, scaling_modes);
    for (int a = 0; a < 9; ++a)
      for (int b = 0; b < 9; ++b)
        tangent[a][b] = 0;
    // tangent += eigenvalue q q^T, q = vec(U E V^T) with E given by its entries.
    auto add_mode = [&](double eigenvalue, const Mat3& e) {
      if (clamp && eigenvalue < 0) eigenvalue = 0;
      if (eigenvalue == 0) return;
      const Mat3 q = u * e * transpose(v);
      for (int a = 0; a < 9; ++a) {
        const double qa = eigenvalue * q.m[a / 3][a % 3];
        for (int b = 0; b < 9; ++b)
          tangent[a][b] += qa * q.m[b / 3][b % 3];
      }
    };
    for (int m = 0; m < 3; ++m)
      add_mode(scaling_eigenvalues[m],
               diagonal_mat3(vec3(scaling_modes.m[0][m], scaling_modes.m[1][m], scaling_modes.m[2][m])));
    const double r = 1.0 / kmath::sqrt(2.0);
    for (int i = 0; i < 3; ++i) {
      const int k = (i + 1) % 3, l = (i + 2) % 3; // the pair (k, l), i the third index
      const double sum = away_from_zero(s[k] + s[l]);
      Mat3 twist = zero_mat3(), shear = zero_mat3();
      twist.m[k][l] = r;
      twist.m[l][k] = -r;
      shear.m[k][l] = shear.m[l][k] = r;
      add_mode((psi[k] + psi[l]) / sum, twist);
      add_mode(2.0 * mu - lambda * (j - 1.0) * s[i], shear);
    }
  }
};

// Compressible neo-Hookean (the paper's table): defined for J > 0 only.
// Psi = mu/2 (tr F^T F - 3) - mu log J + lambda/2 (log J)^2,
// P = mu (F - F^{-T}) + lambda log J F^{-T}.
struct NeoHookean {
  KOKKOS_INLINE_FUNCTION static double energy(const Mat3& f, double mu, double lambda) {
    const double j = determinant(f);
    if (!(j > 0)) return HUGE_VAL;
    const double log_j = kmath::log(j);
    return 0.5 * mu * (ddot(f, f) - 3.0) - mu * log_j + 0.5 * lambda * log_j * log_j;
  }
  KOKKOS_INLINE_FUNCTION static Mat3 first_piola(const Mat3& f, double mu, double lambda) {
    const double j = determinant(f);
    const Mat3 f_inv_t = transpose(inverse(f));
    return mu * (f - f_inv_t) + (lambda * kmath::log(j)) * f_inv_t;
  }
  KOKKOS_INLINE_FUNCTION static Mat3 first_piola_and_energy(const Mat3& f, double mu, double lambda,
                                                            double& energy) {
    energy = NeoHookean::energy(f, mu, lambda);
    return first_piola(f, mu, lambda);
  }
  // tau = P F^T = mu (F F^T - I) + lambda log J I.
  KOKKOS_INLINE_FUNCTION static Mat3 kirchhoff(const Mat3& f, double mu, double lambda) {
    Mat3 tau = mu * (f * transpose(f));
    const double diagonal = lambda * kmath::log(determinant(f)) - mu;
    for (int d = 0; d < 3; ++d)
      tau.m[d][d] += diagonal;
    return tau;
  }
  struct Linearisation {
    Mat3 f_inv_t;
    double log_j;
  };
  KOKKOS_INLINE_FUNCTION static Linearisation linearise(const Mat3& f) {
    return Linearisation{transpose(inverse(f)), kmath::log(determinant(f))};
  }
  // dP = mu dF + (mu - lambda log J) F^{-T} dF^T F^{-T} + lambda (F^{-T}:dF) F^{-T}
  KOKKOS_INLINE_FUNCTION static Mat3 differential(const Linearisation& l, const Mat3& df, double mu,
                                                  double lambda) {
    return mu * df + (mu - lambda * l.log_j) * (l.f_inv_t * transpose(df) * l.f_inv_t) +
           (lambda * ddot(l.f_inv_t, df)) * l.f_inv_t;
  }
  KOKKOS_INLINE_FUNCTION static Mat3 first_piola_differential(const Mat3& f, const Mat3& df, double mu,
                                                              double lambda) {
    return differential(linearise(f), df, mu, lambda);
  }
};

// The 9x9 tangent A[3i+j][3k+l] = dP_ij / dF_kl, built column by column from the
// differential; for a hyperelastic model it is symmetric.
template <class Model>
KOKKOS_INLINE_FUNCTION void stress_tangent(const Mat3& f, double mu, double lambda, double tangent[9][9]) {
  const typename Model::Linearisation lin = Model::linearise(f);
  // Unrolled, with the differential inlined, each column's unit dF is a constant and
  // the products with its zeros fold away (block Jacobi at 64 particles per cell:
  // the Jacobian set-up 1.10 -> 0.77 s).
#pragma GCC unroll 9
  for (int kl = 0; kl < 9; ++kl) {
    Mat3 df = zero_mat3();
    df.m[kl / 3][kl % 3] = 1.0;
    const Mat3 dp = Model::differential(lin, df, mu, lambda);
    for (int ij = 0; ij < 9; ++ij)
      tangent[ij][kl] = dp.m[ij / 3][ij % 3];
  }
  // Symmetrise: removes round-off asymmetry so GMRES and the PD projection see a
  // symmetric operator.
  for (int a = 0; a < 9; ++a)
    for (int b = a + 1; b < 9; ++b) {
      const double s = 0.5 * (tangent[a][b] + tangent[b][a]);
      tangent[a][b] = tangent[b][a] = s;
    }
}

KOKKOS_INLINE_FUNCTION void project_positive_definite(double a[9][9]);

// The tangent projected onto the positive semi-definite cone: from the model's
// closed-form eigensystem where it has one, else by Jacobi rotations of the 9x9.
template <class Model>
KOKKOS_INLINE_FUNCTION void projected_stress_tangent(const Mat3& f, double mu, double lambda,
                                                     double tangent[9][9]) {
  if constexpr (std::is_same_v<Model, FixedCorotated>) {
    Model::eigensystem_tangent(f, mu, lambda, true, tangent);
  } else {
    stress_tangent<Model>(f, mu, lambda, tangent);
    project_positive_definite(tangent);
  }
}

// Clamp negative eigenvalues of a symmetric 9x9 matrix to zero (Teran et al. 2005's
// definiteness fix, done generically by Jacobi rotations).
KOKKOS_INLINE_FUNCTION void project_positive_definite(double a[9][9]) {
  double v[9][9];
  for (int i = 0; i < 9; ++i)
    for (int j = 0; j < 9; ++j)
      v[i][j] = i == j ? 1.0 : 0.0;
  for (int sweep = 0; sweep < 30; ++sweep) {
    double off = 0, diag = 0;
    for (int i = 0; i < 9; ++i) {
      diag += a[i][i] * a[i][i];
      for (int j = i + 1; j < 9; ++j)
        off += a[i][j] * a[i][j];
    }
    if (off <= 1e-28 * diag || off == 0.0) break;
    for (int p = 0; p < 8; ++p)
      for (int q = p + 1; q < 9; ++q) {
        const double apq = a[p][q];
        if (kmath::fabs(apq) < 1e-300) continue;
        const double theta = (a[q][q] - a[p][p]) / (2.0 * apq);
        const double t = (theta >= 0 ? 1.0 : -1.0) / (kmath::fabs(theta) + kmath::sqrt(theta * theta + 1.0));
        const double c = 1.0 / kmath::sqrt(t * t + 1.0), s = t * c;
        for (int k = 0; k < 9; ++k) {
          const double akp = a[k][p], akq = a[k][q];
          a[k][p] = c * akp - s * akq;
          a[k][q] = s * akp + c * akq;
        }
        for (int k = 0; k < 9; ++k) {
          const double apk = a[p][k], aqk = a[q][k];
          a[p][k] = c * apk - s * aqk;
          a[q][k] = s * apk + c * aqk;
        }
        for (int k = 0; k < 9; ++k) {
          const double vkp = v[k][p], vkq = v[k][q];
          v[k][p] = c * vkp - s * vkq;
          v[k][q] = s * vkp + c * vkq;
        }
      }
  }
  double lam[9];
  for (int i = 0; i < 9; ++i)
    lam[i] = a[i][i] > 0 ? a[i][i] : 0.0;
  for (int i = 0; i < 9; ++i)
    for (int j = 0; j < 9; ++j) {
      double s = 0;
      for (int k = 0; k < 9; ++k)
        s += v[i][k] * lam[k] * v[j][k];
      a[i][j] = s;
    }
}

} // namespace ipg

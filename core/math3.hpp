#pragma once
// Small fixed-size linear algebra (3-vectors, 3x3 matrices) usable inside Kokkos
// kernels: plain structs, all functions KOKKOS_INLINE_FUNCTION.
#include <Kokkos_Core.hpp>
#include <cmath>

namespace ipg {

// Kokkos 3.4 keeps its portable math functions here.
namespace kmath = Kokkos::Experimental;

struct Vec3 {
  double c[3];
  KOKKOS_INLINE_FUNCTION double& operator[](int i) { return c[i]; }
  KOKKOS_INLINE_FUNCTION const double& operator[](int i) const { return c[i]; }
};

struct Mat3 {
  double m[3][3];
  KOKKOS_INLINE_FUNCTION double& operator()(int i, int j) { return m[i][j]; }
  KOKKOS_INLINE_FUNCTION const double& operator()(int i, int j) const { return m[i][j]; }
};

KOKKOS_INLINE_FUNCTION Vec3 vec3(double a, double b, double c) {
  return Vec3{{a, b, c}};
}
KOKKOS_INLINE_FUNCTION Vec3 zero_vec3() {
  return Vec3{{0, 0, 0}};
}

KOKKOS_INLINE_FUNCTION Mat3 zero_mat3() {
  Mat3 r{};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      r.m[i][j] = 0.0;
  return r;
}
KOKKOS_INLINE_FUNCTION Mat3 identity_mat3() {
  Mat3 r = zero_mat3();
  r.m[0][0] = r.m[1][1] = r.m[2][2] = 1.0;
  return r;
}

KOKKOS_INLINE_FUNCTION Vec3 operator+(const Vec3& a, const Vec3& b) {
  return Vec3{{a[0] + b[0], a[1] + b[1], a[2] + b[2]}};
}
KOKKOS_INLINE_FUNCTION Vec3 operator-(const Vec3& a, const Vec3& b) {
  return Vec3{{a[0] - b[0], a[1] - b[1], a[2] - b[2]}};
}
KOKKOS_INLINE_FUNCTION Vec3 operator*(double s, const Vec3& a) {
  return Vec3{{s * a[0], s * a[1], s * a[2]}};
}
KOKKOS_INLINE_FUNCTION double dot(const Vec3& a, const Vec3& b) {
  return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}
KOKKOS_INLINE_FUNCTION Vec3 cross(const Vec3& a, const Vec3& b) {
  return Vec3{{a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]}};
}

KOKKOS_INLINE_FUNCTION Mat3 operator+(const Mat3& a, const Mat3& b) {
  Mat3 r;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      r.m[i][j] = a.m[i][j] + b.m[i][j];
  return r;
}
KOKKOS_INLINE_FUNCTION Mat3 operator-(const Mat3& a, const Mat3& b) {
  Mat3 r;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      r.m[i][j] = a.m[i][j] - b.m[i][j];
  return r;
}
KOKKOS_INLINE_FUNCTION Mat3 operator*(double s, const Mat3& a) {
  Mat3 r;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      r.m[i][j] = s * a.m[i][j];
  return r;
}
KOKKOS_FORCEINLINE_FUNCTION Mat3 operator*(const Mat3& a, const Mat3& b) {
  Mat3 r;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      r.m[i][j] = a.m[i][0] * b.m[0][j] + a.m[i][1] * b.m[1][j] + a.m[i][2] * b.m[2][j];
  return r;
}
KOKKOS_INLINE_FUNCTION Vec3 operator*(const Mat3& a, const Vec3& v) {
  Vec3 r;
  for (int i = 0; i < 3; ++i)
    r[i] = a.m[i][0] * v[0] + a.m[i][1] * v[1] + a.m[i][2] * v[2];
  return r;
}
KOKKOS_INLINE_FUNCTION Mat3 transpose(const Mat3& a) {
  Mat3 r;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      r.m[i][j] = a.m[j][i];
  return r;
}
// a b^T
KOKKOS_INLINE_FUNCTION Mat3 outer(const Vec3& a, const Vec3& b) {
  Mat3 r;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      r.m[i][j] = a[i] * b[j];
  return r;
}
KOKKOS_INLINE_FUNCTION double trace(const Mat3& a) {
  return a.m[0][0] + a.m[1][1] + a.m[2][2];
}
// A : B = sum_ij A_ij B_ij
KOKKOS_INLINE_FUNCTION double ddot(const Mat3& a, const Mat3& b) {
  double s = 0;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      s += a.m[i][j] * b.m[i][j];
  return s;
}
KOKKOS_INLINE_FUNCTION double determinant(const Mat3& a) {
  return a.m[0][0] * (a.m[1][1] * a.m[2][2] - a.m[1][2] * a.m[2][1]) -
         a.m[0][1] * (a.m[1][0] * a.m[2][2] - a.m[1][2] * a.m[2][0]) +
         a.m[0][2] * (a.m[1][0] * a.m[2][1] - a.m[1][1] * a.m[2][0]);
}
// Transpose of the cofactor matrix divided by det: the inverse.
KOKKOS_INLINE_FUNCTION Mat3 inverse(const Mat3& a) {
  Mat3 r;
  const double inv_det = 1.0 / determinant(a);
  r.m[0][0] = (a.m[1][1] * a.m[2][2] - a.m[1][2] * a.m[2][1]) * inv_det;
  r.m[0][1] = (a.m[0][2] * a.m[2][1] - a.m[0][1] * a.m[2][2]) * inv_det;
  r.m[0][2] = (a.m[0][1] * a.m[1][2] - a.m[0][2] * a.m[1][1]) * inv_det;
  r.m[1][0] = (a.m[1][2] * a.m[2][0] - a.m[1][0] * a.m[2][2]) * inv_det;
  r.m[1][1] = (a.m[0][0] * a.m[2][2] - a.m[0][2] * a.m[2][0]) * inv_det;
  r.m[1][2] = (a.m[0][2] * a.m[1][0] - a.m[0][0] * a.m[1][2]) * inv_det;
  r.m[2][0] = (a.m[1][0] * a.m[2][1] - a.m[1][1] * a.m[2][0]) * inv_det;
  r.m[2][1] = (a.m[0][1] * a.m[2][0] - a.m[0][0] * a.m[2][1]) * inv_det;
  r.m[2][2] = (a.m[0][0] * a.m[1][1] - a.m[0][1] * a.m[1][0]) * inv_det;
  return r;
}
// Skew-symmetric W with W v = w x v  <->  axial vector w.
KOKKOS_INLINE_FUNCTION Vec3 axial(const Mat3& w) {
  return Vec3{{0.5 * (w.m[2][1] - w.m[1][2]), 0.5 * (w.m[0][2] - w.m[2][0]), 0.5 * (w.m[1][0] - w.m[0][1])}};
}
KOKKOS_INLINE_FUNCTION Mat3 skew(const Vec3& w) {
  Mat3 r = zero_mat3();
  r.m[0][1] = -w[2];
  r.m[0][2] = w[1];
  r.m[1][0] = w[2];
  r.m[1][2] = -w[0];
  r.m[2][0] = -w[1];
  r.m[2][1] = w[0];
  return r;
}
KOKKOS_INLINE_FUNCTION Mat3 diagonal_mat3(const Vec3& d) {
  Mat3 r = zero_mat3();
  r.m[0][0] = d[0];
  r.m[1][1] = d[1];
  r.m[2][2] = d[2];
  return r;
}

// Symmetric eigen-decomposition A = V diag(lambda) V^T by cyclic Jacobi rotations;
// eigenvalues sorted descending, V a proper rotation (det +1).
KOKKOS_INLINE_FUNCTION void symmetric_eigen(const Mat3& a_in, Vec3& lambda, Mat3& v) {
  Mat3 a = a_in;
  v = identity_mat3();
  for (int sweep = 0; sweep < 20; ++sweep) {
    const double off = a.m[0][1] * a.m[0][1] + a.m[0][2] * a.m[0][2] + a.m[1][2] * a.m[1][2];
    const double scale = a.m[0][0] * a.m[0][0] + a.m[1][1] * a.m[1][1] + a.m[2][2] * a.m[2][2];
    if (off <= 1e-30 * scale || off == 0.0) break;
    for (int p = 0; p < 2; ++p)
      for (int q = p + 1; q < 3; ++q) {
        const double apq = a.m[p][q];
        if (apq == 0.0) continue;
        const double theta = (a.m[q][q] - a.m[p][p]) / (2.0 * apq);
        const double t = (theta >= 0 ? 1.0 : -1.0) / (kmath::fabs(theta) + kmath::sqrt(theta * theta + 1.0));
        const double c = 1.0 / kmath::sqrt(t * t + 1.0), s = t * c;
        // A <- G^T A G with the rotation G in the (p, q) plane.
        for (int k = 0; k < 3; ++k) {
          const double akp = a.m[k][p], akq = a.m[k][q];
          a.m[k][p] = c * akp - s * akq;
          a.m[k][q] = s * akp + c * akq;
        }
        for (int k = 0; k < 3; ++k) {
          const double apk = a.m[p][k], aqk = a.m[q][k];
          a.m[p][k] = c * apk - s * aqk;
          a.m[q][k] = s * apk + c * aqk;
        }
        for (int k = 0; k < 3; ++k) {
          const double vkp = v.m[k][p], vkq = v.m[k][q];
          v.m[k][p] = c * vkp - s * vkq;
          v.m[k][q] = s * vkp + c * vkq;
        }
      }
  }
  lambda = vec3(a.m[0][0], a.m[1][1], a.m[2][2]);
  // Sort descending (swap columns of V along).
  for (int i = 0; i < 2; ++i)
    for (int j = 0; j < 2 - i; ++j)
      if (lambda[j] < lambda[j + 1]) {
        const double t = lambda[j];
        lambda[j] = lambda[j + 1];
        lambda[j + 1] = t;
        for (int k = 0; k < 3; ++k) {
          const double tv = v.m[k][j];
          v.m[k][j] = v.m[k][j + 1];
          v.m[k][j + 1] = tv;
        }
      }
  if (determinant(v) < 0)
    for (int k = 0; k < 3; ++k)
      v.m[k][2] = -v.m[k][2];
}

// Rotation-variant SVD F = U diag(sigma) V^T with U, V proper rotations; sigma[2]
// carries the sign of det F (inversion-aware, as fixed-corotated elasticity needs).
KOKKOS_INLINE_FUNCTION void svd3(const Mat3& f, Mat3& u, Vec3& sigma, Mat3& v) {
  Vec3 lambda;
  symmetric_eigen(transpose(f) * f, lambda, v);
  Vec3 col[3];
  for (int j = 0; j < 3; ++j)
    col[j] = f * vec3(v.m[0][j], v.m[1][j], v.m[2][j]);
  // u0 = F v0 / |F v0|, u1 orthogonalised against u0, u2 = u0 x u1.
  Vec3 u0 = col[0];
  double n0 = kmath::sqrt(dot(u0, u0));
  if (n0 < 1e-300) {
    u = identity_mat3();
    sigma = zero_vec3();
    return;
  }
  u0 = (1.0 / n0) * u0;
  Vec3 u1 = col[1] - dot(col[1], u0) * u0;
  double n1 = kmath::sqrt(dot(u1, u1));
  if (n1 < 1e-14 * n0) { // rank one: pick any unit vector orthogonal to u0
    Vec3 trial = kmath::fabs(u0[0]) < 0.9 ? vec3(1, 0, 0) : vec3(0, 1, 0);
    u1 = trial - dot(trial, u0) * u0;
    n1 = kmath::sqrt(dot(u1, u1));
  }
  u1 = (1.0 / n1) * u1;
  const Vec3 u2 = cross(u0, u1);
  for (int k = 0; k < 3; ++k) {
    u.m[k][0] = u0[k];
    u.m[k][1] = u1[k];
    u.m[k][2] = u2[k];
  }
  sigma = vec3(dot(u0, col[0]), dot(u1, col[1]), dot(u2, col[2]));
}

} // namespace ipg

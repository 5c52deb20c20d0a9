#pragma once
// Geometry of 3D Gaussian Splatting (3DGS) primitives, for turning simulated Gaussians back
// into a 3DGS model: covariance <-> (log scale, quaternion), the rotation part of a
// deformation gradient, and the real spherical harmonics (SH) 3DGS colours with, including
// their exact rotation.
//
// Per-Gaussian functions are KOKKOS_INLINE_FUNCTION and use no heap, so they can run inside
// Kokkos kernels. Conventions follow graphdeco-inria/gaussian-splatting:
//  - rotation = (w, x, y, z) as rot_0..3 in the .ply, not necessarily normalised;
//  - log_scale = scale_0..2, the logs of the standard deviations along the body axes;
//  - Sigma = R S S^T R^T with S = diag(exp(log_scale)), R the rotation of the quaternion;
//  - SH basis and coefficient order as utils/sh_utils.py eval_sh (see sh_basis).
#include "core/math3.hpp"
#include <algorithm>
#include <cstddef>

namespace ipg {

// A quaternion (w, x, y, z): the 3DGS order of rot_0..3.
struct Quat {
  double w, x, y, z;
};

// ---------------------------------------------------------------------------------------
// Rotations and quaternions

// Rotation matrix of q, which is normalised first (3DGS stores unnormalised quaternions).
// A zero quaternion has no rotation: the caller must not pass one (asserted in Kokkos debug
// builds; otherwise the result is NaN).
KOKKOS_INLINE_FUNCTION Mat3 rotation_from_quaternion(const Quat& q) {
  const double norm2 = q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z;
  KOKKOS_ASSERT(norm2 > 0.0);
  const double inv = 1.0 / kmath::sqrt(norm2);
  const double w = q.w * inv, x = q.x * inv, y = q.y * inv, z = q.z * inv;
  Mat3 r;
  r.m[0][0] = 1.0 - 2.0 * (y * y + z * z);
  r.m[0][1] = 2.0 * (x * y - w * z);
  r.m[0][2] = 2.0 * (x * z + w * y);
  r.m[1][0] = 2.0 * (x * y + w * z);
  r.m[1][1] = 1.0 - 2.0 * (x * x + z * z);
  r.m[1][2] = 2.0 * (y * z - w * x);
  r.m[2][0] = 2.0 * (x * z - w * y);
  r.m[2][1] = 2.0 * (y * z + w * x);
  r.m[2][2] = 1.0 - 2.0 * (x * x + y * y);
  return r;
}

// q and -q are the same rotation; this picks one so that outputs are reproducible: w > 0,
// or for a half turn (w == 0) the first non-zero of x, y, z positive.
KOKKOS_INLINE_FUNCTION Quat canonical_quaternion(const Quat& q) {
  const double lead = q.w != 0.0 ? q.w : q.x != 0.0 ? q.x : q.y != 0.0 ? q.y : q.z;
  return lead < 0.0 ? Quat{-q.w, -q.x, -q.y, -q.z} : q;
}

// Unit quaternion (canonical sign, see canonical_quaternion) of a proper rotation matrix r.
// Shepperd's method: the largest of 4w^2, 4x^2, 4y^2, 4z^2 is taken from the diagonal and
// the others from off-diagonal sums, so no division by a small number happens.
KOKKOS_INLINE_FUNCTION Quat quaternion_from_rotation(const Mat3& r) {
  const double t = r.m[0][0] + r.m[1][1] + r.m[2][2];
  Quat q;
  if (t >= r.m[0][0] && t >= r.m[1][1] && t >= r.m[2][2]) {
    const double s = 2.0 * kmath::sqrt(1.0 + t); // 4w
    q = Quat{0.25 * s, (r.m[2][1] - r.m[1][2]) / s, (r.m[0][2] - r.m[2][0]) / s, (r.m[1][0] - r.m[0][1]) / s};
  } else if (r.m[0][0] >= r.m[1][1] && r.m[0][0] >= r.m[2][2]) {
    const double s = 2.0 * kmath::sqrt(1.0 + r.m[0][0] - r.m[1][1] - r.m[2][2]); // 4x
    q = Quat{(r.m[2][1] - r.m[1][2]) / s, 0.25 * s, (r.m[0][1] + r.m[1][0]) / s, (r.m[0][2] + r.m[2][0]) / s};
  } else if (r.m[1][1] >= r.m[2][2]) {
    const double s = 2.0 * kmath::sqrt(1.0 - r.m[0][0] + r.m[1][1] - r.m[2][2]); // 4y
    q = Quat{(r.m[0][2] - r.m[2][0]) / s, (r.m[0][1] + r.m[1][0]) / s, 0.25 * s, (r.m[1][2] + r.m[2][1]) / s};
  } else {
    const double s = 2.0 * kmath::sqrt(1.0 - r.m[0][0] - r.m[1][1] + r.m[2][2]); // 4z
    q = Quat{(r.m[1][0] - r.m[0][1]) / s, (r.m[0][2] + r.m[2][0]) / s, (r.m[1][2] + r.m[2][1]) / s, 0.25 * s};
  }
  // Removes the round-off of a not exactly orthogonal r from the norm.
  const double inv = 1.0 / kmath::sqrt(q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z);
  return canonical_quaternion(Quat{q.w * inv, q.x * inv, q.y * inv, q.z * inv});
}

// Rotation part R of the polar decomposition F = R U, R a proper rotation (det +1), from the
// inversion-aware svd3 (F = U' diag(sigma) V^T with U', V proper, R = U' V^T). For det F > 0
// U is symmetric positive definite. For an inverted F (det F < 0, unphysical) R stays proper
// and U = R^T F symmetric with its smallest singular value negated; for a rank-deficient F
// the missing directions are completed to a proper rotation; F = 0 gives the identity.
KOKKOS_INLINE_FUNCTION Mat3 polar_rotation(const Mat3& f) {
  Mat3 u, v;
  Vec3 sigma;
  svd3(f, u, sigma, v);
  return u * transpose(v);
}

// ---------------------------------------------------------------------------------------
// Covariance <-> (log scale, rotation)

// Eigenvalues of a covariance are clamped from below to
//   max(kCovarianceRelativeFloor * largest eigenvalue, kCovarianceAbsoluteFloor)
// before the log: round-off makes near-zero eigenvalues of a flat Gaussian zero or negative.
// The relative floor is a standard-deviation ratio of 1e-6, far below the 1e-4..1e-3 of
// trained 3DGS scenes and far above double round-off (1e-16 of the largest); the absolute
// floor (a standard deviation of 1e-15 scene units) only matters for an all-zero covariance.
constexpr double kCovarianceRelativeFloor = 1e-12;
constexpr double kCovarianceAbsoluteFloor = 1e-30;

// Sigma = R S S^T R^T, S = diag(exp(log_scale)), R = rotation_from_quaternion(rotation).
// Exactly symmetric.
KOKKOS_INLINE_FUNCTION Mat3 covariance_from_log_scale_rotation(const Vec3& log_scale, const Quat& rotation) {
  const Mat3 r = rotation_from_quaternion(rotation);
  const Mat3 rs =
      r * diagonal_mat3(vec3(kmath::exp(log_scale[0]), kmath::exp(log_scale[1]), kmath::exp(log_scale[2])));
  return rs * transpose(rs);
}

// Inverse of covariance_from_log_scale_rotation for a symmetric positive (semi)definite
// covariance (its symmetric part is used): log_scale sorted descending, rotation a unit
// quaternion of canonical sign whose matrix (columns = principal axes) is proper. Eigenvalues
// below the floor above are raised to it, so log never sees 0 or a negative. Repeated
// eigenvalues (isotropic or axisymmetric Gaussians) are fine: any orthonormal basis of the
// eigenspace is returned and reproduces the covariance.
KOKKOS_INLINE_FUNCTION void log_scale_rotation_from_covariance(const Mat3& covariance, Vec3& log_scale,
                                                               Quat& rotation) {
  Vec3 lambda;
  Mat3 axes;
  symmetric_eigen(0.5 * (covariance + transpose(covariance)), lambda, axes);
  if (determinant(axes) < 0.0) // symmetric_eigen already ensures this; kept as the contract
    for (int k = 0; k < 3; ++k)
      axes.m[k][2] = -axes.m[k][2];
  const double floor = kmath::fmax(kCovarianceRelativeFloor * lambda[0], kCovarianceAbsoluteFloor);
  for (int i = 0; i < 3; ++i)
    log_scale[i] = 0.5 * kmath::log(kmath::fmax(lambda[i], floor));
  rotation = quaternion_from_rotation(axes);
}

// A Gaussian carried by a deformation gradient F: Sigma' = F Sigma F^T, re-expressed as
// (log_scale, rotation) in place. (The view-dependent colour turns with polar_rotation(F),
// see rotate_sh_rest.)
KOKKOS_INLINE_FUNCTION void deform_log_scale_rotation(const Mat3& f, Vec3& log_scale, Quat& rotation) {
  const Mat3 deformed = f * covariance_from_log_scale_rotation(log_scale, rotation) * transpose(f);
  log_scale_rotation_from_covariance(deformed, log_scale, rotation);
}

// ---------------------------------------------------------------------------------------
// Real spherical harmonics as 3DGS evaluates colour

constexpr int kMaxShDegree = 3;
constexpr double kShC0 = 0.28209479177387814; // 1 / (2 sqrt(pi))
constexpr double kShC1 = 0.4886025119029199;  // sqrt(3 / (4 pi))

// Coefficients per colour channel for an SH degree (DC included): (degree + 1)^2.
KOKKOS_INLINE_FUNCTION constexpr int sh_coefficient_count(int degree) {
  return (degree + 1) * (degree + 1);
}
// The "rest" (f_rest) coefficients per channel, everything but DC: 0, 3, 8, 15.
KOKKOS_INLINE_FUNCTION constexpr int sh_rest_count(int degree) {
  return sh_coefficient_count(degree) - 1;
}

// The SH basis of degree <= 3 at a unit direction dir = (x, y, z), in 3DGS order, into
// basis[0 .. sh_coefficient_count(degree) - 1]:
//   0:      C0
//   1..3:   -C1 y, C1 z, -C1 x
//   4..8:   C2_0 xy, C2_1 yz, C2_2 (2zz - xx - yy), C2_3 xz, C2_4 (xx - yy)
//   9..15:  C3_0 y(3xx - yy), C3_1 xyz, C3_2 y(4zz - xx - yy), C3_3 z(2zz - 3xx - 3yy),
//           C3_4 x(4zz - xx - yy), C3_5 z(xx - yy), C3_6 x(xx - 3yy)
// with eval_sh's constants (the signed ones negative). Within band l the functions are the
// orthonormal real SH for m = -l..l times (-1)^m. dir is not normalised here (the basis is
// a homogeneous polynomial, so a non-unit dir gives a scaled, wrong value); 3DGS uses
// dir = normalise(position - camera centre).
KOKKOS_INLINE_FUNCTION void sh_basis(int degree, const Vec3& dir, double* basis) {
  KOKKOS_ASSERT(degree >= 0 && degree <= kMaxShDegree);
  const double x = dir[0], y = dir[1], z = dir[2];
  basis[0] = kShC0;
  if (degree < 1) return;
  basis[1] = -kShC1 * y;
  basis[2] = kShC1 * z;
  basis[3] = -kShC1 * x;
  if (degree < 2) return;
  const double xx = x * x, yy = y * y, zz = z * z, xy = x * y, yz = y * z, xz = x * z;
  basis[4] = 1.0925484305920792 * xy;
  basis[5] = -1.0925484305920792 * yz;
  basis[6] = 0.31539156525252005 * (2.0 * zz - xx - yy);
  basis[7] = -1.0925484305920792 * xz;
  basis[8] = 0.5462742152960396 * (xx - yy);
  if (degree < 3) return;
  basis[9] = -0.5900435899266435 * y * (3.0 * xx - yy);
  basis[10] = 2.890611442640554 * xy * z;
  basis[11] = -0.4570457994644658 * y * (4.0 * zz - xx - yy);
  basis[12] = 0.3731763325901154 * z * (2.0 * zz - 3.0 * xx - 3.0 * yy);
  basis[13] = -0.4570457994644658 * x * (4.0 * zz - xx - yy);
  basis[14] = 1.445305721320277 * z * (xx - yy);
  basis[15] = -0.5900435899266435 * x * (xx - 3.0 * yy);
}

// One channel's SH function at a unit direction, as eval_sh: dc * C0 + sum_j rest[j-1] *
// basis[j]; rest holds sh_rest_count(degree) values (f_rest of one channel).
KOKKOS_INLINE_FUNCTION double sh_evaluate(int degree, double dc, const double* rest, const Vec3& dir) {
  double basis[sh_coefficient_count(kMaxShDegree)];
  sh_basis(degree, dir, basis);
  double value = dc * basis[0];
  for (int j = 1; j < sh_coefficient_count(degree); ++j)
    value += rest[j - 1] * basis[j];
  return value;
}

// The colour channel the 3DGS rasteriser uses: max(sh_evaluate + 0.5, 0).
KOKKOS_INLINE_FUNCTION double sh_color(int degree, double dc, const double* rest, const Vec3& dir) {
  return kmath::fmax(sh_evaluate(degree, dc, rest, dir) + 0.5, 0.0);
}

// The degree-0 (view-independent) colour channel, clamped to [0, 1]: for previews.
inline float sh_dc_colour(double f_dc) {
  return static_cast<float>(std::clamp(0.5 + kShC0 * f_dc, 0.0, 1.0));
}

// ---------------------------------------------------------------------------------------
// SH rotation

// The per-band matrices that rotate one channel's SH coefficients (3DGS basis) by a
// rotation R: the coefficients c' = M c of f'(d) = f(R^T d). What a Gaussian showed toward
// direction d0 it then shows toward R d0. Band l is (2l+1)^2 row-major; DC is invariant.
struct ShRotation {
  int degree = 0;
  double band1[3 * 3] = {};
  double band2[5 * 5] = {};
  double band3[7 * 7] = {};
};

namespace sh_rotation_detail {

// Entry (m, n), m, n in -l..l, of a band-l matrix stored row-major.
KOKKOS_INLINE_FUNCTION double entry(const double* band, int l, int m, int n) {
  return band[(m + l) * (2 * l + 1) + (n + l)];
}

// Ivanic & Ruedenberg's term iP^l_{a,b} (J. Phys. Chem. 100 (1996) 6342, Table 2, with the
// 1998 corrections) from the band-1 matrix r1 and the band-(l-1) matrix prev.
KOKKOS_INLINE_FUNCTION double p_term(const double* r1, const double* prev, int l, int i, int a, int b) {
  if (b == l)
    return entry(r1, 1, i, 1) * entry(prev, l - 1, a, l - 1) - entry(r1, 1, i, -1) * entry(prev, l - 1, a, 1 - l);
  if (b == -l)
    return entry(r1, 1, i, 1) * entry(prev, l - 1, a, 1 - l) + entry(r1, 1, i, -1) * entry(prev, l - 1, a, l - 1);
  return entry(r1, 1, i, 0) * entry(prev, l - 1, a, b);
}

// sqrt usable in constant expressions: Newton's iteration from above, which decreases
// monotonically until round-off stops it (within an ulp of the true root).
KOKKOS_INLINE_FUNCTION constexpr double constexpr_sqrt(double x) {
  if (x <= 0.0) return 0.0;
  double root = x > 1.0 ? x : 1.0;
  for (int i = 0; i < 200; ++i) {
    const double next = 0.5 * (root + x / root);
    if (next >= root) break;
    root = next;
  }
  return root;
}

// The coefficients u, v, w of the Ivanic-Ruedenberg recursion for band L, indexed
// [m + L][n + L]; zero where the paper's coefficient vanishes (its term would then index
// outside band L-1 and is skipped). Compile-time constants: taking ~220 square roots per
// Gaussian at run time cost most of the time.
template <int L> struct BandCoefficients {
  double u[2 * L + 1][2 * L + 1];
  double v[2 * L + 1][2 * L + 1];
  double w[2 * L + 1][2 * L + 1];
};

template <int L> KOKKOS_INLINE_FUNCTION constexpr BandCoefficients<L> band_coefficients() {
  BandCoefficients<L> k{};
  for (int m = -L; m <= L; ++m) {
    const int am = m < 0 ? -m : m;
    for (int n = -L; n <= L; ++n) {
      const double denom = (n == L || n == -L) ? 2.0 * L * (2.0 * L - 1.0) : double((L + n) * (L - n));
      k.u[m + L][n + L] = constexpr_sqrt((L + m) * (L - m) / denom);
      // The paper's (1 + delta_m0) and (1 - 2 delta_m0) folded in.
      k.v[m + L][n + L] = m == 0 ? -0.5 * constexpr_sqrt(2.0 * (L - 1.0) * L / denom)
                                 : 0.5 * constexpr_sqrt((L + am - 1.0) * (L + am) / denom);
      k.w[m + L][n + L] = m == 0 ? 0.0 : -0.5 * constexpr_sqrt((L - am - 1.0) * (L - am) / denom);
    }
  }
  return k;
}

// Band-L rotation matrix (L >= 2) by the Ivanic-Ruedenberg recursion, in the real SH basis
// without the (-1)^m signs, where band 1 is R itself in (y, z, x) order.
template <int L> KOKKOS_INLINE_FUNCTION void next_band(const double* r1, const double* prev, double* out) {
  constexpr BandCoefficients<L> k = band_coefficients<L>();
  constexpr double sqrt2 = constexpr_sqrt(2.0);
  for (int m = -L; m <= L; ++m)
    for (int n = -L; n <= L; ++n) {
      double value = 0.0;
      const double u = k.u[m + L][n + L], w = k.w[m + L][n + L];
      if (u != 0.0) value += u * p_term(r1, prev, L, 0, m, n);
      double v_term;
      if (m == 0)
        v_term = p_term(r1, prev, L, 1, 1, n) + p_term(r1, prev, L, -1, -1, n);
      else if (m == 1)
        v_term = sqrt2 * p_term(r1, prev, L, 1, 0, n);
      else if (m > 1)
        v_term = p_term(r1, prev, L, 1, m - 1, n) - p_term(r1, prev, L, -1, 1 - m, n);
      else if (m == -1)
        v_term = sqrt2 * p_term(r1, prev, L, -1, 0, n);
      else
        v_term = p_term(r1, prev, L, 1, m + 1, n) + p_term(r1, prev, L, -1, -m - 1, n);
      value += k.v[m + L][n + L] * v_term;
      if (w != 0.0) {
        const double w_term = m > 0 ? p_term(r1, prev, L, 1, m + 1, n) + p_term(r1, prev, L, -1, -m - 1, n)
                                    : p_term(r1, prev, L, 1, m - 1, n) - p_term(r1, prev, L, -1, 1 - m, n);
        value += w * w_term;
      }
      out[(m + L) * (2 * L + 1) + (n + L)] = value;
    }
}

// The 3DGS basis is the unsigned one times (-1)^m: M_3dgs(m, n) = (-1)^(m+n) M(m, n).
KOKKOS_INLINE_FUNCTION void to_3dgs_signs(int l, double* band) {
  const int side = 2 * l + 1;
  for (int i = 0; i < side; ++i)
    for (int j = 0; j < side; ++j)
      if ((i + j) % 2 == 1) band[i * side + j] = -band[i * side + j];
}

// out = M in for one band, in and out may alias.
KOKKOS_INLINE_FUNCTION void apply_band(const double* band, int side, const double* in, double* out) {
  double copy[7];
  for (int j = 0; j < side; ++j)
    copy[j] = in[j];
  for (int i = 0; i < side; ++i) {
    double sum = 0.0;
    for (int j = 0; j < side; ++j)
      sum += band[i * side + j] * copy[j];
    out[i] = sum;
  }
}

} // namespace sh_rotation_detail

// The SH rotation matrices of a proper rotation r (det +1, e.g. polar_rotation(F)) for
// bands 1..degree; exact to round-off (closed-form recursion, no sampling). Build it once
// per Gaussian and apply it to each colour channel.
KOKKOS_INLINE_FUNCTION ShRotation sh_rotation(const Mat3& r, int degree) {
  KOKKOS_ASSERT(degree >= 0 && degree <= kMaxShDegree);
  ShRotation rot;
  rot.degree = degree;
  if (degree < 1) return rot;
  // Band 1 of the unsigned basis is (y, z, x) C1, i.e. R with axes permuted.
  const int axis[3] = {1, 2, 0};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      rot.band1[i * 3 + j] = r.m[axis[i]][axis[j]];
  if (degree >= 2) sh_rotation_detail::next_band<2>(rot.band1, rot.band1, rot.band2);
  if (degree >= 3) sh_rotation_detail::next_band<3>(rot.band1, rot.band2, rot.band3);
  // Signs last: the recursion needs the unsigned lower bands.
  sh_rotation_detail::to_3dgs_signs(1, rot.band1);
  if (degree >= 2) sh_rotation_detail::to_3dgs_signs(2, rot.band2);
  if (degree >= 3) sh_rotation_detail::to_3dgs_signs(3, rot.band3);
  return rot;
}

// Rotates one channel's rest coefficients (sh_rest_count(rot.degree) values, 3DGS f_rest
// order): rest_out holds the coefficients of f'(d) = f(R^T d). rest_in and rest_out may be
// the same array.
KOKKOS_INLINE_FUNCTION void rotate_sh_rest(const ShRotation& rot, const double* rest_in, double* rest_out) {
  if (rot.degree >= 1) sh_rotation_detail::apply_band(rot.band1, 3, rest_in, rest_out);
  if (rot.degree >= 2) sh_rotation_detail::apply_band(rot.band2, 5, rest_in + 3, rest_out + 3);
  if (rot.degree >= 3) sh_rotation_detail::apply_band(rot.band3, 7, rest_in + 8, rest_out + 8);
}

// Rotates one channel's rest coefficients by a proper rotation r (see sh_rotation).
KOKKOS_INLINE_FUNCTION void rotate_sh_rest(const Mat3& r, int degree, const double* rest_in, double* rest_out) {
  rotate_sh_rest(sh_rotation(r, degree), rest_in, rest_out);
}

// Rotates in place the rest coefficients of one Gaussian's three colour channels in the
// 3DGS f_rest layout (channel-major: channel c's coefficients at rest + c * sh_rest_count).
KOKKOS_INLINE_FUNCTION void rotate_sh_rest_rgb(const Mat3& r, int degree, double* rest) {
  const ShRotation rot = sh_rotation(r, degree);
  for (int c = 0; c < 3; ++c)
    rotate_sh_rest(rot, rest + c * sh_rest_count(degree), rest + c * sh_rest_count(degree));
}

// ---------------------------------------------------------------------------------------
// Whole-model helpers (host, parallel over Gaussians with Kokkos' default host execution
// space; Kokkos must be initialised).

// Rotates the rest coefficients of `count` Gaussians in place, Gaussian g by rotations[g]
// (proper rotations). f_rest holds count * 3 * sh_rest_count(degree) values, per Gaussian in
// the 3DGS layout of rotate_sh_rest_rgb (as GaussianModel::f_rest).
void rotate_sh_rest_all(int degree, std::size_t count, const Mat3* rotations, double* f_rest);

} // namespace ipg

// Gaussian geometry for writing simulated Gaussians back as a 3DGS model: covariance <->
// (log scale, quaternion), polar rotation, 3DGS spherical harmonics and their rotation.
#include "core/gaussian_math.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

namespace {

using namespace ipg;

// Brings Kokkos up for rotate_sh_rest_all unless the test main already did.
class KokkosEnvironment : public ::testing::Environment {
public:
  void SetUp() override {
    if (!Kokkos::is_initialized()) {
      Kokkos::initialize();
      owns_kokkos_ = true;
    }
  }
  void TearDown() override {
    if (owns_kokkos_) Kokkos::finalize();
  }

private:
  bool owns_kokkos_ = false;
};
[[maybe_unused]] ::testing::Environment* const kokkos_environment =
    ::testing::AddGlobalTestEnvironment(new KokkosEnvironment);

constexpr double kPi = 3.14159265358979323846;

double frobenius(const Mat3& a) {
  return std::sqrt(ddot(a, a));
}
double norm(const Vec3& v) {
  return std::sqrt(dot(v, v));
}

Vec3 random_unit_vector(std::mt19937_64& rng) {
  std::normal_distribution<double> normal;
  const Vec3 v = vec3(normal(rng), normal(rng), normal(rng));
  return (1.0 / norm(v)) * v;
}

Quat random_quaternion(std::mt19937_64& rng) {
  std::normal_distribution<double> normal;
  return Quat{normal(rng), normal(rng), normal(rng), normal(rng)};
}

Mat3 random_rotation(std::mt19937_64& rng) {
  return rotation_from_quaternion(random_quaternion(rng));
}

// Rotation by `angle` about the unit `axis`, by Rodrigues' formula: independent of quaternions.
Mat3 rodrigues(const Vec3& axis, double angle) {
  const Mat3 k = skew(axis);
  return identity_mat3() + std::sin(angle) * k + (1.0 - std::cos(angle)) * (k * k);
}

// Symmetric positive definite V diag(eigenvalues) V^T with random axes V.
Mat3 random_spd(std::mt19937_64& rng, double min_eigenvalue, double max_eigenvalue) {
  std::uniform_real_distribution<double> u(std::log(min_eigenvalue), std::log(max_eigenvalue));
  const Mat3 v = random_rotation(rng);
  return v * diagonal_mat3(vec3(std::exp(u(rng)), std::exp(u(rng)), std::exp(u(rng)))) * transpose(v);
}

double quaternion_norm(const Quat& q) {
  return std::sqrt(q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z);
}

// Sigma -> (log_scale, q) -> Sigma; returns the relative Frobenius error and checks q.
double covariance_round_trip_error(const Mat3& covariance) {
  Vec3 log_scale;
  Quat q;
  log_scale_rotation_from_covariance(covariance, log_scale, q);
  EXPECT_NEAR(quaternion_norm(q), 1.0, 1e-14);
  EXPECT_GE(q.w, 0.0);
  EXPECT_NEAR(determinant(rotation_from_quaternion(q)), 1.0, 1e-13);
  for (int i = 0; i < 3; ++i)
    EXPECT_TRUE(std::isfinite(log_scale[i]));
  return frobenius(covariance_from_log_scale_rotation(log_scale, q) - covariance) / frobenius(covariance);
}

std::vector<double> random_coefficients(std::mt19937_64& rng, int count) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::vector<double> c(count);
  for (double& value : c)
    value = u(rng);
  return c;
}

double band_energy(const double* band, int side) {
  double sum = 0.0;
  for (int i = 0; i < side; ++i)
    sum += band[i] * band[i];
  return sum;
}

// ---------------------------------------------------------------------------------------

TEST(Covariance, MatchesDirectRotationScaleSquaredRotationTransposed) {
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> angle_dist(-kPi, kPi), log_dist(-6.0, 1.0), gain(0.1, 10.0);
  for (int trial = 0; trial < 50; ++trial) {
    const Vec3 axis = random_unit_vector(rng);
    const double angle = angle_dist(rng);
    // An unnormalised quaternion, as 3DGS files hold: the function must normalise it.
    const double k = gain(rng);
    const Quat q{k * std::cos(0.5 * angle), k * std::sin(0.5 * angle) * axis[0],
                 k * std::sin(0.5 * angle) * axis[1], k * std::sin(0.5 * angle) * axis[2]};
    const Vec3 log_scale = vec3(log_dist(rng), log_dist(rng), log_dist(rng));
    const Mat3 r = rodrigues(axis, angle);
    const Vec3 s2 = vec3(std::exp(2 * log_scale[0]), std::exp(2 * log_scale[1]), std::exp(2 * log_scale[2]));
    const Mat3 expected = r * diagonal_mat3(s2) * transpose(r);
    const Mat3 covariance = covariance_from_log_scale_rotation(log_scale, q);
    EXPECT_LT(frobenius(covariance - expected), 1e-14 * frobenius(expected)) << "trial " << trial;
    EXPECT_EQ(covariance(0, 1), covariance(1, 0));
    EXPECT_EQ(covariance(0, 2), covariance(2, 0));
    EXPECT_EQ(covariance(1, 2), covariance(2, 1));
  }
}

TEST(Covariance, QuarterTurnAboutZSwapsXAndYVariances) {
  const double h = std::sqrt(0.5);
  const Mat3 r = rotation_from_quaternion(Quat{h, 0, 0, h});
  // x -> y, y -> -x.
  EXPECT_NEAR(r(0, 1), -1.0, 1e-15);
  EXPECT_NEAR(r(1, 0), 1.0, 1e-15);
  EXPECT_NEAR(r(2, 2), 1.0, 1e-15);
  const Mat3 c =
      covariance_from_log_scale_rotation(vec3(std::log(2.0), std::log(3.0), std::log(5.0)), Quat{h, 0, 0, h});
  const Mat3 expected = diagonal_mat3(vec3(9.0, 4.0, 25.0));
  EXPECT_LT(frobenius(c - expected), 1e-13);
}

TEST(Quaternion, RoundTripThroughMatrixGivesCanonicalUnitQuaternion) {
  std::mt19937_64 rng(12);
  std::vector<Quat> cases{{1, 0, 0, 0}, {-1, 0, 0, 0}, {0, 1, 0, 0},   {0, 0, -1, 0},
                          {0, 0, 0, 1}, {0, -1, 1, 0}, {1e-9, 1, 0, 0}};
  for (int i = 0; i < 200; ++i)
    cases.push_back(random_quaternion(rng));
  for (const Quat& raw : cases) {
    const double n = quaternion_norm(raw);
    const Quat unit = canonical_quaternion(Quat{raw.w / n, raw.x / n, raw.y / n, raw.z / n});
    const Quat q = quaternion_from_rotation(rotation_from_quaternion(raw));
    EXPECT_NEAR(quaternion_norm(q), 1.0, 1e-15);
    EXPECT_GE(q.w, 0.0);
    EXPECT_NEAR(q.w, unit.w, 1e-14);
    EXPECT_NEAR(q.x, unit.x, 1e-14);
    EXPECT_NEAR(q.y, unit.y, 1e-14);
    EXPECT_NEAR(q.z, unit.z, 1e-14);
  }
  // A half turn (w = 0) has both signs with w >= 0: the first non-zero component decides.
  const Quat half = quaternion_from_rotation(rotation_from_quaternion(Quat{0, 0, -1, 0}));
  EXPECT_EQ(half.w, 0.0);
  EXPECT_NEAR(half.y, 1.0, 1e-15);
}

TEST(CovarianceRoundTrip, RandomSpdMatrices) {
  std::mt19937_64 rng(13);
  for (int trial = 0; trial < 200; ++trial) {
    const Mat3 c = random_spd(rng, 1e-6, 10.0);
    EXPECT_LT(covariance_round_trip_error(c), 1e-13) << "trial " << trial;
  }
  // Also A A^T of a general matrix (not built from an eigen-decomposition).
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int trial = 0; trial < 200; ++trial) {
    Mat3 a;
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j)
        a(i, j) = u(rng);
    EXPECT_LT(covariance_round_trip_error(a * transpose(a)), 1e-13) << "trial " << trial;
  }
}

TEST(CovarianceRoundTrip, LogScaleAndRotationComeBack) {
  std::mt19937_64 rng(14);
  std::uniform_real_distribution<double> log_dist(-6.0, 1.0);
  for (int trial = 0; trial < 100; ++trial) {
    const Vec3 log_scale = vec3(log_dist(rng), log_dist(rng), log_dist(rng));
    const Quat q = random_quaternion(rng);
    Vec3 back;
    Quat q_back;
    log_scale_rotation_from_covariance(covariance_from_log_scale_rotation(log_scale, q), back, q_back);
    // Sorted descending, and each axis of R(q_back) is +-an axis of R(q) with that scale.
    EXPECT_GE(back[0], back[1]);
    EXPECT_GE(back[1], back[2]);
    const Mat3 r = rotation_from_quaternion(q), r_back = rotation_from_quaternion(q_back);
    for (int i = 0; i < 3; ++i) {
      int match = -1;
      for (int j = 0; j < 3; ++j)
        if (std::fabs(log_scale[j] - back[i]) < 1e-6) match = j;
      ASSERT_GE(match, 0) << "trial " << trial;
      EXPECT_NEAR(back[i], log_scale[match], 1e-9);
      const Vec3 axis_back = vec3(r_back(0, i), r_back(1, i), r_back(2, i));
      const Vec3 axis = vec3(r(0, match), r(1, match), r(2, match));
      EXPECT_NEAR(std::fabs(dot(axis, axis_back)), 1.0, 1e-8);
    }
  }
}

TEST(CovarianceRoundTrip, IsotropicAndAxisymmetric) {
  // Isotropic: the identity rotation and equal log scales, exactly.
  for (double variance : {1e-8, 0.25, 3.0}) {
    const Mat3 c = variance * identity_mat3();
    Vec3 log_scale;
    Quat q;
    log_scale_rotation_from_covariance(c, log_scale, q);
    for (int i = 0; i < 3; ++i)
      EXPECT_NEAR(log_scale[i], 0.5 * std::log(variance), 1e-14);
    EXPECT_NEAR(q.w, 1.0, 1e-15);
    EXPECT_LT(covariance_round_trip_error(c), 1e-14);
  }
  // Two equal axes, rotated: the eigenspace basis is arbitrary but reproduces Sigma.
  std::mt19937_64 rng(15);
  for (int trial = 0; trial < 50; ++trial) {
    const Mat3 v = random_rotation(rng);
    const Vec3 d = trial % 2 ? vec3(2.0, 2.0, 0.01) : vec3(2.0, 0.01, 0.01);
    EXPECT_LT(covariance_round_trip_error(v * diagonal_mat3(d) * transpose(v)), 1e-13) << "trial " << trial;
  }
}

TEST(CovarianceRoundTrip, FlatAndDegenerateGaussians) {
  std::mt19937_64 rng(16);
  for (int trial = 0; trial < 50; ++trial) {
    const Mat3 v = random_rotation(rng);
    // One tiny axis: standard deviations 1, 0.5, 1e-5 (variance ratio 1e-10, above the floor).
    const Mat3 flat = v * diagonal_mat3(vec3(1.0, 0.25, 1e-10)) * transpose(v);
    EXPECT_LT(covariance_round_trip_error(flat), 1e-13) << "trial " << trial;
    // Exactly rank 2, and rank 2 minus a round-off sized negative eigenvalue: clamped.
    const Vec3 n = vec3(v(0, 2), v(1, 2), v(2, 2));
    const Mat3 rank2 = v * diagonal_mat3(vec3(1.0, 0.25, 0.0)) * transpose(v);
    const Mat3 negative = rank2 - 1e-17 * outer(n, n);
    for (const Mat3& c : {rank2, negative}) {
      // The clamped axis adds the floor, 1e-12 of the largest variance, to Sigma.
      EXPECT_LT(covariance_round_trip_error(c), 1.5e-12) << "trial " << trial;
      Vec3 log_scale;
      Quat q;
      log_scale_rotation_from_covariance(c, log_scale, q);
      EXPECT_NEAR(log_scale[2], 0.5 * std::log(kCovarianceRelativeFloor * 1.0), 1e-6);
    }
  }
  // All zero: every axis at the absolute floor, finite logs.
  Vec3 log_scale;
  Quat q;
  log_scale_rotation_from_covariance(zero_mat3(), log_scale, q);
  for (int i = 0; i < 3; ++i)
    EXPECT_DOUBLE_EQ(log_scale[i], 0.5 * std::log(kCovarianceAbsoluteFloor));
  EXPECT_NEAR(quaternion_norm(q), 1.0, 1e-15);
}

TEST(DeformLogScaleRotation, MatchesDeformedCovariance) {
  std::mt19937_64 rng(17);
  for (int trial = 0; trial < 50; ++trial) {
    const Mat3 f = random_rotation(rng) * random_spd(rng, 0.3, 3.0);
    Vec3 log_scale = vec3(-3.0, -4.0, -5.5);
    Quat q = random_quaternion(rng);
    const Mat3 expected = f * covariance_from_log_scale_rotation(log_scale, q) * transpose(f);
    deform_log_scale_rotation(f, log_scale, q);
    EXPECT_LT(frobenius(covariance_from_log_scale_rotation(log_scale, q) - expected), 1e-13 * frobenius(expected));
  }
}

TEST(PolarRotation, RecoversRotationOfRotationTimesStretch) {
  std::mt19937_64 rng(18);
  for (int trial = 0; trial < 200; ++trial) {
    const Mat3 r = random_rotation(rng);
    const Mat3 u = trial < 20 ? identity_mat3() : random_spd(rng, 0.3, 3.0);
    const Mat3 recovered = polar_rotation(r * u);
    EXPECT_LT(frobenius(recovered - r), 1e-13) << "trial " << trial;
  }
  // A strongly compressed direction (stretch 1e-4) still gives R.
  for (int trial = 0; trial < 50; ++trial) {
    const Mat3 r = random_rotation(rng), v = random_rotation(rng);
    const Mat3 u = v * diagonal_mat3(vec3(2.0, 1.0, 1e-4)) * transpose(v);
    EXPECT_LT(frobenius(polar_rotation(r * u) - r), 1e-10) << "trial " << trial;
  }
}

TEST(PolarRotation, InvertedAndDegenerateGradientsGiveProperRotations) {
  std::mt19937_64 rng(19);
  auto expect_proper_polar = [](const Mat3& f, const char* what) {
    const Mat3 r = polar_rotation(f);
    EXPECT_LT(frobenius(transpose(r) * r - identity_mat3()), 1e-13) << what;
    EXPECT_NEAR(determinant(r), 1.0, 1e-13) << what;
    const Mat3 stretch = transpose(r) * f; // symmetric for a polar decomposition
    EXPECT_LT(frobenius(stretch - transpose(stretch)), 1e-12 * (1.0 + frobenius(f))) << what;
  };
  for (int trial = 0; trial < 50; ++trial) {
    const Mat3 r = random_rotation(rng), v = random_rotation(rng);
    // Inverted along the shortest axis: R is still the rotation it was built with.
    const Mat3 inverted = r * v * diagonal_mat3(vec3(2.0, 1.0, -0.5)) * transpose(v);
    expect_proper_polar(inverted, "inverted");
    EXPECT_LT(frobenius(polar_rotation(inverted) - r), 1e-12);
    expect_proper_polar(r * v * diagonal_mat3(vec3(2.0, 1.0, 0.0)) * transpose(v), "rank 2");
    expect_proper_polar(r * v * diagonal_mat3(vec3(2.0, 0.0, 0.0)) * transpose(v), "rank 1");
  }
  EXPECT_LT(frobenius(polar_rotation(zero_mat3()) - identity_mat3()), 1e-15);
}

TEST(ShBasis, HandValuesOnAxesAndDiagonal) {
  const double c0 = 0.28209479177387814, c1 = 0.4886025119029199;
  double b[16];
  // +z: only the m = 0 functions: C0, C1 z, C2_2 * 2, C3_3 * 2.
  sh_basis(3, vec3(0, 0, 1), b);
  const double z_expected[16] = {
      c0, 0, c1, 0, 0, 0, 2 * 0.31539156525252005, 0, 0, 0, 0, 0, 2 * 0.3731763325901154, 0, 0, 0};
  for (int j = 0; j < 16; ++j)
    EXPECT_NEAR(b[j], z_expected[j], 1e-15) << "+z, j = " << j;
  // +x: degree 1 is -C1 x (the 3DGS sign), xx - yy = 1, x(4zz - xx - yy) = -1, x(xx - 3yy) = 1.
  sh_basis(3, vec3(1, 0, 0), b);
  const double x_expected[16] = {c0,
                                 0,
                                 0,
                                 -c1,
                                 0,
                                 0,
                                 -0.31539156525252005,
                                 0,
                                 0.5462742152960396,
                                 0,
                                 0,
                                 0,
                                 0,
                                 0.4570457994644658,
                                 0,
                                 -0.5900435899266435};
  for (int j = 0; j < 16; ++j)
    EXPECT_NEAR(b[j], x_expected[j], 1e-15) << "+x, j = " << j;
  // +y: -C1 y, xx - yy = -1, y(3xx - yy) = -1, y(4zz - xx - yy) = -1.
  sh_basis(3, vec3(0, 1, 0), b);
  const double y_expected[16] = {
      c0, -c1, 0, 0, 0, 0, -0.31539156525252005, 0, -0.5462742152960396, 0.5900435899266435, 0, 0.4570457994644658,
      0,  0,   0, 0};
  for (int j = 0; j < 16; ++j)
    EXPECT_NEAR(b[j], y_expected[j], 1e-15) << "+y, j = " << j;
  // (1, 1, 1) / sqrt 3: every coordinate t = 1/sqrt 3, products t^2 = 1/3, t^3 = 1/(3 sqrt 3).
  const double t = 1.0 / std::sqrt(3.0), t3 = t / 3.0;
  sh_basis(3, vec3(t, t, t), b);
  const double d_expected[16] = {c0,
                                 -c1 * t,
                                 c1 * t,
                                 -c1 * t,
                                 1.0925484305920792 / 3,
                                 -1.0925484305920792 / 3,
                                 0,
                                 -1.0925484305920792 / 3,
                                 0,
                                 -0.5900435899266435 * 2 * t3,
                                 2.890611442640554 * t3,
                                 -0.4570457994644658 * 2 * t3,
                                 0.3731763325901154 * -4 * t3,
                                 -0.4570457994644658 * 2 * t3,
                                 0,
                                 -0.5900435899266435 * -2 * t3};
  for (int j = 0; j < 16; ++j)
    EXPECT_NEAR(b[j], d_expected[j], 1e-15) << "diagonal, j = " << j;
  // Lower degrees fill only their own entries.
  double low[16];
  for (double& value : low)
    value = 42.0;
  sh_basis(1, vec3(t, t, t), low);
  EXPECT_EQ(low[3], b[3]);
  EXPECT_EQ(low[4], 42.0);
}

TEST(ShBasis, OrthonormalOnTheSphere) {
  // Gauss-Legendre (4 nodes) in z times 8 equispaced azimuths integrates the degree <= 6
  // products of two degree <= 3 harmonics exactly.
  const double nodes[4] = {-0.8611363115940526, -0.3399810435848563, 0.3399810435848563, 0.8611363115940526};
  const double weights[4] = {0.3478548451374538, 0.6521451548625461, 0.6521451548625461, 0.3478548451374538};
  double gram[16][16] = {};
  for (int a = 0; a < 4; ++a)
    for (int k = 0; k < 8; ++k) {
      const double phi = 2.0 * kPi * k / 8.0, rho = std::sqrt(1.0 - nodes[a] * nodes[a]);
      double b[16];
      sh_basis(3, vec3(rho * std::cos(phi), rho * std::sin(phi), nodes[a]), b);
      const double w = weights[a] * 2.0 * kPi / 8.0;
      for (int i = 0; i < 16; ++i)
        for (int j = 0; j < 16; ++j)
          gram[i][j] += w * b[i] * b[j];
    }
  for (int i = 0; i < 16; ++i)
    for (int j = 0; j < 16; ++j)
      EXPECT_NEAR(gram[i][j], i == j ? 1.0 : 0.0, 1e-14) << i << ", " << j;
}

TEST(ShEvaluate, SumsDcAndRestAndColorClampsLikeTheRasteriser) {
  const double rest[15] = {0.1, -0.2, 0.3, 0.4, -0.5, 0.6, -0.7, 0.8, 0.9, -1.0, 1.1, -1.2, 1.3, -1.4, 1.5};
  const Vec3 dir = (1.0 / std::sqrt(14.0)) * vec3(1, -2, 3);
  double b[16];
  sh_basis(3, dir, b);
  for (int degree = 0; degree <= 3; ++degree) {
    double expected = 0.7 * b[0];
    for (int j = 1; j < sh_coefficient_count(degree); ++j)
      expected += rest[j - 1] * b[j];
    EXPECT_NEAR(sh_evaluate(degree, 0.7, rest, dir), expected, 1e-15) << "degree " << degree;
    EXPECT_NEAR(sh_color(degree, 0.7, rest, dir), std::fmax(expected + 0.5, 0.0), 1e-15);
  }
  // DC only: colour = C0 * dc + 0.5, clamped at 0 for a dark one.
  EXPECT_NEAR(sh_color(0, 1.0, nullptr, dir), 0.28209479177387814 + 0.5, 1e-15);
  EXPECT_EQ(sh_color(0, -5.0, nullptr, dir), 0.0);
  EXPECT_EQ(sh_rest_count(0), 0);
  EXPECT_EQ(sh_rest_count(1), 3);
  EXPECT_EQ(sh_rest_count(2), 8);
  EXPECT_EQ(sh_rest_count(3), 15);
}

TEST(ShRotation, RotatedFunctionEqualsOriginalAtInverselyRotatedDirection) {
  std::mt19937_64 rng(20);
  for (int degree = 1; degree <= 3; ++degree)
    for (int trial = 0; trial < 50; ++trial) {
      const Mat3 r = random_rotation(rng);
      const std::vector<double> rest = random_coefficients(rng, sh_rest_count(degree));
      const double dc = 0.3;
      double rotated[15];
      rotate_sh_rest(r, degree, rest.data(), rotated);
      double scale = dc * dc;
      for (double value : rest)
        scale += value * value;
      scale = std::sqrt(scale);
      for (int k = 0; k < 20; ++k) {
        const Vec3 d = random_unit_vector(rng);
        const double original = sh_evaluate(degree, dc, rest.data(), transpose(r) * d);
        const double turned = sh_evaluate(degree, dc, rotated, d);
        EXPECT_NEAR(turned, original, 1e-12 * scale) << "degree " << degree << " trial " << trial;
      }
    }
}

TEST(ShRotation, IdentityKeepsCoefficients) {
  std::mt19937_64 rng(21);
  const std::vector<double> rest = random_coefficients(rng, 15);
  double rotated[15];
  rotate_sh_rest(identity_mat3(), 3, rest.data(), rotated);
  for (int j = 0; j < 15; ++j)
    EXPECT_NEAR(rotated[j], rest[j], 1e-15) << j;
}

TEST(ShRotation, RotatingByR1ThenR2EqualsRotatingByR2R1) {
  std::mt19937_64 rng(22);
  for (int degree = 1; degree <= 3; ++degree)
    for (int trial = 0; trial < 30; ++trial) {
      const Mat3 r1 = random_rotation(rng), r2 = random_rotation(rng);
      const std::vector<double> rest = random_coefficients(rng, sh_rest_count(degree));
      double twice[15], once[15];
      rotate_sh_rest(r1, degree, rest.data(), twice);
      rotate_sh_rest(r2, degree, twice, twice); // in place
      rotate_sh_rest(r2 * r1, degree, rest.data(), once);
      for (int j = 0; j < sh_rest_count(degree); ++j)
        EXPECT_NEAR(twice[j], once[j], 1e-13) << "degree " << degree << " j " << j;
    }
}

TEST(ShRotation, PreservesEnergyPerBand) {
  std::mt19937_64 rng(23);
  for (int trial = 0; trial < 100; ++trial) {
    const Mat3 r = random_rotation(rng);
    const std::vector<double> rest = random_coefficients(rng, 15);
    double rotated[15];
    rotate_sh_rest(r, 3, rest.data(), rotated);
    const int start[3] = {0, 3, 8}, side[3] = {3, 5, 7};
    for (int band = 0; band < 3; ++band)
      EXPECT_NEAR(band_energy(rotated + start[band], side[band]),
                  band_energy(rest.data() + start[band], side[band]), 1e-13)
          << "band " << band + 1;
    // Each band matrix is orthogonal.
    const ShRotation rot = sh_rotation(r, 3);
    const double* bands[3] = {rot.band1, rot.band2, rot.band3};
    for (int band = 0; band < 3; ++band) {
      const int n = side[band];
      for (int i = 0; i < n; ++i)
        for (int j = 0; j < n; ++j) {
          double sum = 0.0;
          for (int k = 0; k < n; ++k)
            sum += bands[band][k * n + i] * bands[band][k * n + j];
          EXPECT_NEAR(sum, i == j ? 1.0 : 0.0, 1e-14);
        }
    }
  }
}

TEST(ShRotation, QuarterTurnAboutZMovesXLobeToY) {
  // R: x -> y, y -> -x, so f'(d) = f(R^T d) = f(d_y, -d_x, d_z): f = -C1 x (rest 0, 0, 1)
  // becomes -C1 y (rest 1, 0, 0); f = -C1 y becomes C1 x (rest 0, 0, -1); C1 z stays.
  const Mat3 r = rodrigues(vec3(0, 0, 1), 0.5 * kPi);
  const double along_x[3] = {0, 0, 1}, along_y[3] = {1, 0, 0}, along_z[3] = {0, 1, 0};
  double out[3];
  rotate_sh_rest(r, 1, along_x, out);
  EXPECT_NEAR(out[0], 1.0, 1e-15);
  EXPECT_NEAR(out[1], 0.0, 1e-15);
  EXPECT_NEAR(out[2], 0.0, 1e-15);
  rotate_sh_rest(r, 1, along_y, out);
  EXPECT_NEAR(out[0], 0.0, 1e-15);
  EXPECT_NEAR(out[1], 0.0, 1e-15);
  EXPECT_NEAR(out[2], -1.0, 1e-15);
  rotate_sh_rest(r, 1, along_z, out);
  EXPECT_NEAR(out[0], 0.0, 1e-15);
  EXPECT_NEAR(out[1], 1.0, 1e-15);
  EXPECT_NEAR(out[2], 0.0, 1e-15);
  // Band 2 about z by 90 degrees: xy -> (y)(-x) = -xy, xx - yy -> yy - xx.
  double band2_in[8] = {0, 0, 0, 1, 0, 0, 0, 1}, band2_out[8];
  rotate_sh_rest(r, 2, band2_in, band2_out);
  EXPECT_NEAR(band2_out[3], -1.0, 1e-15);
  EXPECT_NEAR(band2_out[7], -1.0, 1e-15);
  for (int j : {4, 5, 6})
    EXPECT_NEAR(band2_out[j], 0.0, 1e-15);
}

TEST(ShRotation, RgbLayoutAndBatchMatchPerChannelAndReportRate) {
  std::mt19937_64 rng(24);
  const int degree = 3, per_channel = sh_rest_count(degree), stride = 3 * per_channel;
  const std::size_t count = 200000;
  std::vector<Mat3> rotations(count);
  for (Mat3& r : rotations)
    r = random_rotation(rng);
  const std::vector<double> original = random_coefficients(rng, int(count) * stride);

  // Per Gaussian, per channel, out of place: the reference.
  std::vector<double> expected(original.size());
  for (std::size_t g = 0; g < count; g += 997)
    for (int c = 0; c < 3; ++c)
      rotate_sh_rest(rotations[g], degree, &original[g * stride + c * per_channel],
                     &expected[g * stride + c * per_channel]);

  // Best of three runs each, timed for the report only (no assertion on speed).
  std::vector<double> serial, batch;
  double serial_s = 1e300, batch_s = 1e300;
  for (int run = 0; run < 3; ++run) {
    serial = original;
    const auto t0 = std::chrono::steady_clock::now();
    for (std::size_t g = 0; g < count; ++g)
      rotate_sh_rest_rgb(rotations[g], degree, &serial[g * stride]);
    const auto t1 = std::chrono::steady_clock::now();
    batch = original;
    const auto t2 = std::chrono::steady_clock::now();
    rotate_sh_rest_all(degree, count, rotations.data(), batch.data());
    const auto t3 = std::chrono::steady_clock::now();
    serial_s = std::min(serial_s, std::chrono::duration<double>(t1 - t0).count());
    batch_s = std::min(batch_s, std::chrono::duration<double>(t3 - t2).count());
  }

  for (std::size_t g = 0; g < count; g += 997)
    for (int j = 0; j < stride; ++j) {
      EXPECT_EQ(serial[g * stride + j], expected[g * stride + j]);
      EXPECT_EQ(batch[g * stride + j], expected[g * stride + j]);
    }
  std::printf("SH rotation, degree 3, 3 channels: %.3g Gaussians/s on one thread, %.3g Gaussians/s with %d "
              "host threads\n",
              count / serial_s, count / batch_s, Kokkos::DefaultHostExecutionSpace::concurrency());
}

} // namespace

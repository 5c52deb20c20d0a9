#include "kernels/constitutive.hpp"
#include <cmath>
#include <gtest/gtest.h>
#include <random>

using namespace ipg;

namespace {

Mat3 random_deformation(std::mt19937& rng, double amplitude) {
  std::uniform_real_distribution<double> u(-amplitude, amplitude);
  Mat3 f = identity_mat3();
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b)
      f(a, b) += u(rng);
  return f;
}

template <class Model> void check_stress_is_energy_gradient() {
  std::mt19937 rng(11);
  const double mu = 3.0e5, lambda = 7.0e5, eps = 1e-6;
  for (int trial = 0; trial < 20; ++trial) {
    const Mat3 f = random_deformation(rng, 0.3);
    ASSERT_GT(determinant(f), 0.1);
    const Mat3 p = Model::first_piola(f, mu, lambda);
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) {
        Mat3 fp = f, fm = f;
        fp(a, b) += eps;
        fm(a, b) -= eps;
        const double fd = (Model::energy(fp, mu, lambda) - Model::energy(fm, mu, lambda)) / (2 * eps);
        EXPECT_NEAR(p(a, b), fd, 1e-6 * (mu + lambda)) << "component " << a << b;
      }
  }
}

template <class Model> void check_differential_against_fd() {
  std::mt19937 rng(13);
  const double mu = 3.0e5, lambda = 7.0e5, eps = 1e-6;
  double worst = 0;
  for (int trial = 0; trial < 20; ++trial) {
    const Mat3 f = random_deformation(rng, 0.3);
    const Mat3 df = random_deformation(rng, 1.0) - identity_mat3();
    const Mat3 exact = Model::first_piola_differential(f, df, mu, lambda);
    const Mat3 fd = (1.0 / (2 * eps)) *
                    (Model::first_piola(f + eps * df, mu, lambda) - Model::first_piola(f - eps * df, mu, lambda));
    const double err = std::sqrt(ddot(exact - fd, exact - fd)) / std::sqrt(ddot(fd, fd));
    worst = std::max(worst, err);
  }
  EXPECT_LT(worst, 1e-6);
}

// The explicit P2G's closed-form Kirchhoff stress is P F^T, for stretched, sheared and
// strongly compressed F (the fixed corotated one also through the SVD fallback of an
// inverted F).
template <class Model> void check_kirchhoff_is_first_piola_times_ft(bool inverted_too) {
  std::mt19937 rng(17);
  const double mu = 3.0e5, lambda = 7.0e5;
  for (double amplitude : {1e-4, 0.3, 0.9})
    for (int trial = 0; trial < 50; ++trial) {
      Mat3 f = random_deformation(rng, amplitude);
      if (trial % 5 == 0) f = f * diagonal_mat3(vec3(3.0, 1.0, 0.1));
      if (!(determinant(f) > 0) && !inverted_too) continue;
      const Mat3 expected = Model::first_piola(f, mu, lambda) * transpose(f);
      const Mat3 diff = Model::kirchhoff(f, mu, lambda) - expected;
      EXPECT_LE(std::sqrt(ddot(diff, diff)), 1e-12 * (std::sqrt(ddot(expected, expected)) + mu))
          << "amplitude " << amplitude << " det " << determinant(f);
    }
}

// The implicit residual's fused stress and energy equal the separate ones (the fixed
// corotated energy from |F - R|^2 instead of an SVD), inverted F included.
template <class Model> void check_fused_stress_and_energy(bool inverted_too) {
  std::mt19937 rng(19);
  const double mu = 3.0e5, lambda = 7.0e5;
  int inverted = 0;
  for (double amplitude : {1e-4, 0.3, 0.9})
    for (int trial = 0; trial < 50; ++trial) {
      Mat3 f = random_deformation(rng, amplitude);
      if (trial % 5 == 0) f = f * diagonal_mat3(vec3(3.0, 1.0, 0.1));
      if (!(determinant(f) > 0) && !inverted_too) continue;
      inverted += determinant(f) <= 0;
      double energy = -1;
      const Mat3 p = Model::first_piola_and_energy(f, mu, lambda, energy);
      const double expected = Model::energy(f, mu, lambda);
      EXPECT_NEAR(energy, expected, 1e-10 * (std::abs(expected) + mu)) << "det " << determinant(f);
      const Mat3 diff = p - Model::first_piola(f, mu, lambda);
      EXPECT_EQ(ddot(diff, diff), 0.0);
    }
  if (inverted_too) {
    EXPECT_GT(inverted, 0); // the SVD fallback was exercised
  }
}

} // namespace

TEST(Constitutive, FusedStressAndEnergyMatchSeparate) {
  check_fused_stress_and_energy<FixedCorotated>(true);
  check_fused_stress_and_energy<NeoHookean>(false);
}

TEST(Constitutive, KirchhoffIsFirstPiolaTimesFTransposed) {
  check_kirchhoff_is_first_piola_times_ft<FixedCorotated>(true);
  check_kirchhoff_is_first_piola_times_ft<NeoHookean>(false);
}

TEST(Constitutive, FixedCorotatedStressIsEnergyGradient) {
  check_stress_is_energy_gradient<FixedCorotated>();
}
TEST(Constitutive, NeoHookeanStressIsEnergyGradient) {
  check_stress_is_energy_gradient<NeoHookean>();
}
TEST(Constitutive, FixedCorotatedDifferentialMatchesFiniteDifferences) {
  check_differential_against_fd<FixedCorotated>();
}
TEST(Constitutive, NeoHookeanDifferentialMatchesFiniteDifferences) {
  check_differential_against_fd<NeoHookean>();
}

TEST(Constitutive, StressFreeAtRestAndUnderRotation) {
  const double mu = 1e5, lambda = 2e5, c = std::cos(0.7), s = std::sin(0.7);
  Mat3 r = identity_mat3();
  r(0, 0) = c;
  r(0, 1) = -s;
  r(1, 0) = s;
  r(1, 1) = c;
  for (const Mat3& f : {identity_mat3(), r}) {
    const Mat3 p1 = FixedCorotated::first_piola(f, mu, lambda), p2 = NeoHookean::first_piola(f, mu, lambda);
    EXPECT_LT(std::sqrt(ddot(p1, p1)), 1e-9 * mu);
    EXPECT_LT(std::sqrt(ddot(p2, p2)), 1e-9 * mu);
  }
}

// The Newton polar rotation fixed-corotated stress uses equals the SVD's U V^T, from
// small strains to stretches of 5x and near-degenerate F, and declines inverted F.
TEST(Constitutive, NewtonPolarRotationIsThePolarFactor) {
  std::mt19937 rng(5);
  int declined = 0, compared = 0;
  for (double amplitude : {1e-6, 1e-2, 0.3, 0.9, 2.0})
    for (int trial = 0; trial < 200; ++trial) {
      Mat3 f = random_deformation(rng, amplitude);
      if (trial % 10 == 0) f = f * diagonal_mat3(vec3(5.0, 1.0, 0.2)); // strongly anisotropic
      Mat3 u, v, r = zero_mat3(); // r is set only when the iteration converges
      Vec3 sigma;
      svd3(f, u, sigma, v);
      const bool done = newton_polar_rotation(f, r);
      if (determinant(f) <= 0) {
        EXPECT_FALSE(done);
        ++declined;
        continue;
      }
      if (!done) { // only near-singular F may fall back
        EXPECT_LT(sigma[2], 1e-6 * sigma[0]);
        continue;
      }
      // The definition: R orthogonal with det +1, S = R^T F symmetric positive definite.
      const Mat3 rtr = transpose(r) * r - identity_mat3(), s = transpose(r) * f;
      const Mat3 asym = s - transpose(s);
      EXPECT_LT(std::sqrt(ddot(rtr, rtr)), 1e-13);
      EXPECT_NEAR(determinant(r), 1.0, 1e-13);
      EXPECT_LT(std::sqrt(ddot(asym, asym)), 1e-13 * std::sqrt(ddot(f, f))) << "amplitude " << amplitude;
      EXPECT_GT(trace(s), 0);
      // And the SVD's rotation where that is accurate (its error grows with cond^2).
      const Mat3 diff = r - u * transpose(v);
      if (sigma[0] < 100 * sigma[2]) {
        EXPECT_LT(std::sqrt(ddot(diff, diff)), 1e-10) << "amplitude " << amplitude;
      }
      ++compared;
    }
  EXPECT_GT(compared, 700);
  EXPECT_GT(declined, 10);
}

TEST(Constitutive, SvdReconstructsInvertedDeformation) {
  std::mt19937 rng(5);
  for (int trial = 0; trial < 50; ++trial) {
    Mat3 f = random_deformation(rng, 1.0);
    if (trial % 2) f = (-1.0) * f; // inverted
    Mat3 u, v;
    Vec3 sigma;
    svd3(f, u, sigma, v);
    const Mat3 back = u * diagonal_mat3(sigma) * transpose(v);
    EXPECT_LT(std::sqrt(ddot(back - f, back - f)), 1e-10);
    EXPECT_NEAR(determinant(u), 1.0, 1e-10);
    EXPECT_NEAR(determinant(v), 1.0, 1e-10);
    EXPECT_GE(sigma[0], sigma[1]);
    EXPECT_GE(sigma[1], std::abs(sigma[2]) - 1e-12);
  }
}

TEST(Constitutive, TangentIsSymmetricAndProjectionMakesItPositive) {
  std::mt19937 rng(17);
  const Mat3 f = random_deformation(rng, 0.6);
  double a[9][9];
  stress_tangent<FixedCorotated>(f, 1e5, 4e5, a);
  // The tangent reproduces the differential.
  const Mat3 df = random_deformation(rng, 1.0) - identity_mat3();
  const Mat3 dp = FixedCorotated::first_piola_differential(f, df, 1e5, 4e5);
  for (int ij = 0; ij < 9; ++ij) {
    double s = 0;
    for (int kl = 0; kl < 9; ++kl)
      s += a[ij][kl] * df.m[kl / 3][kl % 3];
    EXPECT_NEAR(s, dp.m[ij / 3][ij % 3], 1e-6 * 5e5);
  }
  project_positive_definite(a);
  for (int trial = 0; trial < 100; ++trial) {
    double z[9], q = 0;
    std::normal_distribution<double> n(0, 1);
    for (double& zi : z)
      zi = n(rng);
    for (int i = 0; i < 9; ++i)
      for (int j = 0; j < 9; ++j)
        q += z[i] * a[i][j] * z[j];
    EXPECT_GE(q, -1e-8 * 5e5);
  }
}

// The closed-form eigensystem gives the exact tangent (eigenvalues kept) and the
// same PD projection as Jacobi rotations of the 9x9 (eigenvalues clamped), also for
// inverted, degenerate and repeated-singular-value deformations.
TEST(Constitutive, FixedCorotatedEigensystemMatchesTangentAndProjection) {
  std::mt19937 rng(23);
  const double mu = 1e5, lambda = 4e5, scale = 2 * mu + 3 * lambda;
  std::vector<Mat3> cases = {identity_mat3(), diagonal_mat3(vec3(1.2, 1.2, 0.7)),
                             diagonal_mat3(vec3(0.5, 0.5, 0.5))};
  for (int trial = 0; trial < 60; ++trial) {
    Mat3 f = random_deformation(rng, trial < 30 ? 0.3 : 0.9);
    if (trial % 5 == 0) f = (-1.0) * f; // inverted
    cases.push_back(f);
  }
  double worst_exact = 0, worst_projected = 0;
  int clamped_cases = 0;
  for (const Mat3& f : cases) {
    double exact[9][9], from_modes[9][9], projected[9][9], projected_modes[9][9];
    stress_tangent<FixedCorotated>(f, mu, lambda, exact);
    FixedCorotated::eigensystem_tangent(f, mu, lambda, false, from_modes);
    for (int a = 0; a < 9; ++a)
      for (int b = 0; b < 9; ++b)
        projected[a][b] = exact[a][b];
    project_positive_definite(projected);
    projected_stress_tangent<FixedCorotated>(f, mu, lambda, projected_modes);
    bool clamped = false;
    for (int a = 0; a < 9; ++a)
      for (int b = 0; b < 9; ++b) {
        worst_exact = std::max(worst_exact, std::abs(exact[a][b] - from_modes[a][b]) / scale);
        worst_projected = std::max(worst_projected, std::abs(projected[a][b] - projected_modes[a][b]) / scale);
        clamped = clamped || std::abs(projected[a][b] - exact[a][b]) > 1e-6 * scale;
      }
    clamped_cases += clamped;
  }
  EXPECT_LT(worst_exact, 1e-9);
  EXPECT_LT(worst_projected, 1e-8);
  EXPECT_GT(clamped_cases, 10); // the projection was exercised, not only the identity
}

// The elastoplastic laws of kernels/plasticity.hpp at one material point: stresses
// against energies, tangents against finite differences, return maps against their
// yield surfaces, and a uniaxial test of metal.
#include "kernels/plasticity.hpp"
#include <cmath>
#include <gtest/gtest.h>
#include <random>

using namespace ipg;

namespace {

constexpr double kMu = 3.0e5, kLambda = 7.0e5, kDt = 1e-3;

Mat3 random_rotation(std::mt19937& rng) {
  std::normal_distribution<double> n(0, 1);
  Mat3 u, v;
  Vec3 s;
  Mat3 a;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      a(i, j) = n(rng);
  svd3(a, u, s, v);
  return u;
}

// F = R1 diag(s) R2^T with the given singular values.
Mat3 deformation(std::mt19937& rng, const Vec3& s) {
  return random_rotation(rng) * diagonal_mat3(s) * transpose(random_rotation(rng));
}

Vec3 random_stretches(std::mt19937& rng, double amplitude) {
  std::uniform_real_distribution<double> u(-amplitude, amplitude);
  return vec3(1 + u(rng), 1 + u(rng), 1 + u(rng));
}

PlasticPointState point(double state = 0) {
  return PlasticPointState{kMu, kLambda, state};
}

PlasticParameters metal(double yield = 2e3) {
  PlasticParameters q;
  q.yield_stress = yield;
  return q;
}

PlasticParameters sand(double friction_angle_degrees = 30) {
  PlasticParameters q;
  const double s = std::sin(friction_angle_degrees * M_PI / 180);
  q.friction_alpha = std::sqrt(2.0 / 3.0) * 2 * s / (3 - s);
  return q;
}

template <class Law> double energy_of(const Mat3& f, const PlasticParameters& q, const PlasticPointState& m) {
  Mat3 u, v;
  Vec3 s;
  svd3(f, u, s, v);
  return Law::energy(s, q, m);
}

// Worst relative error of the tangent's product against central differences of the
// trial stress, over random deformations and directions.
template <class Law> double tangent_error(const PlasticParameters& q, double amplitude, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1, 1);
  double worst = 0;
  for (int trial = 0; trial < 30; ++trial) {
    const Mat3 f = deformation(rng, random_stretches(rng, amplitude));
    Mat3 df;
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b)
        df(a, b) = u(rng);
    double tangent[9][9];
    plastic_tangent<Law>(f, q, point(), kDt, false, tangent);
    Mat3 product;
    for (int r = 0; r < 9; ++r) {
      double sum = 0;
      for (int c = 0; c < 9; ++c)
        sum += tangent[r][c] * df.m[c / 3][c % 3];
      product.m[r / 3][r % 3] = sum;
    }
    const double eps = 1e-7;
    const Mat3 fd = (1.0 / (2 * eps)) * (plastic_first_piola<Law>(f + eps * df, q, point(), kDt) -
                                         plastic_first_piola<Law>(f - eps * df, q, point(), kDt));
    const double scale = std::sqrt(ddot(fd, fd)) + 1e-6 * (kMu + kLambda);
    worst = std::max(worst, std::sqrt(ddot(product - fd, product - fd)) / scale);
  }
  return worst;
}

double von_mises_stress(const Vec3& tau) {
  const double mean = (tau[0] + tau[1] + tau[2]) / 3;
  const Vec3 dev = vec3(tau[0] - mean, tau[1] - mean, tau[2] - mean);
  return std::sqrt(1.5 * dot(dev, dev));
}

} // namespace

// In the elastic range the trial stress is the energy's gradient (StVK-Hencky for
// metal and sand, fixed corotated for snow, the J-based pressure for fluid).
TEST(Plasticity, ElasticRangeStressIsEnergyGradient) {
  std::mt19937 rng(5);
  PlasticParameters snow;
  snow.critical_compression = snow.critical_stretch = 0.5; // wide: no clamping here
  auto check = [&](auto law_tag, const PlasticParameters& q, auto make_stretches) {
    using Law = decltype(law_tag);
    for (int trial = 0; trial < 10; ++trial) {
      const Mat3 f = deformation(rng, make_stretches());
      const Mat3 p = plastic_first_piola<Law>(f, q, point(), kDt);
      for (int a = 0; a < 3; ++a)
        for (int b = 0; b < 3; ++b) {
          const double eps = 1e-7;
          Mat3 fp = f, fm = f;
          fp(a, b) += eps;
          fm(a, b) -= eps;
          const double fd = (energy_of<Law>(fp, q, point()) - energy_of<Law>(fm, q, point())) / (2 * eps);
          EXPECT_NEAR(p(a, b), fd, 1e-6 * (kMu + kLambda)) << "component " << a << b;
        }
    }
  };
  auto random = [&] { return random_stretches(rng, 0.2); };
  check(VonMisesHencky{}, metal(1e9), random);
  check(SnowStomakhin{}, snow, random);
  // Sand in the elastic range: a compressed state inside the cone.
  check(DruckerPragerHencky{}, sand(), [] { return vec3(0.9, 0.91, 0.92); });
  // Fluid: P = K (J - 1) cof F for any F.
  const Mat3 f = deformation(rng, vec3(1.1, 0.9, 0.95));
  const double bulk = kLambda + 2 * kMu / 3, j = determinant(f);
  const Mat3 expected = (bulk * (j - 1)) * cofactor(f);
  const Mat3 p = plastic_first_piola<WeaklyCompressibleFluid>(f, PlasticParameters{}, point(), kDt);
  EXPECT_LT(std::sqrt(ddot(p - expected, p - expected)), 1e-8 * std::sqrt(ddot(expected, expected)));
}

// The consistent tangent through each return map against central differences, in
// the plastic range (flow at every trial) and the elastic one.
TEST(Plasticity, ConsistentTangentMatchesFiniteDifferences) {
  PlasticParameters foam = metal(1e3);
  foam.viscosity = 50;
  PlasticParameters plasticine = metal(3e3);
  plasticine.softening = 1e4;
  plasticine.damage = true;
  PlasticParameters hardening = metal(2e3);
  hardening.hardening_xi = 0.05;
  PlasticParameters snow;
  snow.snow_hardening = 10;
  PlasticParameters cohesive = sand();
  cohesive.cohesion = 5e3;
  const double elastic_metal = tangent_error<VonMisesHencky>(metal(1e9), 0.2, 1);
  const double flowing_metal = tangent_error<VonMisesHencky>(metal(2e3), 0.2, 2);
  const double hardening_metal = tangent_error<VonMisesHencky>(hardening, 0.2, 3);
  const double viscous_foam = tangent_error<VonMisesHencky>(foam, 0.2, 4);
  const double softening_plasticine = tangent_error<VonMisesHencky>(plasticine, 0.2, 5);
  const double flowing_sand = tangent_error<DruckerPragerHencky>(sand(), 0.2, 6);
  const double cohesive_sand = tangent_error<DruckerPragerHencky>(cohesive, 0.2, 7);
  const double clamped_snow = tangent_error<SnowStomakhin>(snow, 0.2, 8);
  const double fluid = tangent_error<WeaklyCompressibleFluid>(PlasticParameters{}, 0.2, 9);
  std::printf("tangent errors: metal %.1e / %.1e / %.1e, foam %.1e, plasticine %.1e, sand %.1e / %.1e, "
              "snow %.1e, fluid %.1e\n",
              elastic_metal, flowing_metal, hardening_metal, viscous_foam, softening_plasticine, flowing_sand,
              cohesive_sand, clamped_snow, fluid);
  for (double e : {elastic_metal, flowing_metal, hardening_metal, viscous_foam, softening_plasticine, flowing_sand,
                   cohesive_sand, clamped_snow, fluid})
    EXPECT_LT(e, 1e-5);
}

// The von Mises return map lands on the (hardened) yield surface, keeps the volume
// and is idempotent; viscosity leaves an overstress that shrinks with dt / eta.
TEST(Plasticity, VonMisesReturnLandsOnYieldSurfaceAndKeepsVolume) {
  std::mt19937 rng(21);
  PlasticParameters hardening = metal(2e3);
  hardening.hardening_xi = 0.1;
  for (const PlasticParameters& q : {metal(2e3), hardening}) {
    for (int trial = 0; trial < 20; ++trial) {
      const Vec3 s = random_stretches(rng, 0.1);
      double state = 0;
      const Vec3 s_e = VonMisesHencky::return_map(s, q, point(), kDt, state);
      const PlasticPointState after = point(state);
      ASSERT_GT(state, 0) << "every trial here is beyond yield";
      const double sigma_y = VonMisesHencky::yield_stress(q, kMu, state);
      EXPECT_NEAR(von_mises_stress(VonMisesHencky::kirchhoff(s_e, q, after)), sigma_y, 1e-9 * sigma_y);
      EXPECT_NEAR(s_e[0] * s_e[1] * s_e[2], s[0] * s[1] * s[2], 1e-12); // J2 flow keeps the volume
      double again = state;
      const Vec3 twice = VonMisesHencky::return_map(s_e, q, after, kDt, again);
      for (int i = 0; i < 3; ++i)
        EXPECT_NEAR(twice[i], s_e[i], 1e-9);
      EXPECT_NEAR(again, state, 1e-9 * state + 1e-15);
    }
  }
  PlasticParameters foam = metal(2e3);
  const Vec3 s = vec3(1.05, 0.97, 0.98);
  double overstress[2];
  for (int k = 0; k < 2; ++k) {
    foam.viscosity = k == 0 ? 1.0 : 10.0;
    double state = 0;
    const Vec3 s_e = VonMisesHencky::return_map(s, foam, point(), kDt, state);
    overstress[k] = von_mises_stress(VonMisesHencky::kirchhoff(s_e, foam, point(state))) - 2e3;
    EXPECT_GT(overstress[k], 0);
  }
  EXPECT_GT(overstress[1], 5 * overstress[0]);
}

// Drucker-Prager: tension goes to the apex, compression outside the cone onto it at
// constant volume, states inside stay.
TEST(Plasticity, DruckerPragerProjectsTensionToApexAndKeepsTheCone) {
  const PlasticParameters q = sand();
  PlasticParameters no_correction = q;
  no_correction.volume_correction = false;
  double state = 0;
  const Vec3 apex = DruckerPragerHencky::return_map(vec3(1.05, 1.02, 0.99), no_correction, point(), kDt, state);
  for (int i = 0; i < 3; ++i)
    EXPECT_NEAR(apex[i], 1.0, 1e-14);
  EXPECT_EQ(state, 0.0);
  // With the volume correction the lost volume is remembered ...
  double lost = 0;
  DruckerPragerHencky::return_map(vec3(1.05, 1.02, 0.99), q, point(), kDt, lost);
  EXPECT_NEAR(lost, std::log(1.05 * 1.02 * 0.99), 1e-12);
  // ... and spent first when the sand is compressed again: no pressure until then.
  double partly = lost;
  const Vec3 loose = DruckerPragerHencky::return_map(vec3(0.99, 0.99, 0.99), q, point(lost), kDt, partly);
  EXPECT_NEAR(partly, lost + 3 * std::log(0.99), 1e-12);
  EXPECT_NEAR(loose[0] * loose[1] * loose[2], 1.0, 1e-12); // stress-free
  double spent = lost;
  const Vec3 packed = DruckerPragerHencky::return_map(vec3(0.97, 0.97, 0.97), q, point(lost), kDt, spent);
  EXPECT_NEAR(spent, 0.0, 1e-12);
  EXPECT_NEAR(std::log(packed[0] * packed[1] * packed[2]), 3 * std::log(0.97) + lost, 1e-12);

  std::mt19937 rng(4);
  int projected = 0, inside = 0;
  for (int trial = 0; trial < 200; ++trial) {
    const Vec3 s = random_stretches(rng, 0.05);
    const Vec3 e = hencky_strain(s);
    if (e[0] + e[1] + e[2] > -1e-3) continue; // compression only
    double st = 0;
    const Vec3 s_e = DruckerPragerHencky::return_map(s, no_correction, point(), kDt, st);
    const Vec3 r = hencky_strain(s_e);
    const double trace = r[0] + r[1] + r[2], mean = trace / 3;
    const Vec3 dev = vec3(r[0] - mean, r[1] - mean, r[2] - mean);
    const double cone = std::sqrt(dot(dev, dev)) + (3 * kLambda + 2 * kMu) / (2 * kMu) * q.friction_alpha * trace;
    EXPECT_LE(cone, 1e-12);
    EXPECT_NEAR(trace, e[0] + e[1] + e[2], 1e-12);
    const bool moved = std::fabs(s_e[0] - s[0]) + std::fabs(s_e[1] - s[1]) + std::fabs(s_e[2] - s[2]) > 1e-12;
    if (moved) {
      ++projected;
      EXPECT_NEAR(cone, 0.0, 1e-12); // on the cone
    } else {
      ++inside;
    }
  }
  EXPECT_GT(projected, 10);
  EXPECT_GT(inside, 10);
}

// Snow: F_E's stretches clamped, J_P takes the rest; fluid: F_E keeps only the volume.
TEST(Plasticity, SnowClampsStretchesAndFluidKeepsOnlyVolume) {
  PlasticParameters q;
  double log_jp = 0.1;
  const Vec3 s = vec3(1.2, 0.8, 1.001);
  const Vec3 s_e = SnowStomakhin::return_map(s, q, point(log_jp), kDt, log_jp);
  EXPECT_DOUBLE_EQ(s_e[0], 1 + q.critical_stretch);
  EXPECT_DOUBLE_EQ(s_e[1], 1 - q.critical_compression);
  EXPECT_DOUBLE_EQ(s_e[2], 1.001);
  EXPECT_NEAR(log_jp, 0.1 + std::log(s[0] * s[1] * s[2]) - std::log(s_e[0] * s_e[1] * s_e[2]), 1e-14);
  q.snow_hardening = 10;
  // Compacted snow (J_P < 1) is stiffer.
  const Vec3 loose = SnowStomakhin::kirchhoff(vec3(1.005, 1, 1), q, point(0.0));
  const Vec3 packed = SnowStomakhin::kirchhoff(vec3(1.005, 1, 1), q, point(std::log(0.9)));
  EXPECT_NEAR(packed[0] / loose[0], std::exp(10 * 0.1), 1e-9);

  double unused = 0;
  const Vec3 fluid = WeaklyCompressibleFluid::return_map(vec3(1.3, 0.8, 0.9), q, point(), kDt, unused);
  for (int i = 0; i < 3; ++i)
    EXPECT_NEAR(fluid[i], std::cbrt(1.3 * 0.8 * 0.9), 1e-14);
}

// A metal bar stretched along x with stress-free sides: elastic with Young's modulus
// up to the yield stress, then (perfectly plastic) the axial stress stays at it.
TEST(Plasticity, UniaxialMetalYieldsAtYieldStress) {
  const double E = 2e6, nu = 0.3, yield = 1e4;
  const double mu = E / (2 * (1 + nu)), lambda = E * nu / ((1 + nu) * (1 - 2 * nu));
  const PlasticParameters q = metal(yield);
  Vec3 elastic = vec3(1, 1, 1); // F_E, principal (the bar stays axis-aligned)
  double state = 0, first_yield_stress = -1, last_axial = 0;
  const double increment = 5e-5;
  for (int step = 0; step < 300; ++step) {
    // Lateral stretch (both sides) making the lateral stress vanish: bisection.
    auto returned = [&](double lateral, double& next_state) {
      const Vec3 trial = vec3(elastic[0] * (1 + increment), elastic[1] * lateral, elastic[2] * lateral);
      return VonMisesHencky::return_map(trial, q, PlasticPointState{mu, lambda, state}, kDt, next_state);
    };
    double lo = 0.99, hi = 1.01, next = state;
    for (int it = 0; it < 80; ++it) {
      const double mid = 0.5 * (lo + hi);
      const Vec3 tau = VonMisesHencky::kirchhoff(returned(mid, next), q, PlasticPointState{mu, lambda, next});
      (tau[1] > 0 ? hi : lo) = mid;
    }
    elastic = returned(0.5 * (lo + hi), next);
    const bool yielded = next > state;
    state = next;
    const double axial = VonMisesHencky::kirchhoff(elastic, q, PlasticPointState{mu, lambda, state})[0];
    if (yielded && first_yield_stress < 0) first_yield_stress = last_axial;
    last_axial = axial;
    if (!yielded) { // elastic: the axial stress is E times the axial log strain
      EXPECT_NEAR(axial, E * std::log(elastic[0]), 1e-6 * E * std::log(elastic[0]));
    }
  }
  ASSERT_GT(first_yield_stress, 0) << "the bar never yielded";
  std::printf("uniaxial: last elastic stress %.4g, plateau %.4g, yield_stress %.4g\n", first_yield_stress,
              last_axial, yield);
  EXPECT_NEAR(last_axial, yield, 0.02 * yield);
  EXPECT_GT(first_yield_stress, 0.95 * yield);
  EXPECT_LE(first_yield_stress, yield * (1 + 1e-9));
}

// The projected tangent is positive semi-definite for every law.
TEST(Plasticity, ProjectedTangentIsPositiveSemiDefinite) {
  std::mt19937 rng(17);
  std::normal_distribution<double> n(0, 1);
  auto min_quadratic_form = [&](auto law_tag, const PlasticParameters& q) {
    using Law = decltype(law_tag);
    double worst = 0;
    for (int trial = 0; trial < 20; ++trial) {
      const Mat3 f = deformation(rng, random_stretches(rng, 0.3));
      double a[9][9];
      plastic_tangent<Law>(f, q, point(), kDt, true, a);
      for (int k = 0; k < 20; ++k) {
        double x[9], norm = 0, form = 0;
        for (double& xi : x) {
          xi = n(rng);
          norm += xi * xi;
        }
        for (int i = 0; i < 9; ++i)
          for (int j = 0; j < 9; ++j)
            form += x[i] * a[i][j] * x[j];
        worst = std::min(worst, form / norm / (kMu + kLambda));
      }
    }
    return worst;
  };
  EXPECT_GE(min_quadratic_form(VonMisesHencky{}, metal()), -1e-12);
  EXPECT_GE(min_quadratic_form(DruckerPragerHencky{}, sand()), -1e-12);
  EXPECT_GE(min_quadratic_form(SnowStomakhin{}, PlasticParameters{}), -1e-12);
  EXPECT_GE(min_quadratic_form(WeaklyCompressibleFluid{}, PlasticParameters{}), -1e-12);
}

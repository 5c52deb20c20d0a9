// Synthetic 3DGS models (core/model_generator.hpp): exact counts, determinism, bounds,
// flat surface-oriented Gaussians, outward normals, floaters, SH layout, colours,
// surface coverage, the plant's fit to PhysGaussian's ficus scene, and a lossless
// round trip through the PLY writer and reader.
#include "core/gaussian_math.hpp"
#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <unistd.h>

#include "core/gaussian_ply.hpp"
#include "core/model_generator.hpp"

namespace fs = std::filesystem;
using namespace ipg;

namespace {

using V3 = std::array<double, 3>;

const std::array<SyntheticShape, 4> all_shapes{SyntheticShape::Plant, SyntheticShape::Loaf, SyntheticShape::Box,
                                               SyntheticShape::Sphere};

double dot(const V3& a, const V3& b) {
  return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}
double sigmoid(double x) {
  return 1.0 / (1.0 + std::exp(-x));
}

// The rotation matrix's columns of a (not necessarily unit) quaternion w x y z.
std::array<V3, 3> rotation_columns(const std::array<double, 4>& q) {
  const double n = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
  const double w = q[0] / n, x = q[1] / n, y = q[2] / n, z = q[3] / n;
  return {V3{1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)},
          V3{2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x)},
          V3{2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)}};
}

std::size_t smallest_axis(const V3& log_scale) {
  return static_cast<std::size_t>(std::min_element(log_scale.begin(), log_scale.end()) - log_scale.begin());
}

V3 colour_of(const GaussianModel& m, std::size_t g) {
  return {0.5 + kShC0 * m.f_dc[g][0], 0.5 + kShC0 * m.f_dc[g][1], 0.5 + kShC0 * m.f_dc[g][2]};
}

// PhysGaussian's normalisation of the Gaussians kept by an opacity threshold: centre of
// their bounding box to (1, 1, 1), largest extent to 1.
struct Normalisation {
  V3 centre{};
  double extent = 0;
  V3 size{};
  V3 apply(const V3& p) const {
    return {(p[0] - centre[0]) / extent + 1, (p[1] - centre[1]) / extent + 1, (p[2] - centre[2]) / extent + 1};
  }
};
Normalisation normalisation(const GaussianModel& m, double opacity_threshold) {
  V3 lo{1e300, 1e300, 1e300}, hi{-1e300, -1e300, -1e300};
  for (std::size_t g = 0; g < m.count; ++g) {
    if (sigmoid(m.opacity_logit[g]) <= opacity_threshold) continue;
    for (std::size_t a = 0; a < 3; ++a) {
      lo[a] = std::min(lo[a], m.position[g][a]);
      hi[a] = std::max(hi[a], m.position[g][a]);
    }
  }
  Normalisation n;
  for (std::size_t a = 0; a < 3; ++a) {
    n.centre[a] = 0.5 * (lo[a] + hi[a]);
    n.size[a] = hi[a] - lo[a];
    n.extent = std::max(n.extent, n.size[a]);
  }
  return n;
}

// A deterministic, well-spread set of unit directions (Fibonacci sphere).
std::vector<V3> fibonacci_directions(int n) {
  std::vector<V3> out;
  const double golden = 2.39996322972865332;
  for (int i = 0; i < n; ++i) {
    const double z = 1.0 - (2.0 * i + 1.0) / n;
    const double r = std::sqrt(1.0 - z * z);
    out.push_back({r * std::cos(golden * i), r * std::sin(golden * i), z});
  }
  return out;
}

// The smallest squared tangential Mahalanobis distance from p to an opaque Gaussian's
// footprint (its two large axes; the flat one ignored).
double footprint_distance2(const GaussianModel& m, const V3& p) {
  double best = 1e300;
  for (std::size_t g = 0; g < m.count; ++g) {
    if (m.opacity_logit[g] < 0) continue;
    const V3 d{p[0] - m.position[g][0], p[1] - m.position[g][1], p[2] - m.position[g][2]};
    if (dot(d, d) > 0.01) continue; // far away: not the nearest footprint
    const auto col = rotation_columns(m.rotation[g]);
    const std::size_t flat = smallest_axis(m.log_scale[g]);
    double q = 0;
    for (std::size_t k = 0; k < 3; ++k) {
      if (k == flat) continue;
      const double s = std::exp(m.log_scale[g][k]);
      q += dot(d, col[k]) * dot(d, col[k]) / (s * s);
    }
    best = std::min(best, q);
  }
  return best;
}

class TempDir {
public:
  TempDir() : path_(fs::temp_directory_path() / ("ipg_model_generator_" + std::to_string(::getpid()))) {
    fs::remove_all(path_);
    fs::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  const fs::path& path() const { return path_; }

private:
  fs::path path_;
};

} // namespace

TEST(ModelGenerator, ShapeNamesParseAndRoundTrip) {
  for (SyntheticShape s : all_shapes)
    EXPECT_EQ(parse_synthetic_shape(synthetic_shape_name(s)), s);
  EXPECT_EQ(parse_synthetic_shape("plant"), SyntheticShape::Plant);
  EXPECT_EQ(parse_synthetic_shape("loaf"), SyntheticShape::Loaf);
  EXPECT_EQ(parse_synthetic_shape("box"), SyntheticShape::Box);
  EXPECT_EQ(parse_synthetic_shape("sphere"), SyntheticShape::Sphere);
  EXPECT_THROW(parse_synthetic_shape("ficus"), std::invalid_argument);
  EXPECT_THROW(parse_synthetic_shape("Plant"), std::invalid_argument);
  EXPECT_THROW(parse_synthetic_shape(""), std::invalid_argument);
}

TEST(ModelGenerator, CountsAreExact) {
  for (SyntheticShape s : all_shapes)
    for (std::size_t n : {std::size_t(0), std::size_t(1), std::size_t(7), std::size_t(999), std::size_t(12345)}) {
      SCOPED_TRACE(synthetic_shape_name(s) + " n=" + std::to_string(n));
      std::vector<SyntheticPart> parts;
      const GaussianModel m = generate_model(s, n, 1, 3, &parts);
      EXPECT_EQ(m.count, n);
      EXPECT_EQ(m.position.size(), n);
      EXPECT_EQ(m.normal.size(), n);
      EXPECT_EQ(m.f_dc.size(), n);
      EXPECT_EQ(m.f_rest.size(), n * 9);
      EXPECT_EQ(m.opacity_logit.size(), n);
      EXPECT_EQ(m.log_scale.size(), n);
      EXPECT_EQ(m.rotation.size(), n);
      EXPECT_EQ(parts.size(), n);
      EXPECT_TRUE(m.extra_properties.empty());
      EXPECT_TRUE(m.extra_values.empty());
      EXPECT_TRUE(m.layout.empty());
    }
}

TEST(ModelGenerator, DeterministicPerSeed) {
  for (SyntheticShape s : all_shapes) {
    SCOPED_TRACE(synthetic_shape_name(s));
    const GaussianModel a = generate_model(s, 3000, 2, 42);
    const GaussianModel b = generate_model(s, 3000, 2, 42);
    const GaussianModel c = generate_model(s, 3000, 2, 43);
    EXPECT_EQ(a.position, b.position);
    EXPECT_EQ(a.normal, b.normal);
    EXPECT_EQ(a.f_dc, b.f_dc);
    EXPECT_EQ(a.f_rest, b.f_rest);
    EXPECT_EQ(a.opacity_logit, b.opacity_logit);
    EXPECT_EQ(a.log_scale, b.log_scale);
    EXPECT_EQ(a.rotation, b.rotation);
    EXPECT_NE(a.position, c.position);
    EXPECT_NE(a.opacity_logit, c.opacity_logit);
  }
}

TEST(ModelGenerator, FiniteAndInsideDocumentedBounds) {
  for (SyntheticShape s : all_shapes)
    for (unsigned seed : {1u, 2u, 3u}) {
      SCOPED_TRACE(synthetic_shape_name(s) + " seed " + std::to_string(seed));
      const GaussianModel m = generate_model(s, 20000, 3, seed);
      const SyntheticBounds b = synthetic_bounds(s);
      std::size_t outside = 0, non_finite = 0;
      V3 lo{1e300, 1e300, 1e300}, hi{-1e300, -1e300, -1e300};
      for (std::size_t g = 0; g < m.count; ++g) {
        for (std::size_t a = 0; a < 3; ++a) {
          const double x = m.position[g][a];
          if (!std::isfinite(x) || !std::isfinite(m.normal[g][a]) || !std::isfinite(m.f_dc[g][a]) ||
              !std::isfinite(m.log_scale[g][a]))
            ++non_finite;
          if (x < b.lower[a] - 1e-12 || x > b.upper[a] + 1e-12) ++outside;
          lo[a] = std::min(lo[a], x);
          hi[a] = std::max(hi[a], x);
        }
        if (!std::isfinite(m.opacity_logit[g])) ++non_finite;
        for (double q : m.rotation[g])
          if (!std::isfinite(q)) ++non_finite;
      }
      for (double r : m.f_rest)
        if (!std::isfinite(r)) ++non_finite;
      EXPECT_EQ(non_finite, 0u);
      EXPECT_EQ(outside, 0u);
      // The bounds are tight: the shape reaches near each of them (the plant's crown
      // top and sides vary with the seed).
      const double slack = s == SyntheticShape::Plant ? 0.2 : 0.01;
      for (std::size_t a = 0; a < 3; ++a) {
        EXPECT_LT(lo[a], b.lower[a] + slack) << "axis " << a;
        EXPECT_GT(hi[a], b.upper[a] - slack) << "axis " << a;
      }
      // Roughly unit size, centred near the origin.
      for (std::size_t a = 0; a < 3; ++a)
        EXPECT_LT(std::abs(0.5 * (lo[a] + hi[a])), 0.1) << "axis " << a;
    }
}

TEST(ModelGenerator, FlatGaussiansAlongTheSurface) {
  for (SyntheticShape s : all_shapes) {
    SCOPED_TRACE(synthetic_shape_name(s));
    const GaussianModel m = generate_model(s, 8000, 0, 7);
    std::size_t zero_quaternion = 0, not_unit = 0, misaligned = 0, not_flat = 0;
    for (std::size_t g = 0; g < m.count; ++g) {
      const auto& q = m.rotation[g];
      const double qn = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
      if (!(qn > 0.1)) {
        ++zero_quaternion;
        continue;
      }
      if (std::abs(std::sqrt(dot(m.normal[g], m.normal[g])) - 1.0) > 1e-9) ++not_unit;
      // The flat axis (smallest scale) is the stored surface normal.
      const std::size_t flat = smallest_axis(m.log_scale[g]);
      const auto col = rotation_columns(q);
      if (std::abs(dot(col[flat], m.normal[g])) < 0.9999) ++misaligned;
      for (std::size_t k = 0; k < 3; ++k)
        if (k != flat && m.log_scale[g][k] - m.log_scale[g][flat] < std::log(5.0)) ++not_flat;
    }
    EXPECT_EQ(zero_quaternion, 0u);
    EXPECT_EQ(not_unit, 0u);
    EXPECT_EQ(misaligned, 0u);
    EXPECT_EQ(not_flat, 0u);
  }
}

TEST(ModelGenerator, ClosedShapesHaveOutwardNormals) {
  for (SyntheticShape s : {SyntheticShape::Sphere, SyntheticShape::Box, SyntheticShape::Loaf}) {
    SCOPED_TRACE(synthetic_shape_name(s));
    const GaussianModel m = generate_model(s, 10000, 0, 11);
    std::size_t inward = 0;
    for (std::size_t g = 0; g < m.count; ++g)
      if (!(dot(m.normal[g], m.position[g]) > 0)) ++inward; // the centre is the origin
    EXPECT_EQ(inward, 0u);
  }
  // The sphere's Gaussians lie on it (floaters just inside), the box's on its faces.
  const GaussianModel sphere = generate_model(SyntheticShape::Sphere, 5000, 0, 11);
  for (std::size_t g = 0; g < sphere.count; ++g) {
    const double r = std::sqrt(dot(sphere.position[g], sphere.position[g]));
    if (sphere.opacity_logit[g] > synthetic_floater_logit)
      ASSERT_NEAR(r, 0.5, 1e-12);
    else
      ASSERT_TRUE(r < 0.5 && r > 0.45) << r;
  }
  const GaussianModel box = generate_model(SyntheticShape::Box, 5000, 0, 11);
  const V3 half{0.5, 0.4, 0.3};
  for (std::size_t g = 0; g < box.count; ++g) {
    if (box.opacity_logit[g] <= synthetic_floater_logit) continue;
    int on_faces = 0;
    for (std::size_t a = 0; a < 3; ++a)
      if (std::abs(std::abs(box.position[g][a]) - half[a]) < 1e-12) ++on_faces;
    ASSERT_GE(on_faces, 1) << "Gaussian " << g;
  }
}

TEST(ModelGenerator, MostlyOpaqueWithAFewFloaters) {
  for (SyntheticShape s : all_shapes) {
    SCOPED_TRACE(synthetic_shape_name(s));
    const std::size_t n = 10000;
    const GaussianModel m = generate_model(s, n, 0, 5);
    std::size_t floaters = 0, opaque = 0, other = 0;
    double opacity_sum = 0;
    for (double logit : m.opacity_logit) {
      const double o = sigmoid(logit);
      if (logit < synthetic_floater_logit && o < 0.01)
        ++floaters;
      else if (o > 0.5)
        ++opaque;
      else
        ++other;
      if (o > 0.5) opacity_sum += o;
    }
    EXPECT_EQ(floaters, static_cast<std::size_t>(std::floor(synthetic_floater_fraction * n)));
    EXPECT_EQ(other, 0u);
    EXPECT_EQ(floaters + opaque, n);
    EXPECT_GT(opacity_sum / static_cast<double>(opaque), 0.9); // mostly high
    // The scene file's threshold (0.02) drops exactly the floaters.
    std::size_t kept = 0;
    for (double logit : m.opacity_logit)
      if (sigmoid(logit) > 0.02) ++kept;
    EXPECT_EQ(kept, opaque);
  }
}

TEST(ModelGenerator, ShDegreeGivesRestCoefficients) {
  for (int degree = 0; degree <= 3; ++degree) {
    SCOPED_TRACE("degree " + std::to_string(degree));
    const GaussianModel m = generate_model(SyntheticShape::Loaf, 500, degree, 9);
    const int expected_rest[] = {0, 9, 24, 45};
    EXPECT_EQ(m.sh_degree, degree);
    EXPECT_EQ(m.rest_per_gaussian(), expected_rest[degree]);
    ASSERT_EQ(m.f_rest.size(), 500u * static_cast<std::size_t>(expected_rest[degree]));
    double sum_abs = 0, max_abs = 0;
    for (double r : m.f_rest) {
      sum_abs += std::abs(r);
      max_abs = std::max(max_abs, std::abs(r));
    }
    if (degree > 0) {
      EXPECT_GT(sum_abs / static_cast<double>(m.f_rest.size()), 0.005); // present
      EXPECT_LT(max_abs, 0.5);                                          // small next to f_dc
    }
  }
  EXPECT_THROW(generate_model(SyntheticShape::Box, 10, 4, 1), std::invalid_argument);
  EXPECT_THROW(generate_model(SyntheticShape::Box, 10, -1, 1), std::invalid_argument);
}

TEST(ModelGenerator, PlausibleColours) {
  std::vector<SyntheticPart> parts;
  const GaussianModel plant = generate_model(SyntheticShape::Plant, 20000, 0, 1, &parts);
  std::array<V3, 8> sum{};
  std::array<std::size_t, 8> count{};
  for (std::size_t g = 0; g < plant.count; ++g) {
    const V3 c = colour_of(plant, g);
    for (std::size_t a = 0; a < 3; ++a) {
      ASSERT_GT(c[a], 0.0);
      ASSERT_LT(c[a], 1.0);
    }
    const auto p = static_cast<std::size_t>(parts[g]);
    for (std::size_t a = 0; a < 3; ++a)
      sum[p][a] += c[a];
    ++count[p];
  }
  auto mean = [&](SyntheticPart part) {
    const auto p = static_cast<std::size_t>(part);
    EXPECT_GT(count[p], 0u) << synthetic_part_name(part);
    const double k = 1.0 / static_cast<double>(std::max<std::size_t>(count[p], 1));
    return V3{sum[p][0] * k, sum[p][1] * k, sum[p][2] * k};
  };
  const V3 pot = mean(SyntheticPart::Pot), trunk = mean(SyntheticPart::Trunk), leaf = mean(SyntheticPart::Leaf),
           soil = mean(SyntheticPart::Soil);
  EXPECT_TRUE(pot[0] > 0.5 && pot[0] > pot[1] + 0.2 && pot[1] > pot[2]) << "terracotta";
  EXPECT_TRUE(trunk[0] > trunk[1] && trunk[1] > trunk[2] && trunk[0] < 0.6) << "brown";
  EXPECT_TRUE(leaf[1] > leaf[0] + 0.1 && leaf[1] > leaf[2] + 0.2) << "green";
  EXPECT_LT(soil[0] + soil[1] + soil[2], pot[0] + pot[1] + pot[2]) << "soil darker than the pot";

  const GaussianModel loaf = generate_model(SyntheticShape::Loaf, 5000, 0, 1);
  V3 crust{};
  for (std::size_t g = 0; g < loaf.count; ++g)
    for (std::size_t a = 0; a < 3; ++a)
      crust[a] += colour_of(loaf, g)[a] / static_cast<double>(loaf.count);
  EXPECT_TRUE(crust[0] > crust[1] + 0.15 && crust[1] > crust[2] + 0.1) << "crust brown";

  // Box and sphere: a pattern, not one colour.
  for (SyntheticShape s : {SyntheticShape::Box, SyntheticShape::Sphere}) {
    const GaussianModel m = generate_model(s, 5000, 0, 1);
    double var = 0;
    V3 avg{};
    for (std::size_t g = 0; g < m.count; ++g)
      for (std::size_t a = 0; a < 3; ++a)
        avg[a] += colour_of(m, g)[a] / static_cast<double>(m.count);
    for (std::size_t g = 0; g < m.count; ++g)
      for (std::size_t a = 0; a < 3; ++a)
        var += std::pow(colour_of(m, g)[a] - avg[a], 2) / static_cast<double>(m.count);
    EXPECT_GT(var, 0.05) << synthetic_shape_name(s);
  }
}

TEST(ModelGenerator, SurfacesAreCovered) {
  // Every point of the sphere and the box lies within two standard deviations
  // of an opaque Gaussian's footprint: no holes for a renderer or a particle filler.
  const GaussianModel sphere = generate_model(SyntheticShape::Sphere, 4000, 0, 21);
  double worst = 0;
  for (const V3& d : fibonacci_directions(1500))
    worst = std::max(worst, footprint_distance2(sphere, V3{0.5 * d[0], 0.5 * d[1], 0.5 * d[2]}));
  EXPECT_LT(std::sqrt(worst), 2.0) << "sphere";

  const GaussianModel box = generate_model(SyntheticShape::Box, 4000, 0, 21);
  const V3 half{0.5, 0.4, 0.3};
  worst = 0;
  for (const V3& d : fibonacci_directions(1500)) {
    // The box surface point along d.
    double t = 1e300;
    for (std::size_t a = 0; a < 3; ++a)
      if (std::abs(d[a]) > 1e-12) t = std::min(t, half[a] / std::abs(d[a]));
    worst = std::max(worst, footprint_distance2(box, V3{t * d[0], t * d[1], t * d[2]}));
  }
  EXPECT_LT(std::sqrt(worst), 2.0) << "box";
}

TEST(ModelGenerator, PlantFitsTheFicusScene) {
  // The scene's numbers: its fixed cuboid and the lighter crown material's box.
  std::ifstream file(std::string(IPG_SOURCE_DIR) + "/scenes/ficus_physgaussian.json");
  ASSERT_TRUE(file) << "scenes/ficus_physgaussian.json";
  const nlohmann::json scene = nlohmann::json::parse(file);
  const double threshold = scene.at("opacity_threshold").get<double>();
  nlohmann::json cuboid;
  for (const auto& bc : scene.at("boundary_conditions"))
    if (bc.at("type") == "cuboid") cuboid = bc;
  ASSERT_FALSE(cuboid.is_null());
  const auto c_point = cuboid.at("point").get<V3>(), c_size = cuboid.at("size").get<V3>();
  const auto crown_box = scene.at("additional_material_params").at(0);
  const auto m_point = crown_box.at("point").get<V3>(), m_size = crown_box.at("size").get<V3>();

  for (unsigned seed : {1u, 2u, 3u, 4u}) {
    SCOPED_TRACE("seed " + std::to_string(seed));
    std::vector<SyntheticPart> parts;
    const GaussianModel m = generate_model(SyntheticShape::Plant, 30000, 0, seed, &parts);
    const Normalisation norm = normalisation(m, threshold);
    // Height is the largest extent; the crown narrower than it.
    EXPECT_EQ(norm.extent, norm.size[2]);
    EXPECT_LT(std::max(norm.size[0], norm.size[1]), 0.75 * norm.size[2]);

    std::size_t pot_outside = 0, pot_count = 0, crown = 0, crown_high = 0, crown_in_box = 0, trunk = 0;
    double pot_top = -1e300, crown_low = 1e300;
    for (std::size_t g = 0; g < m.count; ++g) {
      if (sigmoid(m.opacity_logit[g]) <= threshold) continue;
      const V3 p = norm.apply(m.position[g]);
      switch (parts[g]) {
      case SyntheticPart::Pot:
      case SyntheticPart::Soil:
        ++pot_count;
        for (std::size_t a = 0; a < 3; ++a)
          if (std::abs(p[a] - c_point[a]) >= c_size[a]) ++pot_outside;
        pot_top = std::max(pot_top, p[2]);
        break;
      case SyntheticPart::Leaf:
      case SyntheticPart::Branch: {
        ++crown;
        if (p[2] > 1.0) ++crown_high;
        bool inside = true;
        for (std::size_t a = 0; a < 3; ++a)
          inside = inside && std::abs(p[a] - m_point[a]) <= m_size[a];
        if (inside) ++crown_in_box;
        crown_low = std::min(crown_low, p[2]);
        break;
      }
      case SyntheticPart::Trunk:
        ++trunk;
        // Thin: within 0.05 of the vertical through the pot's centre.
        EXPECT_LT(std::hypot(m.position[g][0], m.position[g][1]), 0.05);
        break;
      default:
        ADD_FAILURE() << "unexpected part " << synthetic_part_name(parts[g]);
      }
    }
    EXPECT_GT(pot_count, 0u);
    EXPECT_GT(trunk, 0u);
    EXPECT_EQ(pot_outside, 0u) << "the pot must be inside the fixed cuboid";
    // The pot is the bottom ~25 % (normalised z from 0.5) and does not reach far above
    // the cuboid's top.
    EXPECT_LT(pot_top, 0.5 + 0.26);
    EXPECT_GT(pot_top, 0.5 + 0.18);
    ASSERT_GT(crown, m.count / 2);
    EXPECT_GE(static_cast<double>(crown_high) / crown, 0.9) << "the crown above z = 1";
    EXPECT_GE(static_cast<double>(crown_in_box) / crown, 0.9) << "the crown in the lighter material's box";
    // Over roughly the upper 55 % of the height.
    EXPECT_LT(crown_low, 1.02);
    EXPECT_GT(crown_low, 0.9);
  }
}

TEST(ModelGenerator, RoundTripThroughPly) {
  TempDir dir;
  for (SyntheticShape s : all_shapes)
    for (PlyFormat format : {PlyFormat::BinaryLittleEndian, PlyFormat::BinaryBigEndian, PlyFormat::Ascii}) {
      const int degree = s == SyntheticShape::Plant  ? 3
                         : s == SyntheticShape::Loaf ? 2
                         : s == SyntheticShape::Box  ? 1
                                                     : 0;
      SCOPED_TRACE(synthetic_shape_name(s) + " format " + std::to_string(static_cast<int>(format)));
      const GaussianModel m = generate_model(s, 1500, degree, 17);
      const std::string path = (dir.path() / (synthetic_shape_name(s) + ".ply")).string();
      write_gaussian_ply(path, m, format);
      const GaussianModel r = read_gaussian_ply(path);
      ASSERT_EQ(r.count, m.count);
      ASSERT_EQ(r.sh_degree, m.sh_degree);
      ASSERT_EQ(r.normal.size(), m.count);
      ASSERT_EQ(r.f_rest.size(), m.f_rest.size());
      EXPECT_TRUE(r.extra_properties.empty());
      // Written as float: every value comes back as its float rounding, exactly.
      auto f = [](double v) { return static_cast<double>(static_cast<float>(v)); };
      std::size_t differ = 0;
      for (std::size_t g = 0; g < m.count; ++g) {
        for (std::size_t a = 0; a < 3; ++a) {
          differ += r.position[g][a] != f(m.position[g][a]);
          differ += r.normal[g][a] != f(m.normal[g][a]);
          differ += r.f_dc[g][a] != f(m.f_dc[g][a]);
          differ += r.log_scale[g][a] != f(m.log_scale[g][a]);
        }
        for (std::size_t a = 0; a < 4; ++a)
          differ += r.rotation[g][a] != f(m.rotation[g][a]);
        differ += r.opacity_logit[g] != f(m.opacity_logit[g]);
      }
      for (std::size_t i = 0; i < m.f_rest.size(); ++i)
        differ += r.f_rest[i] != f(m.f_rest[i]);
      EXPECT_EQ(differ, 0u);
      // And the read model writes back to the same bytes.
      const std::string again = (dir.path() / "again.ply").string();
      write_gaussian_ply(again, r, format);
      std::ifstream a(path, std::ios::binary), b(again, std::ios::binary);
      const std::string bytes_a((std::istreambuf_iterator<char>(a)), std::istreambuf_iterator<char>());
      const std::string bytes_b((std::istreambuf_iterator<char>(b)), std::istreambuf_iterator<char>());
      EXPECT_EQ(bytes_a, bytes_b);
    }
}

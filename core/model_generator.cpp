#include "core/model_generator.hpp"
#include "core/gaussian_math.hpp"

#include <algorithm>
#include <cmath>
#include <functional>
#include <stdexcept>
#include <utility>

namespace ipg {

namespace {

using V3 = std::array<double, 3>;
constexpr double pi = 3.14159265358979323846;

V3 operator+(const V3& a, const V3& b) {
  return {a[0] + b[0], a[1] + b[1], a[2] + b[2]};
}
V3 operator-(const V3& a, const V3& b) {
  return {a[0] - b[0], a[1] - b[1], a[2] - b[2]};
}
V3 operator*(double s, const V3& a) {
  return {s * a[0], s * a[1], s * a[2]};
}
double dot(const V3& a, const V3& b) {
  return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}
V3 cross(const V3& a, const V3& b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}
double norm(const V3& a) {
  return std::sqrt(dot(a, a));
}
V3 normalized(const V3& a) {
  const double n = norm(a);
  return n > 0 ? (1.0 / n) * a : V3{0, 0, 1};
}
// A unit vector perpendicular to the unit vector n.
V3 perpendicular(const V3& n) {
  const V3 e = std::abs(n[0]) < 0.9 ? V3{1, 0, 0} : V3{0, 1, 0};
  return normalized(e - dot(e, n) * n);
}
double frac(double x) {
  return x - std::floor(x);
}
double clamp01(double x) {
  return std::min(1.0, std::max(0.0, x));
}
V3 mix(const V3& a, const V3& b, double t) {
  return (1.0 - t) * a + t * b;
}

// splitmix64: small, fast, and the same sequence everywhere; the distributions below
// are our own so that no standard-library distribution's implementation matters.
class Rng {
public:
  explicit Rng(std::uint64_t seed) : state_(seed) {}
  std::uint64_t next() {
    std::uint64_t z = (state_ += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  }
  double uniform() { return static_cast<double>(next() >> 11) * 0x1.0p-53; } // [0, 1)
  double uniform(double a, double b) { return a + (b - a) * uniform(); }
  std::size_t below(std::size_t n) { return static_cast<std::size_t>(uniform() * static_cast<double>(n)); }
  // Zero mean, unit variance, on [-sqrt(6), sqrt(6)]: cheap for the many SH terms.
  double triangular() { return 2.449489742783178 * (uniform() + uniform() - 1.0); }
  double normal() { // Box-Muller; the pair's second value is kept for the next call
    if (has_spare_) {
      has_spare_ = false;
      return spare_;
    }
    const double u1 = 1.0 - uniform(); // (0, 1]
    const double u2 = uniform();
    const double r = std::sqrt(-2.0 * std::log(u1));
    spare_ = r * std::sin(2.0 * pi * u2);
    has_spare_ = true;
    return r * std::cos(2.0 * pi * u2);
  }

private:
  std::uint64_t state_;
  double spare_ = 0;
  bool has_spare_ = false;
};

// The R2 low-discrepancy sequence (plastic-number rotations) with a random offset and
// a small random jitter: points spread evenly like a trained model's Gaussians, but
// not on a visible lattice.
class EvenPoints {
public:
  EvenPoints(std::size_t n, Rng& rng)
      : rng_(rng), o1_(rng.uniform()), o2_(rng.uniform()),
        jitter_(0.3 / std::sqrt(static_cast<double>(std::max<std::size_t>(n, 1)))) {}
  std::array<double, 2> next() {
    constexpr double g = 1.32471795724474602596;
    const double k = static_cast<double>(k_++);
    return {frac(o1_ + k / g + jitter_ * (rng_.uniform() - 0.5)),
            frac(o2_ + k / (g * g) + jitter_ * (rng_.uniform() - 0.5))};
  }

private:
  Rng& rng_;
  double o1_, o2_, jitter_;
  std::size_t k_ = 0;
};

// Area-uniform sampling of a parametric surface map(u, v), (u, v) in [0, 1]^2: the
// area of each cell of an nu x nv grid, then inverse CDFs (rows, then the cells of a
// row) that map points uniform in the unit square to points uniform in area.
class SurfaceSampler {
public:
  SurfaceSampler(const std::function<V3(double, double)>& map, int nu, int nv)
      : nu_(nu), nv_(nv), row_cdf_(static_cast<std::size_t>(nv) + 1, 0.0),
        cell_cdf_(static_cast<std::size_t>(nv) * static_cast<std::size_t>(nu + 1), 0.0) {
    std::vector<V3> corner(static_cast<std::size_t>(nu + 1) * static_cast<std::size_t>(nv + 1));
    for (int j = 0; j <= nv; ++j)
      for (int i = 0; i <= nu; ++i)
        corner[static_cast<std::size_t>(j) * static_cast<std::size_t>(nu + 1) + static_cast<std::size_t>(i)] =
            map(static_cast<double>(i) / nu, static_cast<double>(j) / nv);
    auto at = [&](int i, int j) {
      return corner[static_cast<std::size_t>(j) * static_cast<std::size_t>(nu + 1) + static_cast<std::size_t>(i)];
    };
    for (int j = 0; j < nv; ++j) {
      double* row = &cell_cdf_[static_cast<std::size_t>(j) * static_cast<std::size_t>(nu + 1)];
      for (int i = 0; i < nu; ++i) {
        // A quadrilateral's area from its diagonals (exact when planar).
        const double area = 0.5 * norm(cross(at(i + 1, j + 1) - at(i, j), at(i, j + 1) - at(i + 1, j)));
        row[i + 1] = row[i] + area;
      }
      row_cdf_[static_cast<std::size_t>(j) + 1] = row_cdf_[static_cast<std::size_t>(j)] + row[nu];
    }
  }

  double area() const { return row_cdf_.back(); }

  // (a, b) uniform in [0, 1)^2 -> (u, v) uniform in area.
  std::array<double, 2> map(double a, double b) const {
    double fb = 0;
    const std::size_t j = invert(row_cdf_.data(), static_cast<std::size_t>(nv_), b, fb);
    double fa = 0;
    const std::size_t i =
        invert(&cell_cdf_[j * static_cast<std::size_t>(nu_ + 1)], static_cast<std::size_t>(nu_), a, fa);
    return {(static_cast<double>(i) + fa) / nu_, (static_cast<double>(j) + fb) / nv_};
  }

private:
  // The bin of a cumulative table cdf[0..n] holding t * cdf[n], and the position in it.
  static std::size_t invert(const double* cdf, std::size_t n, double t, double& within) {
    const double target = t * cdf[n];
    std::size_t k = static_cast<std::size_t>(std::upper_bound(cdf, cdf + n + 1, target) - cdf);
    k = std::min(std::max<std::size_t>(k, 1), n) - 1;
    const double width = cdf[k + 1] - cdf[k];
    within = width > 0 ? clamp01((target - cdf[k]) / width) : 0.5;
    return k;
  }

  int nu_, nv_;
  std::vector<double> row_cdf_;
  std::vector<double> cell_cdf_;
};

// Splits `total` over `weights` in proportion (largest remainders), exactly.
std::vector<std::size_t> split_count(std::size_t total, const std::vector<double>& weights) {
  double sum = 0;
  for (double w : weights)
    sum += w;
  std::vector<std::size_t> out(weights.size(), 0);
  if (weights.empty() || sum <= 0) return out;
  std::vector<std::pair<double, std::size_t>> remainder;
  std::size_t given = 0;
  for (std::size_t i = 0; i < weights.size(); ++i) {
    const double exact = static_cast<double>(total) * weights[i] / sum;
    out[i] = static_cast<std::size_t>(std::floor(exact));
    given += out[i];
    remainder.emplace_back(-(exact - std::floor(exact)), i); // largest first, then lowest index
  }
  std::sort(remainder.begin(), remainder.end());
  for (std::size_t k = 0; given < total; ++k, ++given)
    ++out[remainder[k % remainder.size()].second];
  return out;
}

// Rotation matrix (columns c0 c1 c2) to a unit quaternion (w, x, y, z).
std::array<double, 4> quaternion_from_columns(const V3& c0, const V3& c1, const V3& c2) {
  // m[row][col]
  const double m00 = c0[0], m10 = c0[1], m20 = c0[2];
  const double m01 = c1[0], m11 = c1[1], m21 = c1[2];
  const double m02 = c2[0], m12 = c2[1], m22 = c2[2];
  const double trace = m00 + m11 + m22;
  std::array<double, 4> q{};
  if (trace > 0) {
    const double s = 2.0 * std::sqrt(1.0 + trace);
    q = {0.25 * s, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s};
  } else if (m00 > m11 && m00 > m22) {
    const double s = 2.0 * std::sqrt(1.0 + m00 - m11 - m22);
    q = {(m21 - m12) / s, 0.25 * s, (m01 + m10) / s, (m02 + m20) / s};
  } else if (m11 > m22) {
    const double s = 2.0 * std::sqrt(1.0 + m11 - m00 - m22);
    q = {(m02 - m20) / s, (m01 + m10) / s, 0.25 * s, (m12 + m21) / s};
  } else {
    const double s = 2.0 * std::sqrt(1.0 + m22 - m00 - m11);
    q = {(m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, 0.25 * s};
  }
  return q;
}

// Appends Gaussians to a model sized for all of them.
class Emitter {
public:
  Emitter(GaussianModel& model, std::vector<SyntheticPart>* parts, Rng& rng)
      : model_(model), parts_(parts), rng_(rng) {
    // Coefficient j (1..15) is in band floor(sqrt(j)).
    for (int j = 1; j < 16; ++j)
      rest_sigma_[static_cast<std::size_t>(j)] = 0.05 / (j < 4 ? 1 : j < 9 ? 2 : 3);
  }

  // A flat Gaussian at p on a surface with unit normal n, where the sampling spacing
  // is `spacing`, of colour `rgb` (0..1).
  void add(const V3& p, const V3& n, double spacing, const V3& rgb, SyntheticPart part) {
    const std::size_t g = next_++;
    model_.position[g] = p;
    model_.normal[g] = n;

    // Tangential standard deviations about 0.7 x the spacing (neighbours overlap at
    // about one sigma, so the surface is covered), mildly anisotropic (at most e^0.5); the normal one
    // a few percent of that.
    const double sigma = 0.7 * spacing * std::exp(0.15 * rng_.normal());
    const double aniso = std::min(0.5, std::max(-0.5, 0.2 * rng_.normal()));
    const double thin = sigma * rng_.uniform(0.03, 0.1);
    const double angle = rng_.uniform(0.0, 2.0 * pi);
    const V3 e1 = perpendicular(n);
    const V3 e2 = cross(n, e1);
    const V3 t1 = std::cos(angle) * e1 + std::sin(angle) * e2;
    const V3 t2 = cross(n, t1);
    // The flat axis is any of the three (trained models have no preferred one); the
    // columns stay a right-handed cyclic order of (t1, t2, n).
    const int k = static_cast<int>(rng_.below(3));
    std::array<V3, 3> column{};
    std::array<double, 3> scale{};
    column[static_cast<std::size_t>(k)] = n;
    column[static_cast<std::size_t>((k + 1) % 3)] = t1;
    column[static_cast<std::size_t>((k + 2) % 3)] = t2;
    scale[static_cast<std::size_t>(k)] = thin;
    scale[static_cast<std::size_t>((k + 1) % 3)] = sigma * std::exp(aniso);
    scale[static_cast<std::size_t>((k + 2) % 3)] = sigma * std::exp(-aniso);
    for (int a = 0; a < 3; ++a)
      model_.log_scale[g][static_cast<std::size_t>(a)] = std::log(scale[static_cast<std::size_t>(a)]);
    // Trained quaternions are neither normalised nor sign-canonical.
    std::array<double, 4> q = quaternion_from_columns(column[0], column[1], column[2]);
    const double magnitude = rng_.uniform(0.6, 1.4) * (rng_.uniform() < 0.5 ? -1.0 : 1.0);
    for (double& c : q)
      c *= magnitude;
    model_.rotation[g] = q;

    for (int c = 0; c < 3; ++c) {
      const double value = std::min(0.98, std::max(0.02, rgb[static_cast<std::size_t>(c)] + 0.03 * rng_.normal()));
      model_.f_dc[g][static_cast<std::size_t>(c)] = (value - 0.5) / kShC0;
    }
    // View-dependent terms: small (standard deviation 0.05 / band), shrinking with the band.
    const int per_channel = model_.coefficients_per_channel();
    for (int c = 0; c < 3; ++c)
      for (int j = 1; j < per_channel; ++j)
        model_.rest(g, c, j) = rest_sigma_[static_cast<std::size_t>(j)] * rng_.triangular();
    // Opaque: sigmoid(logit) from about 0.6 to nearly 1.
    model_.opacity_logit[g] = std::min(9.0, std::max(0.5, 3.5 + 1.5 * rng_.normal()));
    if (parts_) (*parts_)[g] = part;
  }

  std::size_t emitted() const { return next_; }

private:
  GaussianModel& model_;
  std::vector<SyntheticPart>* parts_;
  Rng& rng_;
  std::size_t next_ = 0;
  std::array<double, 16> rest_sigma_{};
};

// Emits n Gaussians area-uniformly on a parametric surface; `at` gives the position,
// the outward normal and the colour at (u, v).
struct SurfacePoint {
  V3 position;
  V3 normal;
  V3 colour;
  SyntheticPart part;
};
void emit_surface(Emitter& out, Rng& rng, std::size_t n, const SurfaceSampler& sampler,
                  const std::function<SurfacePoint(double, double)>& at) {
  if (n == 0) return;
  const double spacing = std::sqrt(sampler.area() / static_cast<double>(n));
  EvenPoints points(n, rng);
  for (std::size_t i = 0; i < n; ++i) {
    const auto ab = points.next();
    const auto uv = sampler.map(ab[0], ab[1]);
    const SurfacePoint s = at(uv[0], uv[1]);
    out.add(s.position, s.normal, spacing, s.colour, s.part);
  }
}

// Same with a map whose (u, v) is already area-uniform (area given).
void emit_uniform(Emitter& out, Rng& rng, std::size_t n, double area,
                  const std::function<SurfacePoint(double, double)>& at) {
  if (n == 0) return;
  const double spacing = std::sqrt(area / static_cast<double>(n));
  EvenPoints points(n, rng);
  for (std::size_t i = 0; i < n; ++i) {
    const auto ab = points.next();
    const SurfacePoint s = at(ab[0], ab[1]);
    out.add(s.position, s.normal, spacing, s.colour, s.part);
  }
}

// --- Sphere -----------------------------------------------------------------------

constexpr double sphere_radius = 0.5;

void generate_sphere(Emitter& out, Rng& rng, std::size_t n) {
  const double area = 4.0 * pi * sphere_radius * sphere_radius;
  // A beach ball: six coloured gores, white polar caps.
  const std::array<V3, 6> gore{V3{0.85, 0.15, 0.12}, V3{0.95, 0.95, 0.92}, V3{0.15, 0.35, 0.80},
                               V3{0.95, 0.80, 0.15}, V3{0.95, 0.95, 0.92}, V3{0.15, 0.65, 0.30}};
  emit_uniform(out, rng, n, area, [&](double u, double v) {
    const double z = 1.0 - 2.0 * v; // uniform in z is uniform in area
    const double r = std::sqrt(std::max(0.0, 1.0 - z * z));
    const double phi = 2.0 * pi * u;
    const V3 dir{r * std::cos(phi), r * std::sin(phi), z};
    const V3 colour = std::abs(z) > 0.92 ? V3{0.95, 0.95, 0.92}
                                         : gore[std::min<std::size_t>(5, static_cast<std::size_t>(u * 6))];
    return SurfacePoint{sphere_radius * dir, dir, colour, SyntheticPart::Surface};
  });
}

// --- Box ----------------------------------------------------------------------------

constexpr V3 box_half{0.5, 0.4, 0.3};

void generate_box(Emitter& out, Rng& rng, std::size_t n) {
  // Faces +x -x +y -y +z -z; each a checkerboard of its colour and a lighter one.
  const std::array<V3, 6> base{V3{0.80, 0.20, 0.15}, V3{0.15, 0.70, 0.75}, V3{0.25, 0.65, 0.20},
                               V3{0.70, 0.25, 0.65}, V3{0.20, 0.30, 0.80}, V3{0.85, 0.75, 0.20}};
  std::vector<double> area(6);
  for (int f = 0; f < 6; ++f) {
    const int axis = f / 2;
    area[static_cast<std::size_t>(f)] = 4.0 * box_half[static_cast<std::size_t>((axis + 1) % 3)] *
                                        box_half[static_cast<std::size_t>((axis + 2) % 3)];
  }
  const std::vector<std::size_t> per_face = split_count(n, area);
  double total_area = 0;
  for (double a : area)
    total_area += a;
  const double cell = 0.1;
  for (int f = 0; f < 6; ++f) {
    const std::size_t axis = static_cast<std::size_t>(f / 2);
    const double sign = f % 2 == 0 ? 1.0 : -1.0;
    const std::size_t a1 = (axis + 1) % 3, a2 = (axis + 2) % 3;
    const std::size_t count = per_face[static_cast<std::size_t>(f)];
    if (count == 0) continue;
    // One spacing for the whole box (uniform density over the faces).
    const double spacing = std::sqrt(total_area / static_cast<double>(n));
    EvenPoints points(count, rng);
    for (std::size_t i = 0; i < count; ++i) {
      const auto ab = points.next();
      V3 p{};
      p[axis] = sign * box_half[axis];
      p[a1] = (2.0 * ab[0] - 1.0) * box_half[a1];
      p[a2] = (2.0 * ab[1] - 1.0) * box_half[a2];
      V3 nrm{0, 0, 0};
      nrm[axis] = sign;
      const long checker = static_cast<long>(std::floor((p[a1] + 1.0) / cell)) +
                           static_cast<long>(std::floor((p[a2] + 1.0) / cell));
      const V3& b = base[static_cast<std::size_t>(f)];
      const V3 colour = checker % 2 == 0 ? b : mix(b, V3{1, 1, 1}, 0.55);
      out.add(p, nrm, spacing, colour, SyntheticPart::Surface);
    }
  }
}

// --- Loaf ---------------------------------------------------------------------------
// A superquadric star-shaped about the origin: F(p) = g^(t/r) + |z/c|^t = 1 with
// g = |x/a|^r + |y/b|^r; the footprint a rounded rectangle (r), the top domed (t, c
// above z = 0), the bottom flatter (its own t, c). F is homogeneous of degree t on
// each half, so the surface along a direction d is at d * F(d)^(-1/t), and the
// outward normal is grad F.

struct LoafShape {
  double a = 0.5, b = 0.26, r = 3.5;
  double c_top = 0.22, t_top = 2.2;
  double c_bottom = 0.1, t_bottom = 4.0;

  double g(const V3& p) const { return std::pow(std::abs(p[0] / a), r) + std::pow(std::abs(p[1] / b), r); }
  V3 surface(const V3& dir) const {
    const bool top = dir[2] >= 0;
    const double t = top ? t_top : t_bottom, c = top ? c_top : c_bottom;
    const double f = std::pow(g(dir), t / r) + std::pow(std::abs(dir[2] / c), t);
    return std::pow(f, -1.0 / t) * dir;
  }
  V3 normal(const V3& p) const {
    const bool top = p[2] >= 0;
    const double t = top ? t_top : t_bottom, c = top ? c_top : c_bottom;
    const double gp = std::max(g(p), 1e-300);
    const double k = t * std::pow(gp, t / r - 1.0);
    auto horizontal = [&](double x, double s) {
      return k * std::pow(std::abs(x / s), r - 1.0) * (x < 0 ? -1.0 : 1.0) / s;
    };
    const double dz = t * std::pow(std::abs(p[2] / c), t - 1.0) * (p[2] < 0 ? -1.0 : 1.0) / c;
    return normalized(V3{horizontal(p[0], a), horizontal(p[1], b), dz});
  }
};

V3 sphere_direction(double u, double v) {
  const double theta = pi * v, phi = 2.0 * pi * u;
  return {std::sin(theta) * std::cos(phi), std::sin(theta) * std::sin(phi), std::cos(theta)};
}

void generate_loaf(Emitter& out, Rng& rng, std::size_t n) {
  const LoafShape loaf;
  const SurfaceSampler sampler([&](double u, double v) { return loaf.surface(sphere_direction(u, v)); }, 256, 128);
  // Three diagonal scoring cuts across the top showing pale crumb.
  const V3 cut_dir = normalized(V3{0.5, 0.866, 0});
  emit_surface(out, rng, n, sampler, [&](double u, double v) {
    const V3 p = loaf.surface(sphere_direction(u, v));
    const V3 nrm = loaf.normal(p);
    V3 colour{};
    SyntheticPart part = SyntheticPart::Crust;
    if (p[2] >= 0) {
      const double h = std::pow(clamp01(p[2] / loaf.c_top), 1.5);
      colour = mix(V3{0.78, 0.52, 0.25}, V3{0.52, 0.29, 0.11}, h);
      for (int k = -1; k <= 1; ++k) {
        const V3 d = p - V3{0.28 * k, 0, 0};
        const double along = d[0] * cut_dir[0] + d[1] * cut_dir[1];
        const double across = std::abs(d[0] * cut_dir[1] - d[1] * cut_dir[0]);
        if (p[2] > 0.55 * loaf.c_top && std::abs(along) < 0.16 &&
            across < 0.018 * (1.0 - std::abs(along) / 0.16) + 0.004) {
          colour = V3{0.93, 0.84, 0.64};
          part = SyntheticPart::Cut;
        }
      }
    } else {
      colour = mix(V3{0.78, 0.52, 0.25}, V3{0.84, 0.66, 0.44}, clamp01(-p[2] / loaf.c_bottom));
    }
    return SurfacePoint{p, nrm, colour, part};
  });
}

// --- Plant ----------------------------------------------------------------------------
// A potted ficus. Model frame: pot bottom at z = -0.5, rim at -0.26 (about 24 % of the
// height), trunk to z = 0.40, nine branches leaving it between z = -0.01 and 0.33
// (lower ones flatter and longer), leaf clusters on their outer parts and at the
// trunk's top; the crown spans about z = -0.02 .. 0.5 (top up to ~0.58 for some seeds).

struct PlantShape {
  double z_bottom = -0.5, z_rim = -0.26;
  double r_bottom = 0.105, r_top = 0.14; // outer wall, a frustum
  double wall = 0.01;                    // wall thickness (inner wall inside it)
  double lip_height = 0.035, lip_out = 0.012;
  double z_soil = -0.28;
  double trunk_top = 0.40;

  double outer_radius(double z) const {
    return r_bottom + (r_top - r_bottom) * (z - z_bottom) / (z_rim - z_bottom);
  }
};

// A tube around a centreline c(s), s in [0, 1], of radius rad(s).
struct Tube {
  std::function<V3(double)> centre;
  std::function<double(double)> radius;

  V3 tangent(double s) const {
    const double h = 1e-4;
    const double s0 = std::max(0.0, s - h), s1 = std::min(1.0, s + h);
    return normalized(centre(s1) - centre(s0));
  }
  // Position and outward normal at (angle fraction u, s).
  std::pair<V3, V3> at(double u, double s) const {
    const V3 t = tangent(s);
    const V3 b1 = perpendicular(t);
    const V3 b2 = cross(t, b1);
    const double phi = 2.0 * pi * u;
    const V3 nrm = std::cos(phi) * b1 + std::sin(phi) * b2;
    return {centre(s) + radius(s) * nrm, nrm};
  }
};

struct Leaf {
  V3 base, dir, side, up; // up: the leaf's upper-side normal before curling
  double length, width, droop;
  V3 colour;
};

void generate_plant(Emitter& out, Rng& rng, std::size_t n) {
  const PlantShape pot;

  // Proportions of the count: pot (walls, lip, bottom) 14 %, soil 3 %, trunk 4 %,
  // branches 5 %, leaves 74 %.
  const std::vector<std::size_t> share = split_count(n, {0.14, 0.03, 0.04, 0.05, 0.74});
  const std::size_t n_pot = share[0], n_soil = share[1], n_trunk = share[2], n_branch = share[3],
                    n_leaf = share[4];

  // Pot: outer frustum wall, lip band, lip underside, rim top, inner wall, bottom: a
  // closed shell together with the soil disc. Pieces share n_pot by area.
  const double z_lip = pot.z_rim - pot.lip_height;
  const double r_lip = pot.r_top + pot.lip_out;
  const double r_inner_rim = pot.r_top - pot.wall;
  const double slope = (pot.r_top - pot.r_bottom) / (pot.z_rim - pot.z_bottom);
  const V3 terracotta{0.74, 0.39, 0.22};
  auto ring = [](double r, double phi, double z) { return V3{r * std::cos(phi), r * std::sin(phi), z}; };
  using Map = std::function<SurfacePoint(double, double)>;
  struct Piece {
    SurfaceSampler sampler;
    Map at;
  };
  std::vector<Piece> pieces;
  // outer wall z in [bottom, lip]
  pieces.push_back({SurfaceSampler(
                        [&](double u, double v) {
                          const double z = pot.z_bottom + v * (z_lip - pot.z_bottom);
                          return ring(pot.outer_radius(z), 2 * pi * u, z);
                        },
                        64, 16),
                    [&](double u, double v) {
                      const double z = pot.z_bottom + v * (z_lip - pot.z_bottom), phi = 2 * pi * u;
                      const V3 nrm = normalized(V3{std::cos(phi), std::sin(phi), -slope});
                      return SurfacePoint{ring(pot.outer_radius(z), phi, z), nrm,
                                          mix(terracotta, V3{0.62, 0.32, 0.18}, 0.3 * (1 - v)),
                                          SyntheticPart::Pot};
                    }});
  // lip band (cylinder)
  pieces.push_back(
      {SurfaceSampler([&](double u, double v) { return ring(r_lip, 2 * pi * u, z_lip + v * pot.lip_height); }, 64,
                      4),
       [&](double u, double v) {
         const double phi = 2 * pi * u;
         return SurfacePoint{ring(r_lip, phi, z_lip + v * pot.lip_height), V3{std::cos(phi), std::sin(phi), 0},
                             mix(terracotta, V3{1, 1, 1}, 0.12), SyntheticPart::Pot};
       }});
  // lip underside (annulus facing down) and rim top (annulus facing up)
  auto annulus = [&](double r0, double r1, double z, double nz, V3 colour, SyntheticPart part) {
    return Piece{
        SurfaceSampler(
            [=](double u, double v) { return ring(std::sqrt(r0 * r0 + v * (r1 * r1 - r0 * r0)), 2 * pi * u, z); },
            64, 8),
        [=](double u, double v) {
          return SurfacePoint{ring(std::sqrt(r0 * r0 + v * (r1 * r1 - r0 * r0)), 2 * pi * u, z), V3{0, 0, nz},
                              colour, part};
        }};
  };
  pieces.push_back(
      annulus(pot.outer_radius(z_lip), r_lip, z_lip, -1, mix(terracotta, V3{0, 0, 0}, 0.15), SyntheticPart::Pot));
  pieces.push_back(
      annulus(r_inner_rim, r_lip, pot.z_rim, 1, mix(terracotta, V3{1, 1, 1}, 0.18), SyntheticPart::Pot));
  // inner wall z in [soil, rim], normal toward the axis
  pieces.push_back({SurfaceSampler(
                        [&](double u, double v) {
                          const double z = pot.z_soil + v * (pot.z_rim - pot.z_soil);
                          return ring(pot.outer_radius(z) - pot.wall, 2 * pi * u, z);
                        },
                        64, 4),
                    [&](double u, double v) {
                      const double z = pot.z_soil + v * (pot.z_rim - pot.z_soil), phi = 2 * pi * u;
                      return SurfacePoint{ring(pot.outer_radius(z) - pot.wall, phi, z),
                                          normalized(V3{-std::cos(phi), -std::sin(phi), slope}),
                                          mix(terracotta, V3{0, 0, 0}, 0.3), SyntheticPart::Pot};
                    }});
  // bottom disc, facing down
  pieces.push_back(
      annulus(0.0, pot.r_bottom, pot.z_bottom, -1, mix(terracotta, V3{0, 0, 0}, 0.2), SyntheticPart::Pot));
  std::vector<double> piece_area;
  for (const Piece& p : pieces)
    piece_area.push_back(p.sampler.area());
  const std::vector<std::size_t> per_piece = split_count(n_pot, piece_area);
  for (std::size_t k = 0; k < pieces.size(); ++k)
    emit_surface(out, rng, per_piece[k], pieces[k].sampler, pieces[k].at);

  // Soil: a disc inside the inner wall, dark brown with lighter crumbs.
  {
    const double r_soil = pot.outer_radius(pot.z_soil) - pot.wall;
    emit_uniform(out, rng, n_soil, pi * r_soil * r_soil, [&](double u, double v) {
      const double crumb = frac(std::sin(u * 7919.0 + v * 104729.0) * 43758.5453);
      return SurfacePoint{ring(r_soil * std::sqrt(v), 2 * pi * u, pot.z_soil), V3{0, 0, 1},
                          mix(V3{0.22, 0.15, 0.09}, V3{0.40, 0.30, 0.20}, crumb * crumb), SyntheticPart::Soil};
    });
  }

  // Trunk: a gently curved, tapering tube from below the soil to trunk_top.
  const double bend_phase = rng.uniform(0.0, 2.0 * pi);
  const double z_trunk0 = pot.z_soil - 0.005;
  Tube trunk{[=](double s) {
               const double bend = 0.035 * s * s;
               return V3{bend * std::cos(bend_phase), bend * std::sin(bend_phase),
                         z_trunk0 + s * (pot.trunk_top - z_trunk0)};
             },
             [](double s) { return 0.014 - 0.007 * s; }};
  const V3 bark{0.40, 0.27, 0.15};
  {
    const SurfaceSampler sampler([&](double u, double v) { return trunk.at(u, v).first; }, 16, 64);
    emit_surface(out, rng, n_trunk, sampler, [&](double u, double v) {
      const auto pn = trunk.at(u, v);
      return SurfacePoint{pn.first, pn.second, mix(bark, V3{0.30, 0.20, 0.10}, 0.5 * (1 - v)),
                          SyntheticPart::Trunk};
    });
  }

  // Branches: from the trunk between z = -0.01 and 0.33, outward and upward, curving up.
  const int n_branches = 9;
  std::vector<Tube> branches;
  for (int b = 0; b < n_branches; ++b) {
    const double s0 = 0.40 + 0.50 * (b + rng.uniform(0.0, 0.8)) / n_branches;
    const V3 origin = trunk.centre(s0);
    const double azimuth = b * 2.39996322972865332 + rng.uniform(-0.3, 0.3); // golden angle
    const double elevation = (12.0 + 35.0 * (s0 - 0.40) / 0.50 + rng.uniform(0.0, 15.0)) * pi / 180.0;
    const double length = 0.26 - 0.08 * (s0 - 0.40) / 0.50 + rng.uniform(-0.02, 0.02);
    const V3 d{std::cos(elevation) * std::cos(azimuth), std::cos(elevation) * std::sin(azimuth),
               std::sin(elevation)};
    branches.push_back(Tube{[=](double s) {
                              return origin + length * (s * d + 0.12 * s * s * V3{0, 0, 1});
                            },
                            [](double s) { return 0.006 - 0.003 * s; }});
  }
  if (n_branch > 0) {
    std::vector<SurfaceSampler> samplers;
    std::vector<double> area;
    for (const Tube& t : branches) {
      samplers.emplace_back([&t](double u, double v) { return t.at(u, v).first; }, 8, 32);
      area.push_back(samplers.back().area());
    }
    const std::vector<std::size_t> per_branch = split_count(n_branch, area);
    for (std::size_t b = 0; b < branches.size(); ++b) {
      const Tube& t = branches[b];
      emit_surface(out, rng, per_branch[b], samplers[b], [&](double u, double v) {
        const auto pn = t.at(u, v);
        return SurfacePoint{pn.first, pn.second, mix(bark, V3{0.42, 0.40, 0.18}, 0.4 * v), SyntheticPart::Branch};
      });
    }
  }

  // Leaves: elliptical blades, curling down toward the tip, in clusters along the
  // outer part of each branch and at the trunk's top.
  if (n_leaf == 0) return;
  const std::size_t n_leaves = std::min<std::size_t>(400, std::max<std::size_t>(1, n_leaf / 40));
  std::vector<Leaf> leaves;
  for (std::size_t l = 0; l < n_leaves; ++l) {
    const std::size_t holder = rng.below(branches.size() + 1); // the last: the trunk top
    V3 base{}, along{};
    if (holder < branches.size()) {
      const double s = 1.0 - 0.85 * rng.uniform() * rng.uniform(); // denser toward the tip
      base = branches[holder].centre(s);
      along = branches[holder].tangent(s);
    } else {
      const double s = rng.uniform(0.75, 1.0);
      base = trunk.centre(s);
      along = trunk.tangent(s);
    }
    // Leaves point outward from their branch at random, a little downward.
    const V3 out_dir = normalized(V3{rng.normal(), rng.normal(), rng.normal()});
    V3 dir = normalized(0.6 * along + (out_dir - dot(out_dir, along) * along) + V3{0, 0, -0.25});
    base = base + 0.008 * dir; // the petiole
    // Upper side mostly facing up, tilted at random about the blade's axis.
    V3 up = V3{0, 0, 1} - dot(V3{0, 0, 1}, dir) * dir;
    up = norm(up) > 1e-6 ? normalized(up) : perpendicular(dir);
    const double tilt = 0.6 * rng.normal();
    const V3 side0 = cross(dir, up);
    const V3 up_t = std::cos(tilt) * up + std::sin(tilt) * side0;
    const V3 side = cross(dir, up_t);
    const double length = rng.uniform(0.045, 0.075);
    V3 colour = rng.uniform() < 0.12
                    ? V3{0.45, 0.56, 0.16}
                    : V3{0.12 + 0.10 * rng.uniform(), 0.36 + 0.20 * rng.uniform(), 0.08 + 0.08 * rng.uniform()};
    leaves.push_back(Leaf{base, dir, side, up_t, length, length * rng.uniform(0.38, 0.5), 0.12 * length, colour});
  }
  const std::vector<std::size_t> per_leaf = split_count(n_leaf, std::vector<double>(n_leaves, 1.0));
  for (std::size_t l = 0; l < n_leaves; ++l) {
    const Leaf& leaf = leaves[l];
    const double area = pi * leaf.length * leaf.width / 4.0;
    emit_uniform(out, rng, per_leaf[l], area, [&](double u, double v) {
      // Uniform in the ellipse: radius sqrt(v), angle 2 pi u.
      const double rho = std::sqrt(v), phi = 2 * pi * u;
      const double a = 0.5 * leaf.length * (1.0 + rho * std::cos(phi)); // from the base
      const double w = 0.5 * leaf.width * rho * std::sin(phi);
      const double h = -leaf.droop * (a / leaf.length) * (a / leaf.length);
      const double dh = -2.0 * leaf.droop * a / (leaf.length * leaf.length);
      const V3 p = leaf.base + a * leaf.dir + w * leaf.side + h * leaf.up;
      const V3 nrm = normalized(leaf.up - dh * leaf.dir);
      const V3 colour = std::abs(w) < 0.06 * leaf.width ? mix(leaf.colour, V3{0.7, 0.8, 0.4}, 0.35) : leaf.colour;
      return SurfacePoint{p, nrm, colour, SyntheticPart::Leaf};
    });
  }
}

// Turns floor(fraction x count) Gaussians, chosen at random, into floaters: nearly
// transparent, larger, pushed a little off their surface (against the normal) and
// kept inside the shape's bounds.
void add_floaters(GaussianModel& model, Rng& rng, const SyntheticBounds& bounds) {
  const std::size_t n = model.count;
  std::size_t needed = static_cast<std::size_t>(std::floor(synthetic_floater_fraction * static_cast<double>(n)));
  // Selection sampling (Knuth's algorithm S): exactly `needed` of n, in order.
  for (std::size_t g = 0; g < n && needed > 0; ++g) {
    if (rng.uniform() * static_cast<double>(n - g) >= static_cast<double>(needed)) continue;
    --needed;
    model.opacity_logit[g] = rng.uniform(-7.0, -4.7);
    const double push = rng.uniform(0.005, 0.04);
    for (std::size_t a = 0; a < 3; ++a) {
      model.position[g][a] =
          std::min(bounds.upper[a], std::max(bounds.lower[a], model.position[g][a] - push * model.normal[g][a]));
      model.log_scale[g][a] += std::log(2.0);
    }
  }
}

} // namespace

SyntheticShape parse_synthetic_shape(const std::string& name) {
  if (name == "plant") return SyntheticShape::Plant;
  if (name == "loaf") return SyntheticShape::Loaf;
  if (name == "box") return SyntheticShape::Box;
  if (name == "sphere") return SyntheticShape::Sphere;
  throw std::invalid_argument("unknown shape '" + name + "' (expected plant, loaf, box or sphere)");
}

std::string synthetic_shape_name(SyntheticShape shape) {
  switch (shape) {
  case SyntheticShape::Plant:
    return "plant";
  case SyntheticShape::Loaf:
    return "loaf";
  case SyntheticShape::Box:
    return "box";
  case SyntheticShape::Sphere:
    return "sphere";
  }
  return "unknown";
}

std::string synthetic_part_name(SyntheticPart part) {
  switch (part) {
  case SyntheticPart::Surface:
    return "surface";
  case SyntheticPart::Pot:
    return "pot";
  case SyntheticPart::Soil:
    return "soil";
  case SyntheticPart::Trunk:
    return "trunk";
  case SyntheticPart::Branch:
    return "branch";
  case SyntheticPart::Leaf:
    return "leaf";
  case SyntheticPart::Crust:
    return "crust";
  case SyntheticPart::Cut:
    return "cut";
  }
  return "unknown";
}

SyntheticBounds synthetic_bounds(SyntheticShape shape) {
  switch (shape) {
  case SyntheticShape::Sphere:
    return {{-0.5, -0.5, -0.5}, {0.5, 0.5, 0.5}};
  case SyntheticShape::Box:
    return {{-0.5, -0.4, -0.3}, {0.5, 0.4, 0.3}};
  case SyntheticShape::Loaf:
    return {{-0.5, -0.26, -0.1}, {0.5, 0.26, 0.22}};
  case SyntheticShape::Plant:
    return {{-0.4, -0.4, -0.5}, {0.4, 0.4, 0.6}};
  }
  throw std::invalid_argument("unknown synthetic shape");
}

GaussianModel generate_model(SyntheticShape shape, std::size_t count, int sh_degree, unsigned seed,
                             std::vector<SyntheticPart>* parts) {
  if (sh_degree < 0 || sh_degree > 3)
    throw std::invalid_argument("sh_degree must be 0..3, got " + std::to_string(sh_degree));
  GaussianModel model;
  model.count = count;
  model.sh_degree = sh_degree;
  model.position.assign(count, V3{});
  model.normal.assign(count, V3{});
  model.f_dc.assign(count, V3{});
  model.f_rest.assign(count * static_cast<std::size_t>(model.rest_per_gaussian()), 0.0);
  model.opacity_logit.assign(count, 0.0);
  model.log_scale.assign(count, V3{});
  model.rotation.assign(count, std::array<double, 4>{1, 0, 0, 0});
  if (parts) parts->assign(count, SyntheticPart::Surface);

  // One stream per (shape, seed).
  Rng rng(0x1F0E5D2C3B4A5968ull ^ (static_cast<std::uint64_t>(seed) << 8) ^ static_cast<std::uint64_t>(shape));
  Emitter out(model, parts, rng);
  switch (shape) {
  case SyntheticShape::Sphere:
    generate_sphere(out, rng, count);
    break;
  case SyntheticShape::Box:
    generate_box(out, rng, count);
    break;
  case SyntheticShape::Loaf:
    generate_loaf(out, rng, count);
    break;
  case SyntheticShape::Plant:
    generate_plant(out, rng, count);
    break;
  }
  if (out.emitted() != count) throw std::logic_error("generate_model: emitted count differs from the request");
  add_floaters(model, rng, synthetic_bounds(shape));
  return model;
}

} // namespace ipg

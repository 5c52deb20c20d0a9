// PhysGaussian's particle filling (kernels/particle_filling.hpp) on synthetic Gaussian
// shells: closed and open surfaces, boundary, caps, nearest Gaussian, degenerate input.
#include "kernels/particle_filling.hpp"
#include <chrono>
#include <cmath>
#include <gtest/gtest.h>
#include <map>
#include <random>
#include <stdexcept>
#include <string>

namespace ipg {
namespace {

using P3 = std::array<double, 3>;
constexpr double kPi = 3.14159265358979323846;

struct Cloud {
  std::vector<P3> pos;
  std::vector<std::array<double, 9>> cov;
  std::vector<double> op;
  void append(const Cloud& other) {
    pos.insert(pos.end(), other.pos.begin(), other.pos.end());
    cov.insert(cov.end(), other.cov.begin(), other.cov.end());
    op.insert(op.end(), other.op.begin(), other.op.end());
  }
};

// Flat Gaussians on a sphere (a Fibonacci lattice of `count` points), tangent standard
// deviation `tangent`, normal one `normal`; `keep` selects by the outward normal.
template <class Keep>
Cloud sphere_shell(int count, P3 centre, double radius, double tangent, double normal, Keep keep,
                   double opacity = 0.9) {
  Cloud cloud;
  const double golden = kPi * (3.0 - std::sqrt(5.0));
  for (int i = 0; i < count; ++i) {
    const double z = 1.0 - 2.0 * (i + 0.5) / count, r = std::sqrt(1.0 - z * z), phi = golden * i;
    const P3 nrm{r * std::cos(phi), r * std::sin(phi), z};
    if (!keep(nrm)) continue;
    P3 p;
    for (int a = 0; a < 3; ++a)
      p[a] = centre[a] + radius * nrm[a];
    std::array<double, 9> c{};
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b)
        c[3 * a + b] =
            (a == b ? tangent * tangent : 0.0) + (normal * normal - tangent * tangent) * nrm[a] * nrm[b];
    cloud.pos.push_back(p);
    cloud.cov.push_back(c);
    cloud.op.push_back(opacity);
  }
  return cloud;
}
Cloud sphere_shell(int count, P3 centre, double radius, double tangent, double normal) {
  return sphere_shell(count, centre, radius, tangent, normal, [](const P3&) { return true; });
}

// Flat Gaussians on the faces of the box [lo, hi], `count` in all, spread by area.
Cloud box_shell(int count, P3 lo, P3 hi, double tangent, double normal) {
  Cloud cloud;
  std::mt19937 rng(9);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  double area[3];
  for (int a = 0; a < 3; ++a)
    area[a] = (hi[(a + 1) % 3] - lo[(a + 1) % 3]) * (hi[(a + 2) % 3] - lo[(a + 2) % 3]);
  const double total = 2 * (area[0] + area[1] + area[2]);
  for (int i = 0; i < count; ++i) {
    double pick = u(rng) * total;
    int face = 0;
    while (face < 5 && pick >= area[face / 2]) {
      pick -= area[face / 2];
      ++face;
    }
    const int axis = face / 2;
    P3 p, nrm{0, 0, 0};
    for (int a = 0; a < 3; ++a)
      p[a] = lo[a] + u(rng) * (hi[a] - lo[a]);
    p[axis] = face % 2 ? lo[axis] : hi[axis];
    nrm[axis] = face % 2 ? -1.0 : 1.0;
    std::array<double, 9> c{};
    for (int a = 0; a < 3; ++a)
      c[4 * a] = a == axis ? normal * normal : tangent * tangent;
    cloud.pos.push_back(p);
    cloud.cov.push_back(c);
    cloud.op.push_back(0.9);
  }
  return cloud;
}

// PhysGaussian's JSON defaults (utils/decode_param.py), on a 64-cell grid over [0, 2]^3.
ParticleFillingSettings physgaussian_defaults(int n_grid = 64) {
  ParticleFillingSettings s;
  s.n_grid = n_grid;
  s.density_threshold = 5.0;
  s.search_threshold = 3.0;
  s.search_exclude_direction = 5;
  s.ray_cast_direction = 4;
  s.max_particles_num = 2000000;
  s.max_particles_per_cell = 1;
  return s;
}

FillingResult fill(const ParticleFillingSettings& s, const Cloud& c, unsigned seed = 1) {
  return fill_particles(s, 2.0, c.pos, c.cov, c.op, seed);
}

double distance(const P3& a, const P3& b) {
  return std::sqrt((a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1]) + (a[2] - b[2]) * (a[2] - b[2]));
}

// Volume enclosed by the filled region: the interior cells plus half the dense band
// (the band of dense cells straddles the surface).
double enclosed_volume(const FillingResult& r) {
  return (r.interior_cells + 0.5 * r.dense_cells) * r.dx * r.dx * r.dx;
}

long long linear_cell(const FillingResult& r, const P3& p) {
  long long idx[3];
  for (int a = 0; a < 3; ++a)
    idx[a] = static_cast<long long>(std::floor((p[a] - r.origin[a]) / r.dx));
  return (idx[0] * r.n_grid + idx[1]) * r.n_grid + idx[2];
}

const P3 kCentre{1.0, 1.0, 1.0};

TEST(ParticleFilling, ClosedSphereFillsItsVolume) {
  const double radius = 0.6;
  const Cloud shell = sphere_shell(60000, kCentre, radius, 0.01, 0.002);
  const FillingResult r = fill(physgaussian_defaults(), shell);
  const double sphere = 4.0 / 3.0 * kPi * radius * radius * radius;
  EXPECT_GT(r.interior_cells, 0);
  EXPECT_NEAR(enclosed_volume(r) / sphere, 1.0, 0.05)
      << "interior " << r.interior_cells << " dense " << r.dense_cells << " surface " << r.surface_cells;
  // Every new particle lies in a cell of the sphere (one cell diagonal of tolerance).
  double farthest = 0;
  for (const P3& p : r.positions)
    farthest = std::max(farthest, distance(p, kCentre));
  EXPECT_LE(farthest, radius + std::sqrt(3.0) * r.dx);
  EXPECT_EQ(static_cast<long long>(r.positions.size()), r.surface_particles + r.interior_particles);
  EXPECT_EQ(r.nearest_gaussian.size(), r.positions.size());
  EXPECT_TRUE(r.warnings.empty());
}

TEST(ParticleFilling, OpenCupFollowsTheExcludedDirection) {
  const double radius = 0.6;
  // A bowl: the lower hemisphere, open towards +z.
  const Cloud bowl = sphere_shell(60000, kCentre, radius, 0.01, 0.002, [](const P3& n) { return n[2] < 0.0; });
  const double half = 2.0 / 3.0 * kPi * radius * radius * radius;
  // PhysGaussian's default excludes -z: the walk up from inside the bowl meets nothing,
  // except from a few cells tucked under the staircased rim (within 2 cells of it).
  const FillingResult open_up = fill(physgaussian_defaults(), bowl);
  EXPECT_GT(open_up.surface_cells, 0);
  EXPECT_LT(open_up.interior_cells * std::pow(open_up.dx, 3), 0.005 * half);
  for (std::size_t p = open_up.surface_particles; p < open_up.positions.size(); ++p) {
    const P3& q = open_up.positions[p]; // interior particles follow the surface ones
    ASSERT_LT(std::fabs(distance(q, kCentre) - radius), 2 * open_up.dx);
    ASSERT_GT(q[2], kCentre[2] - 2 * open_up.dx);
  }
  // Excluding +z (the open side) and casting down fills the bowl to its rim.
  ParticleFillingSettings s = physgaussian_defaults();
  s.search_exclude_direction = 4;
  s.ray_cast_direction = 5;
  const FillingResult filled = fill(s, bowl);
  EXPECT_NEAR(enclosed_volume(filled) / half, 1.0, 0.08);
  for (const P3& p : filled.positions)
    ASSERT_LE(p[2], kCentre[2] + filled.dx);
  // A dome (upper hemisphere, open towards -z) with the defaults is filled like a closed
  // object: -z is the excluded, open side (an object standing on the ground).
  const Cloud dome = sphere_shell(60000, kCentre, radius, 0.01, 0.002, [](const P3& n) { return n[2] > 0.0; });
  const FillingResult d = fill(physgaussian_defaults(), dome);
  EXPECT_NEAR(enclosed_volume(d) / half, 1.0, 0.08);
  for (const P3& p : d.positions)
    ASSERT_GE(p[2], kCentre[2] - d.dx);
}

TEST(ParticleFilling, RayParityLeavesEnclosedHolesEmpty) {
  // A sphere inside a sphere: a +z ray from inside the inner one meets two surfaces
  // (even), so PhysGaussian leaves it empty; the gap between them meets an odd number.
  Cloud nested = sphere_shell(60000, kCentre, 0.7, 0.01, 0.002);
  nested.append(sphere_shell(20000, kCentre, 0.35, 0.01, 0.002));
  const FillingResult r = fill(physgaussian_defaults(), nested);
  ASSERT_GT(r.interior_cells, 0);
  int inside_inner = 0;
  for (const P3& p : r.positions)
    inside_inner += distance(p, kCentre) < 0.35 - 2 * r.dx;
  EXPECT_EQ(inside_inner, 0);
  const double gap = 4.0 / 3.0 * kPi * (0.7 * 0.7 * 0.7 - 0.35 * 0.35 * 0.35);
  EXPECT_NEAR(enclosed_volume(r) / gap, 1.0, 0.08);
  // Without a ray direction (-1, as PhysGaussian's configs write it) every enclosed
  // cell is interior, and with no excluded direction all six walks must hit.
  ParticleFillingSettings s = physgaussian_defaults();
  s.ray_cast_direction = -1;
  s.search_exclude_direction = -1;
  const FillingResult all = fill(s, nested);
  int filled_inner = 0;
  for (const P3& p : all.positions)
    filled_inner += distance(p, kCentre) < 0.35 - 2 * all.dx;
  EXPECT_GT(filled_inner, 0.8 * 4.0 / 3.0 * kPi * std::pow(0.35 - 2 * all.dx, 3) / std::pow(all.dx, 3));
}

TEST(ParticleFilling, BoundaryRestrictsTheRegion) {
  Cloud two = sphere_shell(30000, {0.55, 1.0, 1.0}, 0.3, 0.008, 0.002);
  two.append(sphere_shell(30000, {1.45, 1.0, 1.0}, 0.3, 0.008, 0.002));
  const FillingResult both = fill(physgaussian_defaults(), two);
  int left = 0, right = 0;
  for (const P3& p : both.positions)
    (p[0] < 1.0 ? left : right)++;
  EXPECT_GT(left, 1000);
  EXPECT_GT(right, 1000);

  ParticleFillingSettings s = physgaussian_defaults(48);
  s.has_boundary = true;
  s.boundary = {0.2, 0.95, 0.6, 1.4, 0.6, 1.4};
  const FillingResult one = fill(s, two);
  // PhysGaussian's grid: origin at the box's minimum, dx = largest extent / n_grid.
  EXPECT_DOUBLE_EQ(one.origin[0], 0.2);
  EXPECT_DOUBLE_EQ(one.origin[2], 0.6);
  EXPECT_DOUBLE_EQ(one.dx, 0.8 / 48);
  EXPECT_EQ(one.gaussians_used, 30000); // the right sphere's Gaussians lie outside
  ASSERT_GT(one.interior_cells, 0);
  for (const P3& p : one.positions) {
    for (int a = 0; a < 3; ++a) {
      ASSERT_GE(p[a], s.boundary[2 * a]);
      ASSERT_LE(p[a], s.boundary[2 * a + 1]);
    }
    ASSERT_LT(p[0], 1.0);
  }
  const double sphere = 4.0 / 3.0 * kPi * 0.027;
  EXPECT_NEAR(enclosed_volume(one) / sphere, 1.0, 0.08);
  // The nearest Gaussian is searched among all of them, as PhysGaussian does.
  ASSERT_EQ(one.nearest_gaussian.size(), one.positions.size());

  // A box that cuts the left sphere at x = 0.7 leaves a cup open towards +x; filled
  // with +x excluded, nothing lands beyond the cut, although PhysGaussian's cubic grid
  // (edge 0.8) overhangs the box to x = 1.05.
  s.boundary = {0.25, 0.7, 0.6, 1.4, 0.6, 1.4};
  s.search_exclude_direction = 0;
  s.ray_cast_direction = 1;
  const FillingResult cut = fill(s, two);
  ASSERT_GT(cut.interior_cells, 1000);
  for (const P3& p : cut.positions)
    ASSERT_LE(p[0], 0.7);

  // A closed box whose +x face lies just inside the boundary: that face's dense band
  // reaches into the overhang, where PhysGaussian would put surface particles.
  const Cloud cube = box_shell(40000, {0.35, 0.7, 0.7}, {0.695, 1.3, 1.3}, 0.01, 0.002);
  s = physgaussian_defaults(48);
  s.has_boundary = true;
  s.boundary = {0.3, 0.7, 0.6, 1.4, 0.6, 1.4};
  const FillingResult boxed = fill(s, cube);
  ASSERT_GT(boxed.interior_cells, 1000);
  for (const P3& p : boxed.positions)
    ASSERT_LE(p[0], 0.7);
}

TEST(ParticleFilling, MaxParticlesPerCellIsRespected) {
  ParticleFillingSettings s = physgaussian_defaults(32);
  s.max_particles_per_cell = 3;
  const Cloud shell = sphere_shell(20000, kCentre, 0.6, 0.02, 0.004);
  const FillingResult r = fill(s, shell);
  ASSERT_GT(r.interior_cells, 0);
  std::map<long long, int> filled, centres;
  for (const P3& p : r.positions)
    ++filled[linear_cell(r, p)];
  for (const P3& p : shell.pos)
    ++centres[linear_cell(r, p)];
  int topped_up = 0;
  for (const auto& [cell, k] : filled) {
    ASSERT_LE(k, 3);
    const auto c = centres.find(cell);
    const int gaussians = c == centres.end() ? 0 : c->second;
    // A surface cell is topped up to max_particles_per_cell; an interior one holds no
    // Gaussian and gets all of them.
    ASSERT_EQ(k + gaussians, 3) << "cell " << cell;
    topped_up += gaussians > 0;
  }
  EXPECT_GT(topped_up, 0);
  EXPECT_EQ(r.interior_particles, 3 * r.interior_cells);
}

TEST(ParticleFilling, MaxParticlesNumTruncatesDeterministically) {
  const Cloud shell = sphere_shell(60000, kCentre, 0.6, 0.01, 0.002);
  const FillingResult full = fill(physgaussian_defaults(), shell, 7);
  ASSERT_TRUE(full.warnings.empty());
  ParticleFillingSettings s = physgaussian_defaults();
  s.max_particles_num = static_cast<long long>(full.positions.size() / 2);
  const FillingResult capped = fill(s, shell, 7);
  ASSERT_EQ(static_cast<long long>(capped.positions.size()), s.max_particles_num);
  EXPECT_EQ(capped.truncated_particles, static_cast<long long>(full.positions.size()) - s.max_particles_num);
  ASSERT_EQ(capped.warnings.size(), 1u);
  EXPECT_NE(capped.warnings[0].find("max_particles_num"), std::string::npos);
  for (std::size_t p = 0; p < capped.positions.size(); ++p)
    ASSERT_EQ(capped.positions[p], full.positions[p]) << p;
  s.max_particles_num = 0;
  EXPECT_TRUE(fill(s, shell, 7).positions.empty());
}

TEST(ParticleFilling, NearestGaussianIsTheNearest) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(0.5, 1.5);
  Cloud cloud = sphere_shell(3000, kCentre, 0.4, 0.02, 0.005);
  for (int i = 0; i < 300; ++i) { // some scattered ones inside too
    cloud.pos.push_back({u(rng), u(rng), u(rng)});
    cloud.cov.push_back({1e-4, 0, 0, 0, 1e-4, 0, 0, 0, 1e-4});
    cloud.op.push_back(0.05);
  }
  cloud.pos.push_back(cloud.pos[5]); // an exact duplicate: ties go to the smaller index
  cloud.cov.push_back(cloud.cov[5]);
  cloud.op.push_back(cloud.op[5]);
  const FillingResult r = fill(physgaussian_defaults(32), cloud);
  ASSERT_GT(r.positions.size(), 500u);
  ASSERT_EQ(r.nearest_gaussian.size(), r.positions.size());
  for (std::size_t p = 0; p < r.positions.size(); ++p) {
    int best = -1;
    double best_d2 = 1e300;
    for (std::size_t g = 0; g < cloud.pos.size(); ++g) {
      const double dx = r.positions[p][0] - cloud.pos[g][0], dy = r.positions[p][1] - cloud.pos[g][1],
                   dz = r.positions[p][2] - cloud.pos[g][2];
      const double d2 = dx * dx + dy * dy + dz * dz;
      if (d2 < best_d2) {
        best_d2 = d2;
        best = static_cast<int>(g);
      }
    }
    ASSERT_EQ(r.nearest_gaussian[p], best) << "particle " << p;
  }
  const std::vector<int> tie = nearest_point_indices(cloud.pos, {cloud.pos[5]});
  EXPECT_EQ(tie[0], 5);
  EXPECT_EQ(nearest_point_indices({}, {{0, 0, 0}})[0], -1);
  EXPECT_EQ(nearest_point_indices(cloud.pos, {{std::nan(""), 1.0, 1.0}})[0], -1);
}

TEST(ParticleFilling, DegenerateGaussiansFinishQuicklyAndStillFill) {
  const double radius = 0.6;
  // Perfectly flat Gaussians (normal scale 1e-9), plus a few huge "floaters" whose
  // one-sigma boxes cover the whole domain (PhysGaussian's hang) and a NaN one.
  Cloud shell = sphere_shell(60000, kCentre, radius, 0.01, 1e-9);
  for (int i = 0; i < 2000; ++i) {
    shell.pos.push_back({0.3 + 0.0007 * i, 1.8, 1.9});
    shell.cov.push_back({25.0, 0, 0, 0, 25.0, 0, 0, 0, 1e-18});
    shell.op.push_back(0.001); // too faint to matter, but they all get a support box
  }
  shell.pos.push_back({1, 1, 1});
  shell.cov.push_back({std::nan(""), 0, 0, 0, 1, 0, 0, 0, 1});
  shell.op.push_back(0.5);
  ParticleFillingSettings s = physgaussian_defaults(96);
  const auto start = std::chrono::steady_clock::now();
  const FillingResult r = fill(s, shell);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  EXPECT_LT(seconds, 10.0);
  EXPECT_EQ(r.gaussians_skipped, 1);
  EXPECT_EQ(r.support_capped_gaussians, 2000);
  EXPECT_LE(r.splat_evaluations, FillingLimits{}.max_splat_evaluations);
  const double sphere = 4.0 / 3.0 * kPi * radius * radius * radius;
  EXPECT_NEAR(enclosed_volume(r) / sphere, 1.0, 0.05);
  double farthest = 0;
  for (const P3& p : r.positions)
    farthest = std::max(farthest, distance(p, kCentre));
  EXPECT_LE(farthest, radius + std::sqrt(3.0) * r.dx);
  // A tight work budget lowers every support radius but still terminates and fills.
  FillingLimits tight;
  tight.max_splat_evaluations = 1e6;
  const FillingResult t = fill_particles(s, 2.0, shell.pos, shell.cov, shell.op, 1, tight);
  EXPECT_EQ(t.support_cap_cells, 1);
  EXPECT_GT(t.interior_cells, 0.8 * r.interior_cells);
}

TEST(ParticleFilling, SmoothComparesADepthInCells) {
  // With smooth, PhysGaussian compares the smoothed signed distance (in cells) of the
  // binarised density with search_threshold: a thin shell is less than 3 cells deep
  // (the default threshold finds no wall), a small threshold fills it.
  const Cloud shell = sphere_shell(60000, kCentre, 0.6, 0.01, 0.002);
  ParticleFillingSettings s = physgaussian_defaults();
  s.smooth = true;
  const FillingResult deep = fill(s, shell);
  EXPECT_GT(deep.smooth_iterations, 0);
  EXPECT_EQ(deep.interior_cells, 0);
  s.search_threshold = 0.2; // PhysGaussian's tear_bread config
  const FillingResult r = fill(s, shell);
  const double sphere = 4.0 / 3.0 * kPi * 0.216;
  EXPECT_NEAR(enclosed_volume(r) / sphere, 1.0, 0.08);
  // PhysGaussian's parity walk starts "outside" even in a cell that lies inside the
  // (wider, binarised) wall, so the upper half of the wall's outer layer is filled too:
  // up to the edge of the support boxes, 2 cells beyond the Gaussians' cells.
  double farthest = 0;
  for (const P3& p : r.positions)
    farthest = std::max(farthest, distance(p, kCentre));
  EXPECT_LE(farthest, 0.6 + 2.5 * r.dx);
}

TEST(ParticleFilling, SameSeedSameResult) {
  const Cloud shell = sphere_shell(20000, kCentre, 0.5, 0.015, 0.003);
  const FillingResult a = fill(physgaussian_defaults(48), shell, 11);
  const FillingResult b = fill(physgaussian_defaults(48), shell, 11);
  const FillingResult c = fill(physgaussian_defaults(48), shell, 12);
  ASSERT_GT(a.positions.size(), 0u);
  EXPECT_EQ(a.positions, b.positions);
  EXPECT_EQ(a.nearest_gaussian, b.nearest_gaussian);
  ASSERT_EQ(a.positions.size(), c.positions.size()); // the cells do not depend on the seed
  EXPECT_NE(a.positions, c.positions);
  for (std::size_t p = 0; p < a.positions.size(); ++p)
    ASSERT_EQ(linear_cell(a, a.positions[p]), linear_cell(c, c.positions[p]));
}

TEST(ParticleFilling, EmptyOrOutsideInputGivesNothing) {
  const FillingResult none = fill_particles(physgaussian_defaults(), 2.0, {}, {}, {}, 1);
  EXPECT_TRUE(none.positions.empty());
  EXPECT_EQ(none.dense_cells, 0);
  // A closed shell entirely outside [0, grid_lim]^3 touches no cell.
  const Cloud far = sphere_shell(5000, {5.0, 5.0, 5.0}, 0.5, 0.02, 0.005);
  const FillingResult outside = fill(physgaussian_defaults(), far);
  EXPECT_TRUE(outside.positions.empty());
  EXPECT_EQ(outside.gaussians_used, 5000);
  EXPECT_EQ(outside.splat_evaluations, 0);
  // One cell: a Gaussian in it makes it dense; it already holds max_particles_per_cell.
  ParticleFillingSettings one = physgaussian_defaults(1);
  one.density_threshold = 0.1;
  const FillingResult single = fill_particles(one, 2.0, {{1, 1, 1}}, {{1, 0, 0, 0, 1, 0, 0, 0, 1}}, {1.0}, 1);
  EXPECT_EQ(single.dense_cells, 1);
  EXPECT_TRUE(single.positions.empty());
}

TEST(ParticleFilling, InvalidSettingsThrow) {
  const Cloud shell = sphere_shell(100, kCentre, 0.5, 0.02, 0.02);
  auto message = [&](ParticleFillingSettings s, double grid_lim = 2.0) -> std::string {
    try {
      fill_particles(s, grid_lim, shell.pos, shell.cov, shell.op, 1);
    } catch (const std::invalid_argument& e) {
      return e.what();
    }
    return "";
  };
  auto contains = [](const std::string& text, const char* part) { return text.find(part) != std::string::npos; };
  ParticleFillingSettings s = physgaussian_defaults();
  EXPECT_EQ(message(s), "");
  s.n_grid = 0;
  EXPECT_TRUE(contains(message(s), "n_grid"));
  s.n_grid = 100000;
  EXPECT_TRUE(contains(message(s), "n_grid"));
  s = physgaussian_defaults();
  s.search_exclude_direction = 6;
  EXPECT_TRUE(contains(message(s), "search_exclude_direction"));
  s = physgaussian_defaults();
  s.ray_cast_direction = -2;
  EXPECT_TRUE(contains(message(s), "ray_cast_direction"));
  s = physgaussian_defaults();
  s.density_threshold = -1;
  EXPECT_TRUE(contains(message(s), "density_threshold"));
  s = physgaussian_defaults();
  s.search_threshold = std::nan("");
  EXPECT_TRUE(contains(message(s), "search_threshold"));
  s = physgaussian_defaults();
  s.max_particles_per_cell = 0;
  EXPECT_TRUE(contains(message(s), "max_particles_per_cell"));
  s = physgaussian_defaults();
  s.max_particles_num = -1;
  EXPECT_TRUE(contains(message(s), "max_particles_num"));
  s = physgaussian_defaults();
  s.has_boundary = true;
  s.boundary = {0, 2, 0, 2, 1, 1};
  EXPECT_TRUE(contains(message(s), "boundary"));
  s.boundary = {0, 2, 1.5, 0.5, 0, 2};
  EXPECT_TRUE(contains(message(s), "inverted"));
  EXPECT_TRUE(contains(message(physgaussian_defaults(), 0.0), "grid_lim"));
  std::vector<double> bad_opacity = shell.op;
  bad_opacity[3] = 2.5; // a logit, not a sigmoid
  EXPECT_THROW(fill_particles(physgaussian_defaults(), 2.0, shell.pos, shell.cov, bad_opacity, 1),
               std::invalid_argument);
  std::vector<double> short_opacity(shell.op.begin(), shell.op.end() - 1);
  EXPECT_THROW(fill_particles(physgaussian_defaults(), 2.0, shell.pos, shell.cov, short_opacity, 1),
               std::invalid_argument);
}

} // namespace
} // namespace ipg

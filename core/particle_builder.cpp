#include "core/particle_builder.hpp"
#include "core/resource_limits.hpp"
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <string>

namespace ipg {
namespace {

bool inside_shape(const ShapeSource& s, const Vec3d& p) {
  const double dx = p[0] - s.center[0], dy = p[1] - s.center[1], dz = p[2] - s.center[2];
  switch (s.kind) {
  case ShapeKind::Box:
    return std::abs(dx) <= s.half_size[0] && std::abs(dy) <= s.half_size[1] && std::abs(dz) <= s.half_size[2];
  case ShapeKind::Sphere:
    return dx * dx + dy * dy + dz * dz <= s.radius * s.radius;
  case ShapeKind::Cylinder: {
    const double d[3] = {dx, dy, dz};
    const double along = d[s.axis];
    const double r2 = dx * dx + dy * dy + dz * dz - along * along;
    return std::abs(along) <= s.half_height && r2 <= s.radius * s.radius;
  }
  }
  return false;
}

// Half extents of the shape's bounding box.
Vec3d shape_extent(const ShapeSource& s) {
  switch (s.kind) {
  case ShapeKind::Box:
    return s.half_size;
  case ShapeKind::Sphere:
    return {s.radius, s.radius, s.radius};
  case ShapeKind::Cylinder: {
    Vec3d e{s.radius, s.radius, s.radius};
    e[s.axis] = s.half_height;
    return e;
  }
  }
  return s.half_size;
}

double particle_bytes(const SceneDescription& scene) {
  return scene.integrator == Integrator::Implicit ? kImplicitBytesPerParticle : kExplicitBytesPerParticle;
}

std::string format_count(double n) {
  char text[32];
  std::snprintf(text, sizeof text, n < 1e6 ? "%.0f" : "%.3g", n);
  return text;
}

} // namespace

ParticleSet build_particles(const SceneDescription& scene) {
  const double h = scene.h();
  const double lo = h, hi = scene.grid_lim - h;
  // How many lattice points the shapes' boxes hold, before anything is allocated.
  double lattice_points = 0;
  for (const ShapeSource& shape : scene.shapes) {
    const Vec3d extent = shape_extent(shape);
    double points = 1;
    for (int d = 0; d < 3; ++d)
      points *= std::floor(2.0 * extent[d] / (h / shape.particles_per_cell) + 1e-9);
    lattice_points += points;
  }
  if (!(lattice_points <= static_cast<double>(std::numeric_limits<int>::max())))
    throw SceneError("particles", "the shapes would make up to " + format_count(lattice_points) +
                                      " particles, more than the 2^31 - 1 supported (lower particles_per_cell)");
  require_memory(lattice_points * (sizeof(ParticleSeed) + particle_bytes(scene)), "particles",
                 "a run of up to " + format_count(lattice_points) + " particles");
  std::vector<ParticleSeed> seeds;
  for (int mat = 0; mat < static_cast<int>(scene.materials.size()); ++mat) {
    for (std::size_t si = 0; si < scene.shapes.size(); ++si) {
      const ShapeSource& shape = scene.shapes[si];
      if (shape.material != mat) continue;
      const double spacing = h / shape.particles_per_cell;
      const Vec3d extent = shape_extent(shape);
      int count[3];
      for (int d = 0; d < 3; ++d)
        count[d] = static_cast<int>(std::floor(2.0 * extent[d] / spacing + 1e-9));
      for (int i = 0; i < count[0]; ++i)
        for (int j = 0; j < count[1]; ++j)
          for (int k = 0; k < count[2]; ++k) {
            const int idx[3] = {i, j, k};
            Vec3d p;
            for (int d = 0; d < 3; ++d)
              p[d] = shape.center[d] - extent[d] + (idx[d] + 0.5) * spacing +
                     0.5 * (2.0 * extent[d] - count[d] * spacing);
            if (!inside_shape(shape, p)) continue;
            for (int d = 0; d < 3; ++d)
              if (!(p[d] >= lo && p[d] <= hi))
                throw SceneError("particles[" + std::to_string(si) + "]",
                                 "shape reaches outside the grid's interior [h, grid_lim - h] = [" +
                                     std::to_string(lo) + ", " + std::to_string(hi) +
                                     "] where the B-spline stencil fits");
            ParticleSeed seed;
            seed.x = p;
            seed.v = shape.velocity;
            seed.volume = spacing * spacing * spacing;
            // Primitive-shape particles stand for isotropic Gaussians of half the spacing.
            seed.cov0 = {0.25 * spacing * spacing, 0, 0, 0, 0.25 * spacing * spacing, 0, 0, 0,
                         0.25 * spacing * spacing};
            // A colour per material, so that renders tell materials apart.
            const float palette[4][3] = {
                {0.85f, 0.3f, 0.35f}, {0.3f, 0.6f, 0.9f}, {0.4f, 0.8f, 0.4f}, {0.9f, 0.8f, 0.3f}};
            seed.colour = {palette[mat % 4][0], palette[mat % 4][1], palette[mat % 4][2]};
            seed.material = mat;
            seeds.push_back(seed);
          }
    }
  }
  if (seeds.empty())
    throw SceneError("particles", "the scene has no particles: list shapes under \"particles\", or run it "
                                  "with a 3DGS model (ipg-sim --model PATH)");
  return make_particle_set(scene, seeds, "particles");
}

ParticleSet make_particle_set(const SceneDescription& scene, const std::vector<ParticleSeed>& seeds,
                              const std::string& source_key) {
  if (seeds.empty()) throw SceneError(source_key, "the scene has no particles");
  if (seeds.size() > static_cast<std::size_t>(std::numeric_limits<int>::max()))
    throw SceneError(source_key, std::to_string(seeds.size()) + " particles exceed the supported count");
  require_memory(static_cast<double>(seeds.size()) * particle_bytes(scene), source_key,
                 "a run of " + format_count(static_cast<double>(seeds.size())) + " particles");
  const double lo = scene.h(), hi = scene.grid_lim - scene.h();
  for (std::size_t p = 0; p < seeds.size(); ++p)
    for (int d = 0; d < 3; ++d)
      if (!(seeds[p].x[d] >= lo && seeds[p].x[d] <= hi))
        throw SceneError(source_key,
                         "particle " + std::to_string(p) + " at (" + std::to_string(seeds[p].x[0]) + ", " +
                             std::to_string(seeds[p].x[1]) + ", " + std::to_string(seeds[p].x[2]) +
                             ") lies outside the grid's interior [h, grid_lim - h] = [" + std::to_string(lo) +
                             ", " + std::to_string(hi) + "] where the B-spline stencil fits");
  // Which region (the last one containing it, as in PhysGaussian) governs a seed.
  auto region_of = [&](const ParticleSeed& seed) -> const MaterialRegion* {
    const MaterialRegion* found = nullptr;
    for (const MaterialRegion& region : scene.material_regions) {
      bool inside = true;
      for (int d = 0; d < 3; ++d)
        inside = inside && std::abs(seed.x[d] - region.center[d]) <= region.half_size[d];
      if (inside) found = &region;
    }
    return found;
  };
  std::vector<int> material_of(seeds.size());
  for (std::size_t p = 0; p < seeds.size(); ++p) {
    const MaterialRegion* region = region_of(seeds[p]);
    material_of[p] = region && region->material >= 0 ? region->material : seeds[p].material;
  }
  // Kernels are dispatched per material over contiguous ranges: order by material,
  // keeping the seeds' order within one material.
  std::vector<int> order(seeds.size());
  for (std::size_t p = 0; p < seeds.size(); ++p)
    order[p] = static_cast<int>(p);
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return material_of[a] < material_of[b]; });

  ParticleSet set;
  Particles& particles = set.particles;
  const int n = static_cast<int>(seeds.size());
  particles.allocate(n);
  set.seed_index = order;
  auto x = Kokkos::create_mirror_view(particles.x);
  auto v = Kokkos::create_mirror_view(particles.v);
  auto f = Kokkos::create_mirror_view(particles.F);
  auto vol = Kokkos::create_mirror_view(particles.volume0);
  auto mass = Kokkos::create_mirror_view(particles.mass);
  auto mu = Kokkos::create_mirror_view(particles.mu);
  auto lambda = Kokkos::create_mirror_view(particles.lambda);
  auto material = Kokkos::create_mirror_view(particles.material);
  auto cov0 = Kokkos::create_mirror_view(particles.cov0);
  auto opacity = Kokkos::create_mirror_view(particles.opacity);
  auto colour = Kokkos::create_mirror_view(particles.colour);
  for (int p = 0; p < n; ++p) {
    const ParticleSeed& seed = seeds[order[p]];
    const int material_index = material_of[order[p]];
    MaterialParams params = scene.materials.at(material_index);
    double density = params.density;
    if (const MaterialRegion* region = region_of(seed)) {
      params.E = region->E;
      params.nu = region->nu;
      density = region->density;
    }
    for (int d = 0; d < 3; ++d) {
      x(p, d) = seed.x[d];
      v(p, d) = seed.v[d];
      for (int e = 0; e < 3; ++e) {
        f(p, d, e) = d == e ? 1.0 : 0.0;
        cov0(p, d, e) = seed.cov0[3 * d + e];
      }
    }
    vol(p) = seed.volume;
    mass(p) = density * seed.volume;
    mu(p) = params.mu();
    lambda(p) = params.lambda();
    material(p) = material_index;
    opacity(p) = seed.opacity;
    for (int c = 0; c < 3; ++c)
      colour(p, c) = seed.colour[c];
  }
  Kokkos::deep_copy(particles.x, x);
  Kokkos::deep_copy(particles.v, v);
  Kokkos::deep_copy(particles.F, f);
  Kokkos::deep_copy(particles.volume0, vol);
  Kokkos::deep_copy(particles.mass, mass);
  Kokkos::deep_copy(particles.mu, mu);
  Kokkos::deep_copy(particles.lambda, lambda);
  Kokkos::deep_copy(particles.material, material);
  Kokkos::deep_copy(particles.cov0, cov0);
  Kokkos::deep_copy(particles.opacity, opacity);
  Kokkos::deep_copy(particles.colour, colour);

  // Contiguous material ranges and each one's fastest wave speed (for CFL).
  int begin = 0;
  while (begin < n) {
    int end = begin;
    double c_max = 0;
    while (end < n && material(end) == material(begin)) {
      const double rho = mass(end) / vol(end);
      c_max = std::max(c_max, std::sqrt((lambda(end) + 2.0 * mu(end)) / rho));
      ++end;
    }
    MaterialRange range;
    range.material = material(begin);
    range.model = scene.materials[range.material].elastic_model;
    range.plasticity = plasticity_of(scene.materials[range.material]);
    range.plastic = plastic_parameters(scene.materials[range.material]);
    range.begin = begin;
    range.end = end;
    range.max_wave_speed = c_max;
    set.materials.push_back(range);
    begin = end;
  }
  for (const MaterialRange& range : set.materials)
    if (range.plasticity != Plasticity::None) {
      particles.allocate_plastic_state();
      break;
    }
  return set;
}

} // namespace ipg

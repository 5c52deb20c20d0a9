#pragma once
// Builds the particle set of a scene from its primitive shapes.
#include "core/grid.hpp"
#include "core/particles.hpp"
#include "core/scene.hpp"
#include <array>
#include <string>
#include <vector>

namespace ipg {

struct ParticleSet {
  Particles particles;
  std::vector<MaterialRange> materials; // contiguous ranges, one per material used
  std::vector<int> seed_index;          // particle p came from seeds[seed_index[p]]
};

// One particle before it becomes part of the Kokkos views.
struct ParticleSeed {
  Vec3d x{}, v{};
  double volume = 0;
  std::array<double, 9> cov0{}; // rest covariance of its Gaussian, row-major
  float opacity = 1.0f;
  std::array<float, 3> colour{1.0f, 1.0f, 1.0f}; // RGB for the preview
  int material = 0;
};

// Turns seeds into particles: material parameters and `material_regions` applied,
// mass = density * volume, particles grouped by material (stable). Throws SceneError
// naming `source_key` if a seed lies outside [h, lim - h]^3 or there are none.
ParticleSet make_particle_set(const SceneDescription& scene, const std::vector<ParticleSeed>& seeds,
                              const std::string& source_key);

// Lattice-samples every shape (spacing h / particles_per_cell, cell-centred),
// material by material so that each material's particles are contiguous; applies
// `material_regions`. Throws SceneError if a particle falls outside [h, lim - h]^3
// or the scene produces no particles.
ParticleSet build_particles(const SceneDescription& scene);

} // namespace ipg

#pragma once
// Builds the particle set of a scene from its primitive shapes.
#include "core/grid.hpp"
#include "core/particles.hpp"
#include "core/scene.hpp"
#include <vector>

namespace ipg {

struct ParticleSet {
  Particles particles;
  std::vector<MaterialRange> materials; // contiguous ranges, one per material used
};

// Lattice-samples every shape (spacing h / particles_per_cell, cell-centred),
// material by material so that each material's particles are contiguous; applies
// `material_regions`. Throws SceneError if a particle falls outside [h, lim - h]^3
// or the scene produces no particles.
ParticleSet build_particles(const SceneDescription& scene);

} // namespace ipg

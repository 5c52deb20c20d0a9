#include "solvers/simulation_state.hpp"
#include <algorithm>

namespace ipg {

SimulationState::SimulationState(const SceneDescription& description, bool verbose)
    : scene(description), grid(description.n_grid, description.grid_lim) {
  validate_scene(scene);
  ParticleSet set;
  if (scene.model_path.empty()) {
    set = build_particles(scene);
  } else {
    model = load_model_input(scene.model_path, scene, verbose);
    set = model_particle_set(*model, scene);
  }
  particles = set.particles;
  materials = set.materials;
  if (scene.sort_particles) sort_particles();
  boundaries = std::make_unique<BoundaryRuntime>(scene, particles);
  gravity = vec3(scene.gravity[0], scene.gravity[1], scene.gravity[2]);
}

double SimulationState::max_wave_speed() const {
  double c = 0;
  for (const MaterialRange& range : materials)
    c = std::max(c, range.max_wave_speed);
  return c;
}

double SimulationState::cfl_dt() const {
  return scene.cfl_number * grid.h / (max_wave_speed() + max_particle_speed(particles));
}

} // namespace ipg

namespace ipg {

void SimulationState::sort_particles() {
  fit_grid_to_particles(grid, scene.shape_function, particles);
  bin_particles(grid, particles, materials, bins); // material ranges stay where they are
  particles.permute(bins.order);
  if (model) {
    auto order = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), bins.order);
    const std::vector<int> seed = model->particle_seed;
    for (int q = 0; q < particles.count; ++q)
      model->particle_seed[q] = seed[order(q)];
  }
}

const ParticleBins* SimulationState::fit_grid() {
  if (!scene.dense_grid)
    fit_grid_to_particles(grid, scene.shape_function, particles);
  else if (grid.active_blocks != grid.block_count())
    grid.activate_all();
  fields.fit(grid);
  if (scene.scatter != "coloured") return nullptr;
  bin_particles(grid, particles, materials, bins);
  return &bins;
}

} // namespace ipg

#include "solvers/simulation_state.hpp"
#include <algorithm>

namespace ipg {

SimulationState::SimulationState(const SceneDescription& description, bool verbose, MPI_Comm comm)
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
  global_particle_count = particles.count;
  boundaries = std::make_unique<BoundaryRuntime>(scene, particles);
  int mpi_ready = 0, ranks = 1;
  MPI_Initialized(&mpi_ready);
  if (mpi_ready) MPI_Comm_size(comm, &ranks);
  if (ranks > 1) {
    // Every rank built every particle (the same way); each keeps its slab's.
    domain = std::make_unique<DomainDecomposition>(comm, grid, particles);
    domain->keep_owned(grid, particles, materials);
    boundaries->select_local(particles);
  }
  gravity = vec3(scene.gravity[0], scene.gravity[1], scene.gravity[2]);
}

void SimulationState::distribute() {
  if (domain && domain->migrate(grid, particles, materials)) boundaries->select_local(particles);
}

Particles SimulationState::particles_in_input_order() const {
  if (domain) return domain->gather(particles);
  Particles copy = particles;
  DeviceView<int*> order(Kokkos::view_alloc(Kokkos::WithoutInitializing, "ipg::input_order"), particles.count);
  auto id = particles.id;
  Kokkos::parallel_for(
      "ipg::input_order", Kokkos::RangePolicy<ExecSpace>(0, particles.count),
      KOKKOS_LAMBDA(const int p) { order(id(p)) = p; });
  copy.permute(order);
  return copy;
}

double SimulationState::max_particle_speed() const {
  const double local = ipg::max_particle_speed(particles);
  return domain ? domain->max(local) : local;
}

double SimulationState::max_wave_speed() const {
  double c = 0;
  for (const MaterialRange& range : materials)
    c = std::max(c, range.max_wave_speed);
  return c;
}

double SimulationState::cfl_dt() const {
  return scene.cfl_number * grid.h / (max_wave_speed() + max_particle_speed());
}

} // namespace ipg

namespace ipg {

void SimulationState::sort_particles() {
  fit_grid_to_particles(grid, scene.shape_function, particles);
  bin_particles(grid, particles, materials, bins); // material ranges stay where they are
  particles.permute(bins.order);                   // the model's particle_seed stays indexed by id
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

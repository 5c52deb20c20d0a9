#include "solvers/simulation_state.hpp"
#include "core/gaussian_ply.hpp"
#include <algorithm>
#include <exception>
#include <type_traits>

namespace ipg {

namespace {

// Rank 0's error (the kind and message of what it threw), thrown on every rank.
void share_error(MPI_Comm comm, const std::exception_ptr& error) {
  int kind = 0; // 0 none, 1 SceneError, 2 PlyError, 3 other
  std::string message, key;
  if (error) {
    try {
      std::rethrow_exception(error);
    } catch (const SceneError& e) {
      kind = 1;
      key = e.key;
      message = std::string(e.what()).substr(std::min(e.key.size() + 2, std::string(e.what()).size()));
    } catch (const PlyError& e) {
      kind = 2;
      message = e.what();
    } catch (const std::exception& e) {
      kind = 3;
      message = e.what();
    }
  }
  int sizes[3] = {kind, static_cast<int>(message.size()), static_cast<int>(key.size())};
  MPI_Bcast(sizes, 3, MPI_INT, 0, comm);
  if (sizes[0] == 0) return;
  message.resize(sizes[1]);
  key.resize(sizes[2]);
  MPI_Bcast(message.data(), sizes[1], MPI_CHAR, 0, comm);
  MPI_Bcast(key.data(), sizes[2], MPI_CHAR, 0, comm);
  if (error) std::rethrow_exception(error);
  if (sizes[0] == 1) throw SceneError(key, message);
  if (sizes[0] == 2) throw PlyError(message);
  throw std::runtime_error(message);
}

// What every rank needs of rank 0's particle set before particles arrive: the count,
// the layout (colour coefficients, plastic state) and the material ranges.
void share_layout(MPI_Comm comm, Particles& particles, std::vector<MaterialRange>& materials, long long& count) {
  static_assert(std::is_trivially_copyable_v<MaterialRange>);
  int rank = 0;
  MPI_Comm_rank(comm, &rank);
  long long header[4] = {count, particles.colour_coefficients, particles.has_plastic_state ? 1 : 0,
                         static_cast<long long>(materials.size())};
  MPI_Bcast(header, 4, MPI_LONG_LONG, 0, comm);
  count = header[0];
  materials.resize(header[3]);
  MPI_Bcast(materials.data(), static_cast<int>(materials.size() * sizeof(MaterialRange)), MPI_BYTE, 0, comm);
  if (rank == 0) return;
  particles.allocate(0, static_cast<int>(header[1]));
  if (header[2]) particles.allocate_plastic_state();
  for (MaterialRange& range : materials)
    range.begin = range.end = 0;
}

} // namespace

SimulationState::SimulationState(const SceneDescription& description, bool verbose, MPI_Comm comm)
    : scene(description), grid(description.n_grid, description.grid_lim) {
  validate_scene(scene);
  int mpi_ready = 0, ranks = 1, rank = 0;
  MPI_Initialized(&mpi_ready);
  if (mpi_ready) {
    MPI_Comm_size(comm, &ranks);
    MPI_Comm_rank(comm, &rank);
  }
  // On several ranks rank 0 alone builds (or loads) the particles; the decomposition
  // then sends every rank its slab's, so no other rank holds the whole set.
  std::exception_ptr error;
  if (rank == 0) {
    try {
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
    } catch (...) {
      error = std::current_exception();
    }
  }
  if (ranks > 1) share_error(comm, error);
  if (error) std::rethrow_exception(error);
  global_particle_count = particles.count;
  boundaries = std::make_unique<BoundaryRuntime>(scene, particles); // selects from every particle on rank 0
  if (ranks > 1) {
    share_layout(comm, particles, materials, global_particle_count);
    boundaries->share_selections(comm);
    domain = std::make_unique<DomainDecomposition>(comm, grid, particles, materials, scene.decomposition);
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

void SimulationState::bin() {
  particles_by_id(particles, domain ? global_particle_count : particles.count, at_id_, by_id_);
  bin_particles(grid, particles, materials, bins, by_id_); // material ranges stay where they are
}

void SimulationState::sort_particles() {
  fit_grid_to_particles(grid, scene.shape_function, particles);
  bin();
  particles.permute_in_place(bins.order, permute_scratch_); // the model's particle_seed stays indexed by id
  bins.order_breaks = 0;
  if (boundaries) {
    boundaries->select_local(particles);
    ++sorts;
  }
}

void SimulationState::begin_step() {
  distribute();
  const bool binned = scene.scatter == "coloured" && static_cast<int>(bins.order.extent(0)) == particles.count;
  if (scene.sort_particles && scene.resort_breaks > 0 && binned &&
      bins.order_breaks > scene.resort_breaks * particles.count)
    sort_particles();
}

const ParticleBins* SimulationState::fit_grid() {
  if (!scene.dense_grid)
    fit_grid_to_particles(grid, scene.shape_function, particles);
  else if (grid.active_blocks != grid.block_count())
    grid.activate_all();
  fields.fit(grid);
  if (scene.scatter != "coloured") return nullptr;
  bin();
  return &bins;
}

} // namespace ipg

#pragma once
// Everything a run simulates: the scene, its grid and particles, and the runtime
// boundary conditions. Integrators work on it; the time loop owns it.
#include "core/grid.hpp"
#include "core/particle_builder.hpp"
#include "core/scene.hpp"
#include "kernels/transfers.hpp"
#include "solvers/boundary_runtime.hpp"
#include "solvers/domain_decomposition.hpp"
#include "solvers/model_input.hpp"
#include <memory>

namespace ipg {

struct SimulationState {
  SceneDescription scene;
  Grid grid;
  Particles particles;
  std::vector<MaterialRange> materials;
  GridFields fields; // sized for the grid's active nodes by fit_grid
  std::unique_ptr<BoundaryRuntime> boundaries;
  ParticleBins bins;                 // for the coloured P2G; rebuilt at each step's positions
  std::shared_ptr<ModelInput> model; // the 3DGS model the particles came from, if any
  Vec3 gravity{{0, 0, 0}};
  // On more than one MPI rank: the slabs, and particles holds this rank's particles only.
  std::unique_ptr<DomainDecomposition> domain;
  long long global_particle_count = 0;

  // The particles come from the scene's 3DGS model when it has one (printing what the
  // preprocessing did when `verbose`), else from its shapes. On a communicator of
  // several ranks (MPI_COMM_WORLD unless given) rank 0 makes them (and alone holds
  // `model`) and each rank gets the particles of its slab.
  explicit SimulationState(const SceneDescription& description, bool verbose = false,
                           MPI_Comm comm = MPI_COMM_WORLD);
  bool is_root() const { return !domain || domain->is_root(); }
  // Moves particles to the ranks owning their cells (every step starts with it; nothing
  // on one rank) and finds the boundary conditions' particles among them again.
  void distribute();
  // The particles in input order, on rank 0 (collective; other ranks get an empty set).
  // On one rank it is a copy.
  Particles particles_in_input_order() const;
  // Over all ranks.
  double max_particle_speed() const;
  // sqrt((lambda + 2 mu) / rho) maximised over materials.
  double max_wave_speed() const;
  // CFL-limited explicit step: cfl * h / (c + |v|_max).
  double cfl_dt() const;
  // Stores the particles in the order the coloured scatter visits them (material range,
  // then grid block, ascending id within a block), so that the transfers read memory in
  // order; particles.id keeps each one's input index and the boundary conditions'
  // particle lists are found again. The bins visit particles in id order, so the
  // storage order changes no result.
  void sort_particles();
  // Every step starts with it, before an integrator saves anything: migration
  // (distribute) and, when the particles have moved across enough blocks since they
  // were sorted (scene.resort_breaks), sorting them again.
  void begin_step();
  // Fits the sparse grid (and the grid fields) to the particles where they are now and
  // bins them for the coloured P2G; returns the bins to pass to p2g_apic (null when the
  // scene asks for another scatter). Every step calls it after begin_step.
  const ParticleBins* fit_grid();
  int sorts = 0; // sort_particles calls after the constructor's

private:
  DeviceView<int*> by_id_, at_id_; // the stored particles in ascending id; scratch
  DeviceView<double*> permute_scratch_;
  void bin(); // bins at the current positions, visiting in id order
};

} // namespace ipg

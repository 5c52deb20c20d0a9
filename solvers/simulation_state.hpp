#pragma once
// Everything a run simulates: the scene, its grid and particles, and the runtime
// boundary conditions. Integrators work on it; the time loop owns it.
#include "core/grid.hpp"
#include "core/particle_builder.hpp"
#include "core/scene.hpp"
#include "solvers/boundary_runtime.hpp"
#include <memory>

namespace ipg {

struct SimulationState {
  SceneDescription scene;
  Grid grid;
  Particles particles;
  std::vector<MaterialRange> materials;
  GridFields fields;
  std::unique_ptr<BoundaryRuntime> boundaries;
  Vec3 gravity{{0, 0, 0}};

  explicit SimulationState(const SceneDescription& description);
  // sqrt((lambda + 2 mu) / rho) maximised over materials.
  double max_wave_speed() const;
  // CFL-limited explicit step: cfl * h / (c + |v|_max).
  double cfl_dt() const;
};

} // namespace ipg

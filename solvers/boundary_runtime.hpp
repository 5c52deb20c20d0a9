#pragma once
// The scene's boundary conditions at run time: which are active at time t, the
// particles each particle-level condition selected (once, from the initial
// positions), and the per-step particle operations (impulses, prescribed motion:
// translation, rotation about an axis, layers held until their release).
#include "core/grid.hpp"
#include "core/particles.hpp"
#include "core/scene.hpp"
#include "kernels/transfers.hpp"
#include <map>
#include <mpi.h>
#include <vector>

namespace ipg {

class BoundaryRuntime {
public:
  BoundaryRuntime(const SceneDescription& scene, const Particles& particles);
  // Finds the selected particles among `particles` again (by id) after they were
  // reordered or moved between ranks; the constructor selects from every particle.
  void select_local(const Particles& particles);
  // Rank 0's selections (made from every particle) on every rank of comm.
  void share_selections(MPI_Comm comm);

  // Pre-P2G particle operations for the step [t, t + dt): impulse forces and
  // prescribed velocities. Returns which particle-level conditions are active.
  // particles.external_force holds each impulse's mean force over the step (its
  // force times the share of the step its window covers), so the step delivers the
  // window's momentum whatever its length. impulse_lever places that momentum in
  // time: (t + dt - centroid of the covered window) / dt, 1 at the step's start, the
  // overlap-weighted mean when several impulses act (exact when they share a window).
  struct ParticleState {
    bool impulse = false;
    bool prescribed = false;
    double impulse_lever = 1.0;
  };
  ParticleState prepare_particles(Particles& particles, double t, double dt);

  // Grid conditions active at time t (device list and its length).
  const GridBoundaryList& grid_boundaries(double t, int& count);

private:
  struct Selection {
    BoundaryCondition condition;
    std::vector<int> ids;       // of the selected particles, ascending
    DeviceView<int*> particles; // their indices here
  };
  std::vector<BoundaryCondition> grid_conditions_;
  // release_particles_sequentially: the particles it holds and each one's release time.
  struct Release {
    BoundaryCondition condition;
    std::map<int, double> time_of_id; // the held particles' ids and release times
    DeviceView<int*> particles;       // their indices here
    DeviceView<double*> release_time;
  };
  std::vector<Selection> impulses_, translations_, rotations_;
  std::vector<Release> releases_;
  double base_dt_;
  bool impulse_was_active_ = false, prescribed_was_active_ = false;
  GridBoundaryList active_list_;
  std::vector<bool> active_mask_;
  int active_count_ = 0;
};

} // namespace ipg

#pragma once
// Particle <-> grid transfers (APIC) and the explicit grid update. The public
// functions take the shape function and materials at run time and dispatch to one
// kernel instantiation per (shape, material model) outside the particle loop.
#include "core/grid.hpp"
#include "core/math3.hpp"
#include "core/particles.hpp"
#include "core/scene.hpp"
#include <vector>

namespace ipg {

struct P2GOptions {
  bool stress_force = true;    // explicit: f_I -= V0 tau grad w
  bool external_force = false; // particles carry forces (impulses)
  bool acceleration = false;   // implicit: m_I a_I = sum w m_p a_p
  bool prescribed = false;     // enforce_particle_translation is active
  bool apic = true;            // false: PIC (C ignored)
};

// Zeroes the grid fields P2G accumulates into.
void clear_grid(GridFields& fields, const P2GOptions& options);

// Scatters mass, momentum (APIC), and per options stress and external forces,
// accelerations and prescribed-particle masses. Leaves momentum (not velocity).
void p2g_apic(const Grid& grid, ShapeFunction shape, const Particles& particles,
              const std::vector<MaterialRange>& materials, GridFields& fields, const P2GOptions& options);

// Grid boundary conditions in a kernel-friendly form (only those active now).
struct GridBoundary {
  int kind = 0; // BoundaryKind as int
  double point[3] = {0, 0, 0}, size[3] = {0, 0, 0}, normal[3] = {0, 0, 1};
  double velocity[3] = {0, 0, 0};
  int surface = 0; // SurfaceType as int
  double friction = 0;
  int layer_cells = 3;
};
using GridBoundaryList = DeviceView<GridBoundary*>;

// Explicit grid update: v = (p + dt f) / m + dt g, damping, prescribed-particle
// nodes, boundary conditions. Overwrites `momentum` with velocity.
void grid_update_explicit(const Grid& grid, GridFields& fields, double dt, const Vec3& gravity, double damping,
                          bool prescribed, const GridBoundaryList& boundaries, int boundary_count);

// Applies the boundary conditions to a grid velocity field in place (shared by both
// integrators' G2P paths).
void apply_grid_boundaries(const Grid& grid, const DeviceView<double*>& mass,
                           const DeviceView<double* [3]>& velocity, const GridBoundaryList& boundaries,
                           int boundary_count);

struct G2POptions {
  // Particle position advances by position_scale * sum w field_x; F by
  // (I + deformation_scale * sum field_F grad w^T) F.
  double position_scale = 1.0;
  double deformation_scale = 1.0;
  bool apic = true;
  bool store_acceleration = false; // a_p = sum w a_I (implicit)
  bool update_F = true;
  bool acceleration_only = false; // gather a_p only (consistent initial acceleration)
};

// Gathers grid velocity (and optional acceleration) to particles, updates C, F, x.
// `position_field` and `deformation_field` may alias `velocity` (explicit: dt v).
void g2p_apic(const Grid& grid, ShapeFunction shape, Particles& particles, const DeviceView<double* [3]>& velocity,
              const DeviceView<double* [3]>& position_field, const DeviceView<double* [3]>& deformation_field,
              const DeviceView<double* [3]>& acceleration, const G2POptions& options);

// Grid acceleration f / m + g from P2G's mass and force (into fields.acceleration).
void grid_acceleration(const Grid& grid, GridFields& fields, const Vec3& gravity);

// Clamps particles back into [h, lim - h]^3 (where the stencil fits); returns the
// clamped mass (the paper's BMF numerator). Non-finite positions count as clamped.
double clamp_particles_to_grid(const Grid& grid, Particles& particles);

// Diagnostics.
struct MomentumTotals {
  double mass = 0;
  Vec3 linear{{0, 0, 0}};
  Vec3 angular{{0, 0, 0}};
};
// Grid totals from momentum (is_velocity = false) or velocity (true) fields.
MomentumTotals grid_momentum(const Grid& grid, const GridFields& fields, bool is_velocity);
// Particle totals; APIC's angular momentum includes m_p eps : (C_p D_p)^T.
MomentumTotals particle_momentum(const Particles& particles, ShapeFunction shape, double h);
double max_particle_speed(const Particles& particles);

} // namespace ipg

namespace ipg {
// Total elastic energy sum V0 Psi(F) and kinetic energy (translational plus APIC's
// affine part 1/2 m tr(C D C^T)).
double elastic_energy(const Particles& particles, const std::vector<MaterialRange>& materials);
double kinetic_energy(const Particles& particles, ShapeFunction shape, double h);
} // namespace ipg

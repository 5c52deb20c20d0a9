// The stiff-impulse scene, modelled on PhysGaussian's ficus: a tall stiff plant
// (E = 2e6, nu = 0.4, density 200, a lighter crown of density 70) whose pot is held
// by a fixed cuboid, struck once sideways. Runs with either integrator:
//   stiff_impulse --integrator explicit|implicit [--dt S] [--out DIR]
// (scenes/stiff_impulse.json is the same scene for ipg-sim).
#include "drivers/driver_common.hpp"
#include <Tpetra_Core.hpp>

namespace {

ipg::SceneDescription stiff_impulse() {
  ipg::SceneDescription scene;
  scene.name = "stiff_impulse";
  scene.integrator = ipg::Integrator::Implicit; // --integrator explicit for the baseline
  scene.n_grid = 50;                            // h = 0.04, PhysGaussian's default grid
  scene.grid_lim = 2.0;
  scene.substep_dt = 1e-4;
  scene.frame_dt = 4e-2;
  scene.frame_num = 5;
  scene.grid_v_damping_scale = 0.9999;
  ipg::MaterialParams plant;
  plant.E = 2e6;
  plant.nu = 0.4;
  plant.density = 200;
  scene.materials = {plant};
  ipg::ShapeSource pot, stem, crown;
  pot.kind = ipg::ShapeKind::Box;
  pot.center = {1.0, 1.0, 0.4};
  pot.half_size = {0.16, 0.16, 0.12};
  stem.kind = ipg::ShapeKind::Cylinder;
  stem.center = {1.0, 1.0, 0.85};
  stem.radius = 0.06;
  stem.half_height = 0.35;
  stem.axis = 2;
  crown.kind = ipg::ShapeKind::Sphere;
  crown.center = {1.0, 1.0, 1.4};
  crown.radius = 0.28;
  for (ipg::ShapeSource* s : {&pot, &stem, &crown})
    s->particles_per_cell = 2;
  scene.shapes = {pot, stem, crown};
  ipg::MaterialRegion light_crown; // PhysGaussian's additional_material_params
  light_crown.center = {1.0, 1.0, 1.5};
  light_crown.half_size = {1.0, 1.0, 0.4};
  light_crown.E = 2e6;
  light_crown.nu = 0.4;
  light_crown.density = 70;
  scene.material_regions = {light_crown};
  ipg::BoundaryCondition fixed_pot;
  fixed_pot.kind = ipg::BoundaryKind::Cuboid;
  fixed_pot.point = {1.0, 1.0, 0.4};
  fixed_pot.size = {0.3, 0.3, 0.16};
  fixed_pot.velocity = {0, 0, 0};
  ipg::BoundaryCondition strike; // one base step of force on the crown
  strike.kind = ipg::BoundaryKind::ParticleImpulse;
  strike.has_box = true;
  strike.point = {1.0, 1.0, 1.4};
  strike.size = {0.3, 0.3, 0.3};
  strike.force = {-2.0, 0.0, 0.0};
  strike.num_dt = 1;
  ipg::BoundaryCondition walls;
  walls.kind = ipg::BoundaryKind::BoundingBox;
  scene.boundary_conditions = {fixed_pot, strike, walls};
  scene.output.render_png = true;
  return scene;
}

} // namespace

int main(int argc, char** argv) {
  Tpetra::ScopeGuard tpetra(&argc, &argv); // MPI and Kokkos
  const ipg::DriverArguments args = ipg::parse_driver_arguments(argc, argv, false, "out/stiff_impulse");
  return ipg::run_driver(stiff_impulse(), args);
}

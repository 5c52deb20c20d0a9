// The default scene: an elastic jelly cube dropped onto the domain floor.
#include "drivers/driver_common.hpp"
#include <Tpetra_Core.hpp>

namespace {

ipg::SceneDescription jelly_drop() {
  ipg::SceneDescription scene;
  scene.name = "jelly_drop";
  scene.n_grid = 32;
  scene.grid_lim = 2.0;
  scene.substep_dt = 1e-3;
  scene.frame_dt = 1.0 / 30.0;
  scene.frame_num = 30;
  scene.gravity = {0, 0, -9.8};
  ipg::MaterialParams jelly;
  jelly.E = 5e4;
  jelly.nu = 0.3;
  jelly.density = 1000;
  scene.materials = {jelly};
  ipg::ShapeSource cube;
  cube.kind = ipg::ShapeKind::Box;
  cube.center = {1.0, 1.0, 0.6};
  cube.half_size = {0.2, 0.2, 0.2};
  cube.particles_per_cell = 2;
  scene.shapes = {cube};
  ipg::BoundaryCondition walls;
  walls.kind = ipg::BoundaryKind::BoundingBox;
  scene.boundary_conditions = {walls};
  scene.output.render_png = true; // images/frame_NNNNNN.png: a side view of the drop
  return scene;
}

} // namespace

int main(int argc, char** argv) {
  Tpetra::ScopeGuard tpetra(&argc, &argv); // MPI and Kokkos
  const ipg::DriverArguments args = ipg::parse_driver_arguments(argc, argv, false, "out/jelly_drop");
  return ipg::run_driver(jelly_drop(), args);
}

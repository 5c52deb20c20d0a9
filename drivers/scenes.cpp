#include "drivers/scenes.hpp"
#include <stdexcept>

namespace ipg {
namespace {

ShapeSource box(Vec3d center, Vec3d half_size, int particles_per_cell) {
  ShapeSource s;
  s.kind = ShapeKind::Box;
  s.center = center;
  s.half_size = half_size;
  s.particles_per_cell = particles_per_cell;
  return s;
}

BoundaryCondition fixed_cuboid(Vec3d center, Vec3d half_size) {
  BoundaryCondition bc;
  bc.kind = BoundaryKind::Cuboid;
  bc.point = center;
  bc.size = half_size;
  bc.velocity = {0, 0, 0};
  return bc;
}

BoundaryCondition walls() {
  BoundaryCondition bc;
  bc.kind = BoundaryKind::BoundingBox;
  return bc;
}

// PhysGaussian's default grid (50 cells over 2 m, h = 0.04), its 1e-4 s base step
// and 0.04 s frames; the implicit integrator (drivers switch with --integrator).
SceneDescription paper_scene(const std::string& name, int frames) {
  SceneDescription scene;
  scene.name = name;
  scene.integrator = Integrator::Implicit;
  scene.n_grid = 50;
  scene.grid_lim = 2.0;
  scene.substep_dt = 1e-4;
  scene.frame_dt = 4e-2;
  scene.frame_num = frames;
  return scene;
}

MaterialParams jelly(double E, double nu, double density) {
  MaterialParams m;
  m.E = E;
  m.nu = nu;
  m.density = density;
  return m;
}

} // namespace

SceneDescription stiff_impulse_scene(int particles_per_cell) {
  SceneDescription scene = paper_scene("stiff_impulse", 5);
  scene.grid_v_damping_scale = 0.9999;
  scene.materials = {jelly(2e6, 0.4, 200)};
  ShapeSource pot = box({1.0, 1.0, 0.4}, {0.16, 0.16, 0.12}, particles_per_cell);
  ShapeSource stem, crown;
  stem.kind = ShapeKind::Cylinder;
  stem.center = {1.0, 1.0, 0.85};
  stem.radius = 0.06;
  stem.half_height = 0.35;
  stem.axis = 2;
  crown.kind = ShapeKind::Sphere;
  crown.center = {1.0, 1.0, 1.4};
  crown.radius = 0.28;
  stem.particles_per_cell = crown.particles_per_cell = particles_per_cell;
  scene.shapes = {pot, stem, crown};
  MaterialRegion light_crown; // PhysGaussian's additional_material_params
  light_crown.center = {1.0, 1.0, 1.5};
  light_crown.half_size = {1.0, 1.0, 0.4};
  light_crown.E = 2e6;
  light_crown.nu = 0.4;
  light_crown.density = 70;
  scene.material_regions = {light_crown};
  BoundaryCondition strike; // one base step of force on the crown
  strike.kind = BoundaryKind::ParticleImpulse;
  strike.has_box = true;
  strike.point = {1.0, 1.0, 1.4};
  strike.size = {0.3, 0.3, 0.3};
  strike.force = {-2.0, 0.0, 0.0};
  strike.num_dt = 1;
  scene.boundary_conditions = {fixed_cuboid({1.0, 1.0, 0.4}, {0.3, 0.3, 0.16}), strike, walls()};
  return scene;
}

SceneDescription pillow_drop_scene(int particles_per_cell) {
  SceneDescription scene = paper_scene("pillow_drop", 8); // 0.2 s of fall through 0.1 m, then the landing
  scene.gravity = {0, 0, -5};
  scene.materials = {jelly(1e4, 0.3, 2000)};
  scene.shapes = {box({1.0, 1.0, 0.6}, {0.3, 0.2, 0.1}, particles_per_cell)};
  // The slab: grid nodes of a fixed box whose top is at z = 0.4 (sticky contact).
  scene.boundary_conditions = {fixed_cuboid({1.0, 1.0, 0.3}, {0.8, 0.8, 0.1}), walls()};
  return scene;
}

SceneDescription bread_tear_scene(int particles_per_cell) {
  SceneDescription scene = paper_scene("bread_tear", 8);
  scene.materials = {jelly(2e3, 0.3, 200)};
  scene.shapes = {box({1.0, 1.0, 1.0}, {0.32, 0.16, 0.16}, particles_per_cell)};
  BoundaryCondition left, right; // the two hands: the outer 0.12 m of each end
  left.kind = right.kind = BoundaryKind::EnforceParticleTranslation;
  left.point = {0.74, 1.0, 1.0};
  right.point = {1.26, 1.0, 1.0};
  left.size = right.size = {0.06, 0.2, 0.2};
  left.velocity = {-0.2, 0, 0};
  right.velocity = {0.2, 0, 0};
  scene.boundary_conditions = {left, right, walls()};
  return scene;
}

std::vector<std::string> stability_scene_names() {
  return {"stiff_impulse", "pillow_drop", "bread_tear"};
}

SceneDescription stability_scene(const std::string& name, int particles_per_cell) {
  if (name == "stiff_impulse") return stiff_impulse_scene(particles_per_cell);
  if (name == "pillow_drop") return pillow_drop_scene(particles_per_cell);
  if (name == "bread_tear") return bread_tear_scene(particles_per_cell);
  throw std::invalid_argument("unknown scene '" + name + "' (stiff_impulse, pillow_drop, bread_tear)");
}

} // namespace ipg

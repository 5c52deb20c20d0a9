#include "drivers/scenes.hpp"
#include "core/scene_json.hpp"
#include <cstdlib>
#include <stdexcept>

namespace ipg {

std::string scene_directory() {
  if (const char* dir = std::getenv("IPG_SCENE_DIR"); dir && *dir) return dir;
  return IPG_DEFAULT_SCENE_DIR;
}

SceneDescription named_scene(const std::string& name, int particles_per_cell) {
  SceneDescription scene = load_scene_file(scene_directory() + "/" + name + ".json");
  if (particles_per_cell > 0) {
    for (ShapeSource& shape : scene.shapes)
      shape.particles_per_cell = particles_per_cell;
    validate_scene(scene);
  }
  return scene;
}

SceneDescription stiff_impulse_scene(int particles_per_cell) {
  return named_scene("stiff_impulse", particles_per_cell);
}
SceneDescription pillow_drop_scene(int particles_per_cell) {
  return named_scene("pillow_drop", particles_per_cell);
}
SceneDescription bread_tear_scene(int particles_per_cell) {
  return named_scene("bread_tear", particles_per_cell);
}

std::vector<std::string> stability_scene_names() {
  return {"stiff_impulse", "pillow_drop",     "bread_tear",    "metal_bend",     "sand_collapse",
          "foam_bend",     "plasticine_bend", "snow_collapse", "fluid_collapse", "ficus_physgaussian"};
}

SceneDescription stability_scene(const std::string& name, int particles_per_cell) {
  for (const std::string& known : stability_scene_names())
    if (name == known) return named_scene(name, particles_per_cell);
  throw std::invalid_argument("unknown scene '" + name +
                              "' (stiff_impulse, pillow_drop, bread_tear, metal_bend, sand_collapse, foam_bend, "
                              "plasticine_bend, snow_collapse, fluid_collapse, ficus_physgaussian with --model)");
}

} // namespace ipg

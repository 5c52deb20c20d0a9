#pragma once
// The scenes modelled on the paper's test scenes, built from primitive shapes (no
// 3DGS model needed), each defined once, in scenes/NAME.json: the drivers run those
// files, the benchmarks sweep them (IPG_SCENE_DIR overrides the directory).
//   stiff_impulse: PhysGaussian's ficus: a stiff plant (E = 2e6) with a fixed pot,
//                  struck once sideways.
//   pillow_drop:   pillow2sofa: a soft heavy cushion (E = 1e4, nu = 0.3, density
//                  2000) falling under g = -5 onto a fixed slab.
//   bread_tear:    bread: a soft block (E = 2e3, nu = 0.3, density 200) whose ends
//                  are pulled apart at +-0.2 m/s.
//   metal_bend:    a metal cantilever (E = 1e7, yield stress 1.5e5 Pa) clamped at one
//                  end, bending plastically under gravity (PhysGaussian's bent plane).
//   sand_collapse: a sand column (friction angle 30 degrees) collapsing onto a sticky
//                  floor (PhysGaussian's collapsing wolf).
//   foam_bend, plasticine_bend: metal_bend's cantilever as foam (plastic viscosity
//                  2e4 Pa s) and as plasticine (softening 5e5 Pa).
//   snow_collapse: sand_collapse's column as snow (E = 1.4e5, density 400, xi = 10).
//   fluid_collapse: the column as a fluid (bulk from E = 2e5, viscosity 1 Pa s) on a
//                  slip floor (a dam break).
#include "core/scene.hpp"
#include <string>
#include <vector>

namespace ipg {

// The scene directory: $IPG_SCENE_DIR, else the source tree's scenes/.
std::string scene_directory();
// scenes/NAME.json; particles_per_cell > 0 replaces every shape's (per axis).
SceneDescription named_scene(const std::string& name, int particles_per_cell = 0);

// `particles_per_cell` per axis: 2 is the drivers' resolution (the files'), 1 the benchmarks'.
SceneDescription stiff_impulse_scene(int particles_per_cell = 2);
SceneDescription pillow_drop_scene(int particles_per_cell = 2);
SceneDescription bread_tear_scene(int particles_per_cell = 2);

// By name, for the benchmark tools; throws std::invalid_argument on an unknown one.
SceneDescription stability_scene(const std::string& name, int particles_per_cell);
std::vector<std::string> stability_scene_names();

} // namespace ipg

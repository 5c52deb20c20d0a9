// Scene JSON reading: PhysGaussian files parse unchanged, and every mistake stops the
// run with a SceneError naming the key.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/scene_json.hpp"

namespace ipg {
namespace {

using json = nlohmann::json;

// The example of docs/PHYSGAUSSIAN_CONFIG.md, verbatim.
const char* const kFicus = R"({"opacity_threshold": 0.02, "rotation_degree": [0.0], "rotation_axis": [0],
 "substep_dt": 1e-4, "frame_dt": 4e-2, "frame_num": 125,
 "nu": 0.4, "E": 2e6, "material": "jelly", "density": 200, "g": [0,0,0],
 "grid_v_damping_scale": 0.9999, "rpic_damping": 0.0,
 "boundary_conditions": [
   {"type": "cuboid", "point": [1,1,0.5], "size": [0.5,0.5,0.28],
    "velocity": [0,0,0], "start_time": 0, "end_time": 1e3, "reset": 1},
   {"type": "particle_impulse", "force": [-1.8e-1,0.0,0.0], "num_dt": 1, "start_time": 0}],
 "additional_material_params": [
   {"point": [1.0,1.0,1.5], "size": [1.0,1.0,0.5], "nu": 0.4, "E": 2e6, "density": 70}]})";

// A small runnable scene that each error test breaks in one place.
json jelly_drop() {
  return json::parse(R"({
    "name": "jelly_drop", "substep_dt": 1e-3, "frame_dt": 0.0333333, "frame_num": 30,
    "n_grid": 32, "grid_lim": 2.0, "material": "jelly", "E": 5e4, "nu": 0.3, "density": 1000,
    "g": [0, 0, -9.8],
    "particles": [{"shape": "box", "center": [1, 1, 0.5], "half_size": [0.15, 0.15, 0.15],
                   "particles_per_cell": 2}],
    "boundary_conditions": [{"type": "bounding_box"}]})");
}

// The SceneError parsing `text` raises (a test failure if it raises none).
SceneError error_of(const std::string& text) {
  try {
    parse_scene_json(text);
  } catch (const SceneError& error) {
    return error;
  }
  ADD_FAILURE() << "no SceneError for: " << text;
  return SceneError("(none)", "");
}

SceneError error_of(const char* text) {
  return error_of(std::string(text));
}
SceneError error_of(const json& scene) {
  return error_of(scene.dump());
}

bool contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

// Scene files live next to this test's directory; run the test from the repository
// root (or build with -DIPG_SOURCE_DIR=...) to find them.
std::string repository_file(const std::string& relative) {
#ifdef IPG_SOURCE_DIR
  return std::string(IPG_SOURCE_DIR) + "/" + relative;
#else
  std::string here = __FILE__;
  const auto slash = here.find_last_of('/');
  const std::string test_dir = slash == std::string::npos ? "." : here.substr(0, slash);
  return test_dir + "/../" + relative;
#endif
}

bool file_exists(const std::string& path) {
  return std::ifstream(path).good();
}

TEST(SceneJson, FicusExampleParses) {
  const SceneDescription scene = parse_scene_json(kFicus);
  EXPECT_DOUBLE_EQ(scene.substep_dt, 1e-4);
  EXPECT_DOUBLE_EQ(scene.frame_dt, 4e-2);
  EXPECT_EQ(scene.frame_num, 125);
  EXPECT_EQ(scene.steps_per_frame(), 400);
  EXPECT_EQ(scene.n_grid, 50); // PhysGaussian's defaults
  EXPECT_DOUBLE_EQ(scene.grid_lim, 2.0);

  ASSERT_EQ(scene.materials.size(), 1u);
  EXPECT_EQ(scene.materials[0].name, "jelly");
  EXPECT_DOUBLE_EQ(scene.materials[0].E, 2e6);
  EXPECT_DOUBLE_EQ(scene.materials[0].nu, 0.4);
  EXPECT_DOUBLE_EQ(scene.materials[0].density, 200.0);
  EXPECT_EQ(scene.gravity, (Vec3d{0, 0, 0}));
  EXPECT_DOUBLE_EQ(scene.grid_v_damping_scale, 0.9999);
  EXPECT_DOUBLE_EQ(scene.rpic_damping, 0.0);
  EXPECT_TRUE(scene.shapes.empty());

  ASSERT_EQ(scene.boundary_conditions.size(), 2u);
  const BoundaryCondition& pot = scene.boundary_conditions[0];
  EXPECT_EQ(pot.kind, BoundaryKind::Cuboid);
  EXPECT_EQ(pot.point, (Vec3d{1, 1, 0.5}));
  EXPECT_EQ(pot.size, (Vec3d{0.5, 0.5, 0.28}));
  EXPECT_EQ(pot.velocity, (Vec3d{0, 0, 0}));
  EXPECT_DOUBLE_EQ(pot.start_time, 0.0);
  EXPECT_DOUBLE_EQ(pot.end_time, 1e3);
  EXPECT_TRUE(pot.reset);

  const BoundaryCondition& push = scene.boundary_conditions[1];
  EXPECT_EQ(push.kind, BoundaryKind::ParticleImpulse);
  EXPECT_EQ(push.force, (Vec3d{-0.18, 0, 0}));
  EXPECT_EQ(push.num_dt, 1);
  EXPECT_DOUBLE_EQ(push.start_time, 0.0);
  EXPECT_FALSE(push.has_box);

  ASSERT_EQ(scene.material_regions.size(), 1u);
  const MaterialRegion& leaves = scene.material_regions[0];
  EXPECT_EQ(leaves.center, (Vec3d{1, 1, 1.5}));
  EXPECT_EQ(leaves.half_size, (Vec3d{1, 1, 0.5}));
  EXPECT_DOUBLE_EQ(leaves.E, 2e6);
  EXPECT_DOUBLE_EQ(leaves.nu, 0.4);
  EXPECT_DOUBLE_EQ(leaves.density, 70.0);
}

TEST(SceneJson, SceneFilesLoad) {
  const std::string ficus_path = repository_file("scenes/ficus_physgaussian.json");
  const std::string jelly_path = repository_file("scenes/jelly_drop.json");
  if (!file_exists(ficus_path) || !file_exists(jelly_path))
    GTEST_SKIP() << "scene files not found from " << ficus_path;

  const SceneDescription ficus = load_scene_file(ficus_path);
  EXPECT_EQ(ficus.steps_per_frame(), 400);
  EXPECT_EQ(ficus.boundary_conditions.size(), 2u);

  const SceneDescription jelly = load_scene_file(jelly_path);
  EXPECT_EQ(jelly.name, "jelly_drop");
  EXPECT_EQ(jelly.n_grid, 32);
  EXPECT_EQ(jelly.gravity, (Vec3d{0, 0, -9.8}));
  ASSERT_EQ(jelly.shapes.size(), 1u);
  EXPECT_EQ(jelly.shapes[0].kind, ShapeKind::Box);
  EXPECT_EQ(jelly.shapes[0].half_size, (Vec3d{0.2, 0.2, 0.2}));
  EXPECT_EQ(jelly.shapes[0].particles_per_cell, 2);
  ASSERT_EQ(jelly.boundary_conditions.size(), 1u);
  EXPECT_EQ(jelly.boundary_conditions[0].kind, BoundaryKind::BoundingBox);
  EXPECT_EQ(jelly.steps_per_frame(), 33);
}

TEST(SceneJson, RescaledStepKeepsImpulseWindowAndDampingPerSecond) {
  json text = jelly_drop();
  text["substep_dt"] = 1e-4;
  text["grid_v_damping_scale"] = 0.9999;
  text["boundary_conditions"] = {{{"type", "particle_impulse"}, {"force", {-2.0, 0.0, 0.0}}, {"num_dt", 1}}};
  SceneDescription scene = parse_scene_json(text.dump());
  rescale_time_step(scene, 2e-3);
  EXPECT_DOUBLE_EQ(scene.substep_dt, 2e-3);
  // The window stays one old step long in seconds, with the same force.
  EXPECT_DOUBLE_EQ(scene.boundary_conditions[0].force[0], -2.0);
  EXPECT_DOUBLE_EQ(scene.boundary_conditions[0].duration, 1e-4);
  // 20 steps of 0.9999 become one: the same decay over 2e-3 s.
  EXPECT_NEAR(scene.grid_v_damping_scale, std::pow(0.9999, 20), 1e-15);
  scene.grid_v_damping_scale = 1.0; // no damping stays none
  rescale_time_step(scene, 1e-3);
  EXPECT_EQ(scene.grid_v_damping_scale, 1.0);
}

TEST(SceneJson, MissingGravityMeansNone) {
  json scene = jelly_drop();
  scene.erase("g");
  EXPECT_EQ(parse_scene_json(scene.dump()).gravity, (Vec3d{0, 0, 0}));
}

TEST(SceneJson, ScalarGravityIsRejected) {
  json scene = jelly_drop();
  scene["g"] = 9.8;
  EXPECT_EQ(error_of(scene).key, "g");
}

TEST(SceneJson, MalformedJsonGivesBytePosition) {
  const SceneError error = error_of(R"({"E": 1e5, "nu": })");
  EXPECT_EQ(error.key, "(json)");
  EXPECT_TRUE(contains(error.what(), "byte 18")) << error.what();
}

TEST(SceneJson, TopLevelMustBeAnObject) {
  EXPECT_EQ(error_of("[1, 2]").key, "(json)");
}

TEST(SceneJson, HugeNumberIsNotFinite) {
  const SceneError error = error_of(R"({"E": 1e999})");
  EXPECT_EQ(error.key, "E");
  const SceneError nested = error_of(R"({"g": [0, 0, -1e999]})");
  EXPECT_EQ(nested.key, "g[2]");
}

TEST(SceneJson, DuplicateKeyIsAnError) {
  EXPECT_EQ(error_of(R"({"E": 1e5, "nu": 0.3, "E": 2e5})").key, "E");
  EXPECT_EQ(error_of(R"({"boundary_conditions": [{"type": "bounding_box"},
      {"type": "cuboid", "point": [1,1,1], "point": [1,1,1], "size": [1,1,1], "velocity": [0,0,0]}]})")
                .key,
            "boundary_conditions[1].point");
}

TEST(SceneJson, UnknownKeyIsAnErrorWithSuggestion) {
  json scene = jelly_drop();
  scene["substep_dtt"] = 1e-4;
  const SceneError error = error_of(scene);
  EXPECT_EQ(error.key, "substep_dtt");
  EXPECT_TRUE(contains(error.what(), "did you mean 'substep_dt'")) << error.what();
}

TEST(SceneJson, UnknownKeyInsideNestedObjects) {
  json scene = jelly_drop();
  scene["boundary_conditions"].push_back(
      {{"type", "cuboid"}, {"point", {1, 1, 1}}, {"size", {1, 1, 1}}, {"velocity", {0, 0, 0}}, {"rest", 1}});
  const SceneError error = error_of(scene);
  EXPECT_EQ(error.key, "boundary_conditions[1].rest");
  EXPECT_TRUE(contains(error.what(), "did you mean 'reset'")) << error.what();

  json shape_typo = jelly_drop();
  shape_typo["particles"][0]["centre"] = {1, 1, 1};
  EXPECT_EQ(error_of(shape_typo).key, "particles[0].centre");

  json wrong_kind = jelly_drop();
  wrong_kind["particles"][0]["radius"] = 0.1; // a box has no radius
  const SceneError kind_error = error_of(wrong_kind);
  EXPECT_EQ(kind_error.key, "particles[0].radius");
  EXPECT_TRUE(contains(kind_error.what(), "does not apply to shape 'box'")) << kind_error.what();

  json implicit_typo = jelly_drop();
  implicit_typo["implicit"] = {{"betta", 0.25}};
  EXPECT_EQ(error_of(implicit_typo).key, "implicit.betta");
}

TEST(SceneJson, UnknownKeysBecomeWarningsWhenAllowed) {
  json scene = jelly_drop();
  scene["substep_dtt"] = 1e-4;
  scene["particles"][0]["colour"] = "red";
  std::vector<std::string> warnings;
  const SceneDescription parsed = parse_scene_json(scene.dump(), /*allow_unknown_keys=*/true, &warnings);
  EXPECT_DOUBLE_EQ(parsed.substep_dt, 1e-3); // the typo did not take effect
  ASSERT_EQ(warnings.size(), 2u);
  EXPECT_TRUE(contains(warnings[0], "particles[0].colour")) << warnings[0];
  EXPECT_TRUE(contains(warnings[1], "substep_dtt")) << warnings[1];
  EXPECT_TRUE(contains(warnings[1], "substep_dt'")) << warnings[1];
}

TEST(SceneJson, PreprocessingKeysAreRead) {
  json scene = jelly_drop();
  scene["particle_filling"] = {{"n_grid", 200},
                               {"max_partciels_per_cell", 3},
                               {"density_threshold", 5.0},
                               {"search_exclude_direction", 1},
                               {"ray_cast_direction", 2},
                               {"max_particles_num", 5000},
                               {"boundary", {0.5, 1.5, 0.5, 1.5, 0.2, 1.8}},
                               {"visualize", true}};
  scene["sim_area"] = {-1, 1, -1, 1, -1, 1};
  scene["opacity_threshold"] = 0.02;
  scene["rotation_degree"] = {90.0, -30.0};
  scene["rotation_axis"] = {0, 2};
  scene["scale"] = 0.8;
  std::vector<std::string> warnings;
  const SceneDescription parsed = parse_scene_json(scene.dump(), false, &warnings);
  EXPECT_TRUE(warnings.empty());
  const ModelPreprocessing& pre = parsed.preprocessing;
  EXPECT_DOUBLE_EQ(pre.opacity_threshold, 0.02);
  EXPECT_EQ(pre.rotation_axis, (std::vector<int>{0, 2}));
  EXPECT_EQ(pre.rotation_degree, (std::vector<double>{90.0, -30.0}));
  EXPECT_TRUE(pre.has_sim_area);
  EXPECT_DOUBLE_EQ(pre.sim_area[5], 1.0);
  EXPECT_DOUBLE_EQ(pre.scale, 0.8);
  ASSERT_TRUE(pre.particle_filling.has_value());
  const ParticleFillingSettings& filling = *pre.particle_filling;
  EXPECT_EQ(filling.n_grid, 200);
  EXPECT_EQ(filling.max_particles_per_cell, 3); // the misspelt key of PhysGaussian's files
  EXPECT_EQ(filling.search_exclude_direction, 1);
  EXPECT_EQ(filling.ray_cast_direction, 2);
  EXPECT_EQ(filling.max_particles_num, 5000);
  EXPECT_TRUE(filling.has_boundary);
  EXPECT_DOUBLE_EQ(filling.boundary[4], 0.2);
  EXPECT_TRUE(filling.visualize);

  // PhysGaussian's defaults: a filling grid of 4 x n_grid; -1 means no direction.
  json defaults = jelly_drop();
  defaults["particle_filling"] = {{"search_exclude_direction", -1}, {"ray_cast_direction", -1}};
  const SceneDescription with_defaults = parse_scene_json(defaults.dump());
  EXPECT_EQ(with_defaults.preprocessing.particle_filling->n_grid, 4 * with_defaults.n_grid);
  EXPECT_EQ(with_defaults.preprocessing.particle_filling->search_exclude_direction, -1);
  EXPECT_DOUBLE_EQ(with_defaults.preprocessing.particle_filling->density_threshold, 5.0);

  scene["particle_filling"]["max_particles_per_cell"] = 2; // both spellings, disagreeing
  EXPECT_EQ(error_of(scene).key, "particle_filling.max_particles_per_cell");
  scene["particle_filling"]["max_particles_per_cell"] = 3; // agreeing
  EXPECT_NO_THROW(parse_scene_json(scene.dump()));
  scene["particle_filling"]["max_partcles_per_cell"] = 1;
  EXPECT_EQ(error_of(scene).key, "particle_filling.max_partcles_per_cell");
}

TEST(SceneJson, BadPreprocessingValuesNameTheKey) {
  auto key_of = [](const char* key, json value) {
    json scene = jelly_drop();
    scene[key] = std::move(value);
    return error_of(scene).key;
  };
  EXPECT_EQ(key_of("sim_area", {0, 1, 0, 1, 0}), "sim_area");
  EXPECT_EQ(key_of("sim_area", {0, 1, 1, 0, 0, 1}), "sim_area"); // empty on y
  EXPECT_EQ(key_of("scale", -1.0), "scale");
  EXPECT_EQ(key_of("rotation_axis", {3}), "rotation_axis[0]");
  EXPECT_EQ(key_of("rotation_degree", {10.0}), "rotation_axis"); // no matching axis
  json scene = jelly_drop();
  scene["particle_filling"] = {{"ray_cast_direction", 6}};
  EXPECT_EQ(error_of(scene).key, "particle_filling.ray_cast_direction");
  scene["particle_filling"] = {{"n_grid", 0}};
  EXPECT_EQ(error_of(scene).key, "particle_filling.n_grid");
  scene["particle_filling"] = {{"boundary", {0, 2, 0, 2, 1, 1}}};
  EXPECT_EQ(error_of(scene).key, "particle_filling.boundary");
}

TEST(SceneJson, CameraKeysAndRenderOutputAreReadAndChecked) {
  json scene = jelly_drop();
  scene["mpm_space_viewpoint_center"] = {1, 1.2, 1};
  scene["mpm_space_vertical_upward_axis"] = {0, 0, 1};
  scene["default_camera_index"] = -1;
  scene["init_azimuthm"] = -76.8;
  scene["init_elevation"] = 5;
  scene["init_radius"] = 2.5;
  scene["move_camera"] = true;
  scene["delta_a"] = 0.5;
  scene["output"] = {{"render_img", true}, {"compile_video", true}, {"white_bg", true},
                     {"image_width", 320}, {"image_height", 240},   {"fov_degrees", 40}};
  std::vector<std::string> warnings;
  const SceneDescription parsed = parse_scene_json(scene.dump(), false, &warnings);
  EXPECT_TRUE(warnings.empty());
  EXPECT_EQ(parsed.camera.viewpoint_center, (Vec3d{1, 1.2, 1}));
  EXPECT_EQ(parsed.camera.default_camera_index, -1);
  EXPECT_TRUE(parsed.camera.has_orbit);
  EXPECT_EQ(parsed.camera.init_azimuth, -76.8);
  EXPECT_EQ(parsed.camera.init_radius, 2.5);
  EXPECT_TRUE(parsed.camera.move_camera);
  EXPECT_EQ(parsed.camera.delta_a, 0.5);
  EXPECT_TRUE(parsed.output.render_img && parsed.output.compile_video && parsed.output.white_bg);
  EXPECT_EQ(parsed.output.image_width, 320);
  EXPECT_EQ(parsed.output.fov_degrees, 40);

  json bad = scene;
  bad.erase("init_radius"); // the orbit camera needs all three
  EXPECT_EQ(error_of(bad).key, "default_camera_index");
  bad = scene;
  bad["init_radius"] = 0;
  EXPECT_EQ(error_of(bad).key, "init_radius");
  bad = scene;
  bad["mpm_space_vertical_upward_axis"] = {0, 0, 0};
  EXPECT_EQ(error_of(bad).key, "mpm_space_vertical_upward_axis");
  bad = scene;
  bad["output"]["fov_degrees"] = 180;
  EXPECT_EQ(error_of(bad).key, "output.fov_degrees");
  bad = scene;
  bad["output"]["image_width"] = -4;
  EXPECT_EQ(error_of(bad).key, "output.image_width");
  bad = scene;
  bad["output"]["render_img"] = false; // a video of no images
  EXPECT_EQ(error_of(bad).key, "output.compile_video");
}

TEST(SceneJson, UnknownMaterial) {
  json scene = jelly_drop();
  scene["material"] = "rubber";
  const SceneError error = error_of(scene);
  EXPECT_EQ(error.key, "material");
  EXPECT_TRUE(contains(error.what(), "jelly, metal, sand")) << error.what();
}

TEST(SceneJson, EveryPhysGaussianMaterialParsesWithItsParameters) {
  for (const char* name : {"metal", "sand", "foam", "snow", "plasticine", "fluid"}) {
    json scene = jelly_drop();
    scene["material"] = name;
    scene["yield_stress"] = 1e4;
    const SceneDescription parsed = parse_scene_json(scene.dump());
    EXPECT_NE(plasticity_of(parsed.materials[0]), Plasticity::None) << name;
  }
  json sand = jelly_drop();
  sand["material"] = "sand";
  sand["friction_angle"] = 30;
  sand["cohesion"] = 50;
  sand["volume_correction"] = false;
  const PlasticParameters q = plastic_parameters(parse_scene_json(sand.dump()).materials[0]);
  EXPECT_NEAR(q.friction_alpha, std::sqrt(2.0 / 3.0) * 2 * 0.5 / 2.5, 1e-12);
  EXPECT_DOUBLE_EQ(q.cohesion, 50);
  EXPECT_FALSE(q.volume_correction);
  json snow = jelly_drop();
  snow["material"] = "snow";
  snow["critical_compression"] = 0.03;
  snow["critical_stretch"] = 0.01;
  snow["xi"] = 8;
  const PlasticParameters s = plastic_parameters(parse_scene_json(snow.dump()).materials[0]);
  EXPECT_DOUBLE_EQ(s.critical_compression, 0.03);
  EXPECT_DOUBLE_EQ(s.critical_stretch, 0.01);
  EXPECT_DOUBLE_EQ(s.snow_hardening, 8);
  // PhysGaussian's hardening switch gates xi for metal.
  json metal = jelly_drop();
  metal["material"] = "metal";
  metal["yield_stress"] = 1e4;
  metal["xi"] = 0.1;
  EXPECT_DOUBLE_EQ(plastic_parameters(parse_scene_json(metal.dump()).materials[0]).hardening_xi, 0.0);
  metal["hardening"] = 1;
  EXPECT_DOUBLE_EQ(plastic_parameters(parse_scene_json(metal.dump()).materials[0]).hardening_xi, 0.1);
}

// PhysGaussian's material boxes may name a material of their own (a sand base under
// a jelly top, say): it joins the scene's materials with the region's plastic keys.
TEST(SceneJson, MaterialRegionsMayNameAMaterial) {
  json scene = jelly_drop();
  scene["additional_material_params"] = {{{"point", {1, 1, 0.4}},
                                          {"size", {1, 1, 0.05}},
                                          {"E", 3e5},
                                          {"nu", 0.3},
                                          {"material", "sand"},
                                          {"friction_angle", 35}}};
  const SceneDescription parsed = parse_scene_json(scene.dump());
  ASSERT_EQ(parsed.materials.size(), 2u);
  EXPECT_EQ(parsed.material_regions[0].material, 1);
  EXPECT_EQ(plasticity_of(parsed.materials[1]), Plasticity::DruckerPrager);
  EXPECT_DOUBLE_EQ(parsed.materials[1].friction_angle, 35);
  EXPECT_EQ(plasticity_of(parsed.materials[0]), Plasticity::None);
}

TEST(SceneJson, BadPlasticParametersAreRefused) {
  auto key_of = [](json scene) { return error_of(scene).key; };
  json metal = jelly_drop();
  metal["material"] = "metal"; // no yield_stress
  EXPECT_EQ(key_of(metal), "yield_stress");
  json sand = jelly_drop();
  sand["material"] = "sand";
  sand["friction_angle"] = 95;
  EXPECT_EQ(key_of(sand), "friction_angle");
  json snow = jelly_drop();
  snow["material"] = "snow";
  snow["critical_compression"] = 1.5;
  EXPECT_EQ(key_of(snow), "critical_compression");
  json foam = jelly_drop();
  foam["material"] = "foam";
  foam["plastic_viscosity"] = -1;
  EXPECT_EQ(key_of(foam), "plastic_viscosity");
  json unknown = jelly_drop();
  unknown["material"] = "rubber";
  EXPECT_TRUE(contains(error_of(unknown).what(), "unknown material 'rubber'"));
  json extra = jelly_drop();
  extra["materials"] = {{{"material", "plasma"}}};
  EXPECT_EQ(key_of(extra), "materials[0].material");
  json energy = jelly_drop();
  energy["material"] = "sand";
  energy["integrator"] = "implicit";
  energy["implicit"] = {{"merit", "energy"}};
  EXPECT_EQ(key_of(energy), "implicit.merit");
}

TEST(SceneJson, ExtraMaterialsInheritTheTopLevelOne) {
  json scene = jelly_drop();
  scene["materials"] = {{{"E", 2e5}, {"elastic_model", "neo_hookean"}}};
  scene["particles"][0]["material"] = 1;
  const SceneDescription parsed = parse_scene_json(scene.dump());
  ASSERT_EQ(parsed.materials.size(), 2u);
  EXPECT_DOUBLE_EQ(parsed.materials[1].E, 2e5);
  EXPECT_DOUBLE_EQ(parsed.materials[1].density, 1000.0);
  EXPECT_EQ(parsed.materials[1].elastic_model, ElasticModel::NeoHookean);
  EXPECT_EQ(parsed.shapes[0].material, 1);

  scene["particles"][0]["material"] = 2;
  EXPECT_EQ(error_of(scene).key, "particles[0].material");
}

TEST(SceneJson, NegativeYoungsModulus) {
  json scene = jelly_drop();
  scene["E"] = -1.0;
  EXPECT_EQ(error_of(scene).key, "E");

  json region = json::parse(kFicus);
  region["additional_material_params"][0]["E"] = 0;
  EXPECT_EQ(error_of(region).key, "additional_material_params[0].E");
}

TEST(SceneJson, IncompressiblePoissonRatio) {
  json scene = jelly_drop();
  scene["nu"] = 0.5;
  const SceneError error = error_of(scene);
  EXPECT_EQ(error.key, "nu");
  EXPECT_TRUE(contains(error.what(), "incompressible")) << error.what();

  scene["nu"] = -0.1;
  EXPECT_EQ(error_of(scene).key, "nu");
}

TEST(SceneJson, NonPositiveTimeSteps) {
  json zero = jelly_drop();
  zero["substep_dt"] = 0.0;
  EXPECT_EQ(error_of(zero).key, "substep_dt");

  json negative = jelly_drop();
  negative["frame_dt"] = -0.1;
  EXPECT_EQ(error_of(negative).key, "frame_dt");

  json frames = jelly_drop();
  frames["frame_num"] = -1;
  EXPECT_EQ(error_of(frames).key, "frame_num");
}

TEST(SceneJson, ShapeOutsideTheGrid) {
  json scene = jelly_drop();
  scene["particles"][0]["center"] = {1, 1, 0.1}; // bottom at -0.05
  const SceneError error = error_of(scene);
  EXPECT_EQ(error.key, "particles[0]");
  EXPECT_TRUE(contains(error.what(), "stencil must fit in the grid")) << error.what();

  json bad_extent = jelly_drop();
  bad_extent["particles"][0]["half_size"] = {0.1, 0.0, 0.1};
  EXPECT_EQ(error_of(bad_extent).key, "particles[0].half_size[1]");
}

TEST(SceneJson, WrongVectorLength) {
  json gravity = jelly_drop();
  gravity["g"] = {0, -9.8};
  const SceneError error = error_of(gravity);
  EXPECT_EQ(error.key, "g");
  EXPECT_TRUE(contains(error.what(), "3-vector")) << error.what();

  json velocity = jelly_drop();
  velocity["boundary_conditions"].push_back(
      {{"type", "cuboid"}, {"point", {1, 1, 1}}, {"size", {1, 1, 1}}, {"velocity", {0, 0}}});
  EXPECT_EQ(error_of(velocity).key, "boundary_conditions[1].velocity");
}

TEST(SceneJson, WrongValueType) {
  json scene = jelly_drop();
  scene["E"] = "stiff";
  EXPECT_EQ(error_of(scene).key, "E");

  json element = jelly_drop();
  element["g"] = {0, "down", 0};
  EXPECT_EQ(error_of(element).key, "g[1]");

  json fraction = jelly_drop();
  fraction["n_grid"] = 32.5;
  EXPECT_EQ(error_of(fraction).key, "n_grid");
}

TEST(SceneJson, BoundaryConditionTypes) {
  json unknown = jelly_drop();
  unknown["boundary_conditions"][0]["type"] = "bounding_ball";
  const SceneError error = error_of(unknown);
  EXPECT_EQ(error.key, "boundary_conditions[0].type");
  EXPECT_TRUE(contains(error.what(), "bounding_box")) << error.what();

  // PhysGaussian's particle conditions parse with their keys ...
  json rotation = jelly_drop();
  rotation["boundary_conditions"][0] = {{"type", "enforce_particle_velocity_rotation"},
                                        {"point", {1, 1, 0.5}},
                                        {"normal", {0, 0, 2}},
                                        {"half_height_and_radius", {0.1, 0.2}},
                                        {"rotation_scale", 3.0},
                                        {"translation_scale", 0.5},
                                        {"start_time", 0},
                                        {"end_time", 1}};
  const BoundaryCondition spin = parse_scene_json(rotation.dump()).boundary_conditions[0];
  EXPECT_EQ(spin.kind, BoundaryKind::EnforceParticleVelocityRotation);
  EXPECT_DOUBLE_EQ(spin.normal[2], 1.0);
  EXPECT_DOUBLE_EQ(spin.half_height, 0.1);
  EXPECT_DOUBLE_EQ(spin.radius, 0.2);
  EXPECT_DOUBLE_EQ(spin.rotation_scale, 3.0);
  EXPECT_DOUBLE_EQ(spin.translation_scale, 0.5);
  json release = jelly_drop();
  release["boundary_conditions"][0] = {{"type", "release_particles_sequentially"},
                                       {"normal", {1, 0, 0}},
                                       {"start_position", 1.5},
                                       {"end_position", 0.5},
                                       {"num_layers", 10},
                                       {"start_time", 0},
                                       {"end_time", 1.5}};
  const BoundaryCondition layers = parse_scene_json(release.dump()).boundary_conditions[0];
  EXPECT_EQ(layers.kind, BoundaryKind::ReleaseParticlesSequentially);
  EXPECT_EQ(layers.num_layers, 10);
  EXPECT_DOUBLE_EQ(layers.start_position, 1.5);
  // ... and refuse what they cannot mean.
  release["boundary_conditions"][0]["normal"] = {1, 1, 0};
  EXPECT_EQ(error_of(release).key, "boundary_conditions[0].normal");
  release["boundary_conditions"][0]["normal"] = {1, 0, 0};
  release["boundary_conditions"][0]["num_layers"] = 0;
  EXPECT_EQ(error_of(release).key, "boundary_conditions[0].num_layers");
  rotation["boundary_conditions"][0]["half_height_and_radius"] = {0.1};
  EXPECT_EQ(error_of(rotation).key, "boundary_conditions[0].half_height_and_radius");

  json missing = jelly_drop();
  missing["boundary_conditions"][0] = {{"point", {1, 1, 1}}};
  EXPECT_EQ(error_of(missing).key, "boundary_conditions[0].type");
}

TEST(SceneJson, SurfaceColliderAndTimeWindows) {
  json scene = jelly_drop();
  scene["boundary_conditions"].push_back({{"type", "surface_collider"},
                                          {"point", {1, 1, 0.1}},
                                          {"normal", {0, 0, 2}},
                                          {"surface", "slip"},
                                          {"friction", 0.3},
                                          {"start_time", 0.0},
                                          {"end_time", 1e3}});
  const SceneDescription parsed = parse_scene_json(scene.dump());
  const BoundaryCondition& floor = parsed.boundary_conditions[1];
  EXPECT_EQ(floor.kind, BoundaryKind::SurfaceCollider);
  EXPECT_EQ(floor.surface, SurfaceType::Slip);
  EXPECT_EQ(floor.normal, (Vec3d{0, 0, 1})); // normalised
  EXPECT_DOUBLE_EQ(floor.friction, 0.3);

  json backwards = scene;
  backwards["boundary_conditions"][1]["start_time"] = 2e3;
  EXPECT_EQ(error_of(backwards).key, "boundary_conditions[1].end_time");

  json sticky = scene;
  sticky["boundary_conditions"][1]["surface"] = "sticky";
  EXPECT_EQ(error_of(sticky).key, "boundary_conditions[1].friction");

  json zero_normal = scene;
  zero_normal["boundary_conditions"][1]["normal"] = {0, 0, 0};
  EXPECT_EQ(error_of(zero_normal).key, "boundary_conditions[1].normal");

  json impulse = jelly_drop();
  impulse["boundary_conditions"].push_back({{"type", "particle_impulse"}, {"force", {1, 0, 0}}, {"num_dt", 0}});
  EXPECT_EQ(error_of(impulse).key, "boundary_conditions[1].num_dt");
}

TEST(SceneJson, ImplicitAndOutputSettings) {
  json scene = jelly_drop();
  scene["integrator"] = "implicit";
  scene["shape_function"] = "cubic";
  scene["implicit"] = {{"beta", 0.3},
                       {"gamma", 0.6},
                       {"jvp", "fd"},
                       {"preconditioner", "ilu"},
                       {"ilu_level", 1},
                       {"max_newton", 12},
                       {"acceleration", "carried"},
                       {"jacobian_product", "matrix_free"},
                       {"krylov", "cg"},
                       {"jacobian_update", "converging"},
                       {"forcing_safeguard", 0.25}};
  scene["output"] = {{"write_xdmf", false}, {"png_size", 512}};
  const SceneDescription parsed = parse_scene_json(scene.dump());
  EXPECT_EQ(parsed.integrator, Integrator::Implicit);
  EXPECT_EQ(parsed.shape_function, ShapeFunction::CubicBSpline);
  EXPECT_DOUBLE_EQ(parsed.implicit.beta, 0.3);
  EXPECT_DOUBLE_EQ(parsed.implicit.gamma, 0.6);
  EXPECT_EQ(parsed.implicit.jvp, "fd");
  EXPECT_EQ(parsed.implicit.preconditioner, "ilu");
  EXPECT_EQ(parsed.implicit.ilu_level, 1);
  EXPECT_EQ(parsed.implicit.max_newton, 12);
  EXPECT_EQ(parsed.implicit.acceleration, "carried");
  EXPECT_EQ(parsed.implicit.jacobian_product, "matrix_free");
  EXPECT_EQ(parsed.implicit.krylov, "cg");
  EXPECT_EQ(parse_scene_json(jelly_drop().dump()).implicit.krylov, "auto");
  EXPECT_EQ(parsed.implicit.jacobian_update, "converging");
  EXPECT_EQ(parse_scene_json(jelly_drop().dump()).implicit.jacobian_update, "auto");
  EXPECT_DOUBLE_EQ(parsed.implicit.forcing_safeguard, 0.25);
  EXPECT_DOUBLE_EQ(parse_scene_json(jelly_drop().dump()).implicit.forcing_safeguard, 0.5);
  EXPECT_FALSE(parsed.output.write_xdmf);
  EXPECT_EQ(parsed.output.png_size, 512);

  json render = scene;
  render["output"]["png_size"] = 4;
  EXPECT_EQ(error_of(render).key, "output.png_size");

  json split = scene;
  EXPECT_EQ(parse_scene_json(split.dump()).decomposition, "slabs");
  split["decomposition"] = "bisection";
  EXPECT_EQ(parse_scene_json(split.dump()).decomposition, "bisection");
  split["decomposition"] = "zoltan";
  EXPECT_EQ(error_of(split).key, "decomposition");

  json beta = scene;
  beta["implicit"]["beta"] = 0.0;
  EXPECT_EQ(error_of(beta).key, "implicit.beta");
  json gamma = scene;
  gamma["implicit"]["gamma"] = 0.4;
  EXPECT_EQ(error_of(gamma).key, "implicit.gamma");
  json jacobian_update = scene;
  jacobian_update["implicit"]["jacobian_update"] = "sometimes";
  EXPECT_EQ(error_of(jacobian_update).key, "implicit.jacobian_update");
  for (double invalid : {-0.1, 1.0}) {
    json safeguard = scene;
    safeguard["implicit"]["forcing_safeguard"] = invalid;
    EXPECT_EQ(error_of(safeguard).key, "implicit.forcing_safeguard");
  }
  json preconditioner = scene;
  preconditioner["implicit"]["preconditioner"] = "multigrid";
  EXPECT_EQ(error_of(preconditioner).key, "implicit.preconditioner");
  json acceleration = scene;
  acceleration["implicit"]["acceleration"] = "carry";
  EXPECT_EQ(error_of(acceleration).key, "implicit.acceleration");
  json old_key = scene; // renamed when recomputing became the default
  old_key["implicit"]["recompute_acceleration"] = true;
  EXPECT_EQ(error_of(old_key).key, "implicit.recompute_acceleration");
  json product = scene; // the assembled product is the exact tangent, not FD
  product["implicit"]["jacobian_product"] = "assembled";
  EXPECT_EQ(error_of(product).key, "implicit.jacobian_product");
  json krylov = scene;
  krylov["implicit"]["krylov"] = "bicgstab";
  EXPECT_EQ(error_of(krylov).key, "implicit.krylov");
  json integrator = scene;
  integrator["integrator"] = "semi_implicit";
  EXPECT_EQ(error_of(integrator).key, "integrator");
}

TEST(SceneJson, StepsPerFrameRoundsAndIsAtLeastOne) {
  SceneDescription scene;
  scene.frame_dt = 1.0 / 30.0;
  scene.substep_dt = 1e-3;
  EXPECT_EQ(scene.steps_per_frame(), 33);
  scene.substep_dt = 1.0;
  EXPECT_EQ(scene.steps_per_frame(), 1);
}

TEST(SceneJson, ValidateSceneChecksComposedScenes) {
  SceneDescription scene;
  EXPECT_NO_THROW(validate_scene(scene));
  scene.gravity[1] = std::nan("");
  try {
    validate_scene(scene);
    FAIL() << "NaN gravity accepted";
  } catch (const SceneError& error) {
    EXPECT_EQ(error.key, "g[1]");
  }
  scene = SceneDescription{};
  scene.n_grid = 3;
  EXPECT_THROW(validate_scene(scene), SceneError);
}

TEST(SceneFile, MissingFile) {
  const std::string path = "/nonexistent/scene.json";
  try {
    load_scene_file(path);
    FAIL() << "missing file loaded";
  } catch (const SceneError& error) {
    EXPECT_EQ(error.key, path);
  }
}

TEST(SceneFile, MalformedFileNamesTheFile) {
  const std::string path = ::testing::TempDir() + "ipg_malformed_scene.json";
  std::ofstream(path) << "{\"E\": 1e5,\n \"nu\" 0.3}";
  try {
    load_scene_file(path);
    FAIL() << "malformed file loaded";
  } catch (const SceneError& error) {
    EXPECT_EQ(error.key, path);
    EXPECT_TRUE(contains(error.what(), "byte")) << error.what();
  }
  std::remove(path.c_str());
}

} // namespace
} // namespace ipg

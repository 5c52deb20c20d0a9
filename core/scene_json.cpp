// Scene files in JSON.
//
// PhysGaussian keys (docs/PHYSGAUSSIAN_CONFIG.md), read as PhysGaussian reads them:
//   time       substep_dt, frame_dt, frame_num
//   grid       n_grid, grid_lim
//   material   material, E, nu, density, g (3-vector; missing = no gravity),
//              yield_stress, hardening, xi, friction_angle, plastic_viscosity, softening,
//              rpic_damping, grid_v_damping_scale,
//              additional_material_params [{point, size, E, nu, density?, material?
//              with its plastic keys}] (a region naming a material gets it)
//   boundary_conditions [{type, ...}] with type bounding_box, surface_collider, cuboid,
//              particle_impulse, enforce_particle_translation,
//              enforce_particle_velocity_rotation {point, normal,
//              half_height_and_radius, rotation_scale, translation_scale},
//              release_particles_sequentially {normal (an axis), start_position,
//              end_position, num_layers, start_time, end_time}.
//   3DGS-model preprocessing (used when the particles come from a model, --model):
//              opacity_threshold, rotation_degree, rotation_axis, sim_area, scale,
//              particle_filling {n_grid, density_threshold, search_threshold,
//              search_exclude_direction, ray_cast_direction, max_particles_num,
//              max_partciels_per_cell (sic) or max_particles_per_cell, boundary,
//              smooth, visualize}.
//   camera     mpm_space_viewpoint_center, mpm_space_vertical_upward_axis,
//              default_camera_index (>= 0: that camera of the model's cameras.json;
//              -1: the orbit camera), show_hint, init_azimuthm (sic), init_elevation,
//              init_radius, move_camera, delta_a, delta_e, delta_r (per frame).
//   Accepted without effect: pic_damping (PhysGaussian reads it, its solver does not
//              use it).
//   Missing keys take PhysGaussian's defaults, so its files behave the same here:
//   E = 1e5, frame_dt = 1e-2, frame_num = 100 (the others match scene.hpp).
//   Flags may be written true/false or 0/1 (PhysGaussian writes "reset": 1).
//
// Our own keys:
//   "name"            string, used for output names
//   "integrator"      "explicit" | "implicit"
//   "auto_substep"    bool: explicit runs sub-step to a CFL-safe dt
//   "cfl_number"      number in (0, 1]
//   "shape_function"  "quadratic" | "cubic" (B-spline)
//   "decomposition"   "slabs" | "bisection": the boxes of cells of several MPI ranks
//   "elastic_model"   "fixed_corotated" | "neo_hookean" (of the top-level material)
//   material keys     "cohesion" (sand, Pa), "volume_correction" (sand, default true),
//                     "critical_compression", "critical_stretch" (snow), "viscosity" (fluid, Pa s)
//   "particles"       [{"shape": "box" | "sphere" | "cylinder", "center",
//                       "half_size" (box), "radius" (sphere, cylinder),
//                       "half_height", "axis" 0|1|2 (cylinder), "particles_per_cell",
//                       "velocity", "material" (index into the materials, default 0)}]
//   "materials"       [{"material", "E", "nu", "density", "elastic_model", plastic
//                       parameters}]: extra materials, indices 1, 2, ... (index 0 is
//                       the top-level material); missing fields are copied from it.
//   "implicit"        {beta, gamma, kinematics, jvp, fd_scale, acceleration, predictor, project_spd,
//                      preconditioner, ilu_level, jacobian_product,
//                      forcing, linear_tolerance, forcing_initial_tolerance, forcing_safeguard, atol, rtol,
//                      max_newton, krylov, gmres_restart, gmres_max_iters, gmres_orthogonalization,
//                      merit, preconditioner_update, jacobian_update, parameter_file, max_step_halvings,
//                      easy_steps_to_grow}: the fields of ImplicitSettings
//   "output"          {write_frames, write_xdmf, write_ply, ply_format (binary |
//                      big_endian | ascii), render_png, png_size (the side-view
//                      preview), render_img, compile_video, white_bg, image_width,
//                      image_height, fov_degrees (the splat render; 0: the camera's),
//                      checkpoint_every (frames; 0: none), on_write_error (stop |
//                      continue)}
//   "model"           a 3DGS model (.ply or model folder), relative to the scene
//                     file's directory; --model on the command line overrides it
//   in a bounding_box boundary condition: "layer_cells" (wall layer width in cells)
//
// Boundary conditions: geometry keys PhysGaussian requires are required here too
// (cuboid: point, size, velocity; particle_impulse: force; enforce_particle_translation:
// point, size, velocity; surface_collider: point, normal); times, surface ("sticky"
// default), friction, reset and num_dt are optional. A surface_collider normal is
// normalised. A particle_impulse without point/size acts on all particles; with only
// one of them the other defaults to [1, 1, 1], as in PhysGaussian.
//
// Any other key is a typo until proven otherwise: an error (with the closest known
// key suggested), or a warning when unknown keys are allowed. Duplicate keys are errors.
#include "core/scene_json.hpp"

#include <algorithm>
#include <climits>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <set>
#include <sstream>
#include <utility>

#include <nlohmann/json.hpp>

namespace ipg {
namespace {

using json = nlohmann::json;

std::string child_path(const std::string& parent, const std::string& key) {
  return parent.empty() ? key : parent + "." + key;
}

std::string element_path(const std::string& parent, std::size_t index) {
  return parent + "[" + std::to_string(index) + "]";
}

// nlohmann prefixes its messages with "[json.exception.xxx.nnn] "; users need the rest.
std::string strip_exception_tag(const std::string& message) {
  const auto end_of_tag = message.find("] ");
  return end_of_tag == std::string::npos ? message : message.substr(end_of_tag + 2);
}

// ---------------------------------------------------------------------------------
// Parsing the text, tracking the key path so errors raised by the parser itself
// (duplicate keys, numbers too large for a double) can name it.

class ParsePosition {
public:
  bool on_event(json::parse_event_t event, const json& parsed) {
    switch (event) {
    case json::parse_event_t::object_start:
      frames_.push_back(Frame{false, {}, 0, {}});
      break;
    case json::parse_event_t::array_start:
      frames_.push_back(Frame{true, {}, 0, {}});
      break;
    case json::parse_event_t::key: {
      Frame& object = frames_.back();
      object.key = parsed.get<std::string>();
      // nlohmann keeps the last of duplicate keys; a silently dropped value is a bug.
      if (!object.keys_seen.insert(object.key).second)
        throw SceneError(path(), "duplicate key '" + object.key + "'");
      break;
    }
    case json::parse_event_t::object_end:
    case json::parse_event_t::array_end:
      frames_.pop_back();
      element_done();
      break;
    case json::parse_event_t::value:
      element_done();
      break;
    }
    return true;
  }

  std::string path() const {
    std::string result;
    for (const Frame& frame : frames_) {
      if (frame.is_array)
        result = element_path(result, frame.index);
      else if (!frame.key.empty())
        result = child_path(result, frame.key);
    }
    return result;
  }

private:
  struct Frame {
    bool is_array;
    std::string key;   // objects: the key being parsed
    std::size_t index; // arrays: the element being parsed
    std::set<std::string> keys_seen;
  };

  void element_done() {
    if (!frames_.empty() && frames_.back().is_array) ++frames_.back().index;
  }

  std::vector<Frame> frames_;
};

json parse_json_text(const std::string& text, const std::string& source) {
  ParsePosition position;
  auto track = [&position](int /*depth*/, json::parse_event_t event, json& parsed) {
    return position.on_event(event, parsed);
  };
  try {
    return json::parse(text, track);
  } catch (const json::parse_error& error) {
    throw SceneError(source, "malformed JSON at byte " + std::to_string(error.byte) + ": " +
                                 strip_exception_tag(error.what()));
  } catch (const json::out_of_range& error) {
    // 1e999 does not fit a double; JSON has no inf/NaN, so this is a typo or a bug.
    const std::string key = position.path();
    throw SceneError(key.empty() ? source : key,
                     strip_exception_tag(error.what()) + " (numbers must be finite doubles)");
  } catch (const json::exception& error) {
    throw SceneError(source, "invalid JSON: " + strip_exception_tag(error.what()));
  }
}

// ---------------------------------------------------------------------------------
// Typed access to values; each error names the key path.

[[noreturn]] void type_error(const std::string& path, const std::string& expected, const json& value) {
  std::string shown = value.dump();
  if (shown.size() > 60) shown = shown.substr(0, 57) + "...";
  throw SceneError(path, "expected " + expected + ", got " + value.type_name() + " " + shown);
}

double to_number(const json& value, const std::string& path) {
  if (!value.is_number()) type_error(path, "a number", value);
  const double number = value.get<double>();
  if (!std::isfinite(number)) throw SceneError(path, "must be a finite number");
  return number;
}

int to_int(const json& value, const std::string& path) {
  if (!value.is_number()) type_error(path, "an integer", value);
  const double number = value.get<double>();
  if (std::floor(number) != number) type_error(path, "an integer", value);
  if (number < INT_MIN || number > INT_MAX) throw SceneError(path, "integer out of range: " + value.dump());
  return static_cast<int>(number);
}

bool to_bool(const json& value, const std::string& path) {
  if (value.is_boolean()) return value.get<bool>();
  if (value.is_number_integer()) {
    const auto flag = value.get<long long>();
    if (flag == 0 || flag == 1) return flag == 1;
  }
  type_error(path, "true/false (or 0/1)", value);
}

std::string to_string(const json& value, const std::string& path) {
  if (!value.is_string()) type_error(path, "a string", value);
  return value.get<std::string>();
}

Vec3d to_vec3(const json& value, const std::string& path) {
  if (!value.is_array()) type_error(path, "a 3-vector [x, y, z]", value);
  if (value.size() != 3)
    throw SceneError(path, "expected a 3-vector [x, y, z], got " + std::to_string(value.size()) + " element(s)");
  Vec3d result{};
  for (std::size_t axis = 0; axis < 3; ++axis)
    result[axis] = to_number(value[axis], element_path(path, axis));
  return result;
}

const json& require_array(const json& value, const std::string& path) {
  if (!value.is_array()) type_error(path, "a list [...]", value);
  return value;
}

template <class Enum>
Enum lookup(const std::string& name, const std::vector<std::pair<std::string, Enum>>& table,
            const std::string& path, const std::string& what) {
  std::string valid;
  for (const auto& [candidate, value] : table) {
    if (name == candidate) return value;
    valid += (valid.empty() ? "" : ", ") + candidate;
  }
  throw SceneError(path, "unknown " + what + " '" + name + "'; valid: " + valid);
}

// ---------------------------------------------------------------------------------
// Unknown keys.

std::size_t edit_distance(const std::string& a, const std::string& b) {
  std::vector<std::size_t> previous(b.size() + 1), current(b.size() + 1);
  for (std::size_t j = 0; j <= b.size(); ++j)
    previous[j] = j;
  for (std::size_t i = 1; i <= a.size(); ++i) {
    current[0] = i;
    for (std::size_t j = 1; j <= b.size(); ++j) {
      const std::size_t substitution = previous[j - 1] + (a[i - 1] == b[j - 1] ? 0 : 1);
      current[j] = std::min({previous[j] + 1, current[j - 1] + 1, substitution});
    }
    std::swap(previous, current);
  }
  return previous[b.size()];
}

// The known key closest to `key`, or "" when none is close enough to be a likely typo.
std::string closest_key(const std::string& key, const std::set<std::string>& known) {
  std::string best;
  std::size_t best_distance = std::max<std::size_t>(2, key.size() / 2) + 1;
  for (const std::string& candidate : known) {
    const std::size_t distance = edit_distance(key, candidate);
    if (distance < best_distance) {
      best = candidate;
      best_distance = distance;
    }
  }
  return best;
}

struct UnknownKeyPolicy {
  bool allow = false;
  std::vector<std::string>* warnings = nullptr;

  void warn(const std::string& text) const {
    if (warnings)
      warnings->push_back(text);
    else
      std::cerr << "warning: " << text << "\n";
  }
};

// Reads the fields of one JSON object. Every key looked up (present or not) counts as
// known, so finish() can report the keys nobody asked for: typos.
class ObjectReader {
public:
  ObjectReader(const json& object, std::string path, const UnknownKeyPolicy& policy)
      : object_(object), path_(std::move(path)), policy_(policy) {
    if (!object_.is_object()) type_error(path_.empty() ? "(json)" : path_, "an object {...}", object_);
  }

  std::string path(const std::string& key) const { return child_path(path_, key); }

  const json* find(const std::string& key) {
    known_.insert(key);
    const auto found = object_.find(key);
    return found == object_.end() ? nullptr : &*found;
  }

  const json& require(const std::string& key) {
    const json* value = find(key);
    if (!value) throw SceneError(path(key), "required key is missing");
    return *value;
  }

  // Keys we recognise but do not simulate.
  void accept(std::initializer_list<const char*> keys) { known_.insert(keys.begin(), keys.end()); }

  void read(const std::string& key, double& out) {
    if (const json* value = find(key)) out = to_number(*value, path(key));
  }
  void read(const std::string& key, int& out) {
    if (const json* value = find(key)) out = to_int(*value, path(key));
  }
  void read(const std::string& key, bool& out) {
    if (const json* value = find(key)) out = to_bool(*value, path(key));
  }
  void read(const std::string& key, std::string& out) {
    if (const json* value = find(key)) out = to_string(*value, path(key));
  }
  void read(const std::string& key, Vec3d& out) {
    if (const json* value = find(key)) out = to_vec3(*value, path(key));
  }

  template <class T> void read_required(const std::string& key, T& out) {
    require(key);
    read(key, out);
  }

  // Reports keys never looked up. Keys in `other_kinds_keys` belong to sibling kinds
  // (a "radius" in a box) and get a more helpful message than "unknown".
  void finish(const std::string& kind = {}, const std::set<std::string>& other_kinds_keys = {}) const {
    std::string first_bad_path, problems;
    for (auto entry = object_.begin(); entry != object_.end(); ++entry) {
      const std::string& key = entry.key();
      if (known_.count(key)) continue;
      std::string problem;
      if (other_kinds_keys.count(key)) {
        problem = "key '" + key + "' does not apply to " + kind;
      } else {
        problem = "unknown key '" + key + "'";
        const std::string suggestion = closest_key(key, known_);
        problem += suggestion.empty() ? " (no similar known key)" : " (did you mean '" + suggestion + "'?)";
      }
      if (policy_.allow) {
        policy_.warn(path(key) + ": " + problem + "; ignored");
        continue;
      }
      if (first_bad_path.empty()) first_bad_path = path(key);
      problems += (problems.empty() ? "" : "; ") + problem;
    }
    if (!problems.empty())
      throw SceneError(first_bad_path, problems + " (allowing unknown keys turns this into a warning)");
  }

private:
  const json& object_;
  std::string path_;
  const UnknownKeyPolicy& policy_;
  std::set<std::string> known_;
};

// ---------------------------------------------------------------------------------
// The parts of a scene.

std::vector<double> to_number_list(const json& value, const std::string& path) {
  std::vector<double> numbers;
  const json& list = require_array(value, path);
  for (std::size_t i = 0; i < list.size(); ++i)
    numbers.push_back(to_number(list[i], element_path(path, i)));
  return numbers;
}

void read_material(ObjectReader& reader, MaterialParams& material) {
  reader.read("material", material.name);
  if (const json* model = reader.find("elastic_model")) {
    material.elastic_model = lookup<ElasticModel>(
        to_string(*model, reader.path("elastic_model")),
        {{"fixed_corotated", ElasticModel::FixedCorotated}, {"neo_hookean", ElasticModel::NeoHookean}},
        reader.path("elastic_model"), "elastic model");
  }
  reader.read("E", material.E);
  reader.read("nu", material.nu);
  reader.read("density", material.density);
  reader.read("yield_stress", material.yield_stress);
  reader.read("hardening", material.hardening);
  reader.read("xi", material.xi);
  reader.read("friction_angle", material.friction_angle);
  reader.read("plastic_viscosity", material.plastic_viscosity);
  reader.read("softening", material.softening);
  reader.read("cohesion", material.cohesion);
  reader.read("volume_correction", material.volume_correction);
  reader.read("critical_compression", material.critical_compression);
  reader.read("critical_stretch", material.critical_stretch);
  reader.read("viscosity", material.viscosity);
}

// A region that names a `material` adds that material (the top-level one's
// parameters, overridden by the region's own plastic keys) to scene.materials.
MaterialRegion read_material_region(const json& value, const std::string& path, const UnknownKeyPolicy& policy,
                                    SceneDescription& scene) {
  ObjectReader reader(value, path, policy);
  MaterialRegion region;
  region.density = scene.materials[0].density; // PhysGaussian's default when density is omitted
  reader.read_required("point", region.center);
  reader.read_required("size", region.half_size);
  reader.read_required("E", region.E);
  reader.read_required("nu", region.nu);
  reader.read("density", region.density);
  if (reader.find("material")) {
    MaterialParams material = scene.materials[0];
    read_material(reader, material);
    region.material = static_cast<int>(scene.materials.size());
    scene.materials.push_back(material);
  }
  reader.finish();
  return region;
}

ShapeSource read_shape(const json& value, const std::string& path, const UnknownKeyPolicy& policy) {
  ObjectReader reader(value, path, policy);
  ShapeSource shape;
  std::string kind_name;
  reader.read_required("shape", kind_name);
  shape.kind = lookup<ShapeKind>(
      kind_name, {{"box", ShapeKind::Box}, {"sphere", ShapeKind::Sphere}, {"cylinder", ShapeKind::Cylinder}},
      reader.path("shape"), "shape");
  reader.read("center", shape.center);
  reader.read("particles_per_cell", shape.particles_per_cell);
  reader.read("velocity", shape.velocity);
  reader.read("material", shape.material);
  switch (shape.kind) {
  case ShapeKind::Box:
    reader.read("half_size", shape.half_size);
    break;
  case ShapeKind::Sphere:
    reader.read("radius", shape.radius);
    break;
  case ShapeKind::Cylinder:
    reader.read("radius", shape.radius);
    reader.read("half_height", shape.half_height);
    reader.read("axis", shape.axis);
    break;
  }
  reader.finish("shape '" + kind_name + "'", {"half_size", "radius", "half_height", "axis"});
  return shape;
}

Vec3d normalized(const Vec3d& v, const std::string& path) {
  const double length = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
  if (!(length > 0.0)) throw SceneError(path, "must not be the zero vector");
  return {v[0] / length, v[1] / length, v[2] / length};
}

BoundaryCondition read_boundary(const json& value, const std::string& path, const UnknownKeyPolicy& policy) {
  ObjectReader reader(value, path, policy);
  std::string type;
  reader.read_required("type", type);
  const std::string type_path = reader.path("type");
  BoundaryCondition bc;
  bc.kind =
      lookup<BoundaryKind>(type,
                           {{"bounding_box", BoundaryKind::BoundingBox},
                            {"surface_collider", BoundaryKind::SurfaceCollider},
                            {"cuboid", BoundaryKind::Cuboid},
                            {"particle_impulse", BoundaryKind::ParticleImpulse},
                            {"enforce_particle_translation", BoundaryKind::EnforceParticleTranslation},
                            {"enforce_particle_velocity_rotation", BoundaryKind::EnforceParticleVelocityRotation},
                            {"release_particles_sequentially", BoundaryKind::ReleaseParticlesSequentially}},
                           type_path, "boundary condition type");
  switch (bc.kind) {
  case BoundaryKind::BoundingBox:
    reader.read("layer_cells", bc.layer_cells);
    break;
  case BoundaryKind::SurfaceCollider: {
    reader.read_required("point", bc.point);
    reader.read_required("normal", bc.normal);
    bc.normal = normalized(bc.normal, reader.path("normal"));
    if (const json* surface = reader.find("surface")) {
      const std::string surface_path = reader.path("surface");
      const std::string name = to_string(*surface, surface_path);
      // PhysGaussian's "cut" is a hard-coded special case for one of its demos.
      if (name == "cut") throw SceneError(surface_path, "surface 'cut' is not supported yet");
      bc.surface = lookup<SurfaceType>(
          name,
          {{"sticky", SurfaceType::Sticky}, {"slip", SurfaceType::Slip}, {"separate", SurfaceType::Separate}},
          surface_path, "surface");
    }
    reader.read("friction", bc.friction);
    reader.read("start_time", bc.start_time);
    reader.read("end_time", bc.end_time);
    break;
  }
  case BoundaryKind::Cuboid:
    reader.read_required("point", bc.point);
    reader.read_required("size", bc.size);
    reader.read_required("velocity", bc.velocity);
    reader.read("start_time", bc.start_time);
    reader.read("end_time", bc.end_time);
    reader.read("reset", bc.reset);
    break;
  case BoundaryKind::ParticleImpulse:
    reader.read_required("force", bc.force);
    reader.read("num_dt", bc.num_dt);
    reader.read("start_time", bc.start_time);
    bc.has_box = reader.find("point") || reader.find("size");
    if (bc.has_box) {
      bc.point = bc.size = Vec3d{1, 1, 1};
      reader.read("point", bc.point);
      reader.read("size", bc.size);
    }
    break;
  case BoundaryKind::EnforceParticleTranslation:
    reader.read_required("point", bc.point);
    reader.read_required("size", bc.size);
    reader.read_required("velocity", bc.velocity);
    reader.read("start_time", bc.start_time);
    reader.read("end_time", bc.end_time);
    break;
  case BoundaryKind::EnforceParticleVelocityRotation: {
    reader.read_required("point", bc.point);
    reader.read_required("normal", bc.normal);
    bc.normal = normalized(bc.normal, reader.path("normal"));
    const std::string extent_path = reader.path("half_height_and_radius");
    const std::vector<double> extent = to_number_list(reader.require("half_height_and_radius"), extent_path);
    if (extent.size() != 2) throw SceneError(extent_path, "expected [half_height, radius]");
    bc.half_height = extent[0];
    bc.radius = extent[1];
    reader.read("rotation_scale", bc.rotation_scale);
    reader.read("translation_scale", bc.translation_scale);
    reader.read("start_time", bc.start_time);
    reader.read("end_time", bc.end_time);
    break;
  }
  case BoundaryKind::ReleaseParticlesSequentially:
    reader.read_required("normal", bc.normal);
    bc.normal = normalized(bc.normal, reader.path("normal"));
    reader.read_required("start_position", bc.start_position);
    reader.read_required("end_position", bc.end_position);
    reader.read("num_layers", bc.num_layers);
    reader.read("start_time", bc.start_time);
    reader.read_required("end_time", bc.end_time);
    break;
  }
  reader.finish("boundary condition type '" + type + "'",
                {"point", "size", "normal", "velocity", "force", "surface", "friction", "start_time", "end_time",
                 "num_dt", "reset", "layer_cells", "half_height_and_radius", "rotation_scale", "translation_scale",
                 "start_position", "end_position", "num_layers"});
  return bc;
}

void read_implicit(const json& value, ImplicitSettings& implicit, const UnknownKeyPolicy& policy) {
  for (const char* old_key : {"carry_acceleration", "recompute_acceleration"})
    if (value.is_object() && value.contains(old_key))
      throw SceneError(
          std::string("implicit.") + old_key,
          "this key was replaced by \"acceleration\": \"recompute\" (the default), \"carried\" or \"zero\"");
  ObjectReader reader(value, "implicit", policy);
  reader.read("beta", implicit.beta);
  reader.read("gamma", implicit.gamma);
  reader.read("kinematics", implicit.kinematics);
  reader.read("jvp", implicit.jvp);
  reader.read("fd_scale", implicit.fd_scale);
  reader.read("acceleration", implicit.acceleration);
  reader.read("predictor", implicit.predictor);
  reader.read("project_spd", implicit.project_spd);
  reader.read("preconditioner", implicit.preconditioner);
  reader.read("ilu_level", implicit.ilu_level);
  reader.read("jacobian_product", implicit.jacobian_product);
  reader.read("forcing", implicit.forcing);
  reader.read("linear_tolerance", implicit.linear_tolerance);
  reader.read("forcing_initial_tolerance", implicit.forcing_initial_tolerance);
  reader.read("forcing_safeguard", implicit.forcing_safeguard);
  reader.read("atol", implicit.atol);
  reader.read("rtol", implicit.rtol);
  reader.read("max_newton", implicit.max_newton);
  reader.read("gmres_restart", implicit.gmres_restart);
  reader.read("gmres_max_iters", implicit.gmres_max_iters);
  reader.read("gmres_orthogonalization", implicit.gmres_orthogonalization);
  reader.read("krylov", implicit.krylov);
  reader.read("merit", implicit.merit);
  reader.read("preconditioner_update", implicit.preconditioner_update);
  reader.read("jacobian_update", implicit.jacobian_update);
  reader.read("parameter_file", implicit.parameter_file);
  reader.read("max_step_halvings", implicit.max_step_halvings);
  reader.read("easy_steps_to_grow", implicit.easy_steps_to_grow);
  reader.finish();
}

void read_output(const json& value, OutputSettings& output, const UnknownKeyPolicy& policy) {
  ObjectReader reader(value, "output", policy);
  reader.read("write_frames", output.write_frames);
  reader.read("write_xdmf", output.write_xdmf);
  reader.read("write_ply", output.write_ply);
  if (const json* format = reader.find("ply_format")) {
    output.ply_format = to_string(*format, reader.path("ply_format"));
    if (output.ply_format != "binary" && output.ply_format != "big_endian" && output.ply_format != "ascii")
      throw SceneError(reader.path("ply_format"),
                       "expected binary, big_endian or ascii, got '" + output.ply_format + "'");
  }
  reader.read("render_png", output.render_png);
  reader.read("png_size", output.png_size);
  reader.read("render_img", output.render_img);
  reader.read("compile_video", output.compile_video);
  reader.read("white_bg", output.white_bg);
  reader.read("image_width", output.image_width);
  reader.read("image_height", output.image_height);
  reader.read("fov_degrees", output.fov_degrees);
  reader.read("checkpoint_every", output.checkpoint_every);
  if (const json* policy_value = reader.find("on_write_error")) {
    output.on_write_error = to_string(*policy_value, reader.path("on_write_error"));
    if (output.on_write_error != "stop" && output.on_write_error != "continue")
      throw SceneError(reader.path("on_write_error"),
                       "expected stop or continue, got '" + output.on_write_error + "'");
  }
  reader.finish();
}

// A box [xmin, xmax, ymin, ymax, zmin, zmax] with min < max on every axis.
std::array<double, 6> to_box(const json& value, const std::string& path) {
  const std::vector<double> numbers = to_number_list(value, path);
  if (numbers.size() != 6)
    throw SceneError(path, "expected [xmin, xmax, ymin, ymax, zmin, zmax], got " + std::to_string(numbers.size()) +
                               " number(s)");
  std::array<double, 6> box{};
  for (int axis = 0; axis < 3; ++axis) {
    box[2 * axis] = numbers[2 * axis];
    box[2 * axis + 1] = numbers[2 * axis + 1];
    if (!(box[2 * axis] < box[2 * axis + 1]))
      throw SceneError(path, "empty box: min >= max on axis " + std::to_string(axis));
  }
  return box;
}

int to_direction(const json& value, const std::string& path) {
  const int direction = to_int(value, path);
  if (direction < -1 || direction > 5)
    throw SceneError(path, "a direction is 0..5 (+x, -x, +y, -y, +z, -z) or -1 (none), got " +
                               std::to_string(direction));
  return direction;
}

ParticleFillingSettings read_particle_filling(const json& value, const UnknownKeyPolicy& policy,
                                              int scene_n_grid) {
  ObjectReader reader(value, "particle_filling", policy);
  ParticleFillingSettings filling;
  filling.n_grid = 4 * scene_n_grid; // PhysGaussian's default
  reader.read("n_grid", filling.n_grid);
  reader.read("density_threshold", filling.density_threshold);
  reader.read("search_threshold", filling.search_threshold);
  if (const json* direction = reader.find("search_exclude_direction"))
    filling.search_exclude_direction = to_direction(*direction, reader.path("search_exclude_direction"));
  if (const json* direction = reader.find("ray_cast_direction"))
    filling.ray_cast_direction = to_direction(*direction, reader.path("ray_cast_direction"));
  if (const json* cap = reader.find("max_particles_num")) {
    const double number = to_number(*cap, reader.path("max_particles_num"));
    if (std::floor(number) != number || number < 1 || number > 1e12)
      throw SceneError(reader.path("max_particles_num"), "expected an integer in [1, 1e12]");
    filling.max_particles_num = static_cast<long long>(number);
  }
  // PhysGaussian's files spell it "max_partciels_per_cell"; both spellings mean the same.
  const json* misspelt = reader.find("max_partciels_per_cell");
  const json* spelt = reader.find("max_particles_per_cell");
  if (misspelt && spelt && *misspelt != *spelt)
    throw SceneError(reader.path("max_particles_per_cell"),
                     "given twice (also as max_partciels_per_cell) with different values");
  if (const json* per_cell = spelt ? spelt : misspelt)
    filling.max_particles_per_cell =
        to_int(*per_cell, reader.path(spelt ? "max_particles_per_cell" : "max_partciels_per_cell"));
  if (const json* box = reader.find("boundary")) {
    filling.boundary = to_box(*box, reader.path("boundary"));
    filling.has_boundary = true;
  }
  reader.read("smooth", filling.smooth);
  reader.read("visualize", filling.visualize);
  reader.finish();
  if (filling.n_grid < 2 || filling.n_grid > 1024)
    throw SceneError("particle_filling.n_grid", "must be in [2, 1024], got " + std::to_string(filling.n_grid));
  if (filling.density_threshold < 0) throw SceneError("particle_filling.density_threshold", "must be >= 0");
  if (filling.search_threshold < 0) throw SceneError("particle_filling.search_threshold", "must be >= 0");
  if (filling.max_particles_per_cell < 1 || filling.max_particles_per_cell > 1000)
    throw SceneError("particle_filling.max_particles_per_cell", "must be in [1, 1000]");
  return filling;
}

// The 3DGS-model preprocessing keys (PhysGaussian's order of application is in
// core/model_preprocessing.cpp).
void read_preprocessing(ObjectReader& top, ModelPreprocessing& preprocessing, const UnknownKeyPolicy& policy,
                        int scene_n_grid) {
  top.read("opacity_threshold", preprocessing.opacity_threshold);
  if (const json* degrees = top.find("rotation_degree"))
    preprocessing.rotation_degree = to_number_list(*degrees, "rotation_degree");
  if (const json* axes = top.find("rotation_axis")) {
    const json& list = require_array(*axes, "rotation_axis");
    for (std::size_t i = 0; i < list.size(); ++i) {
      const int axis = to_int(list[i], element_path("rotation_axis", i));
      if (axis < 0 || axis > 2)
        throw SceneError(element_path("rotation_axis", i), "an axis is 0, 1 or 2 (x, y, z)");
      preprocessing.rotation_axis.push_back(axis);
    }
  }
  if (preprocessing.rotation_degree.size() != preprocessing.rotation_axis.size())
    throw SceneError("rotation_axis",
                     "rotation_degree has " + std::to_string(preprocessing.rotation_degree.size()) +
                         " entries but rotation_axis has " + std::to_string(preprocessing.rotation_axis.size()));
  if (const json* area = top.find("sim_area")) {
    preprocessing.sim_area = to_box(*area, "sim_area");
    preprocessing.has_sim_area = true;
  }
  top.read("scale", preprocessing.scale);
  if (!(preprocessing.scale > 0)) throw SceneError("scale", "must be > 0");
  if (const json* filling = top.find("particle_filling"); filling && !filling->is_null())
    preprocessing.particle_filling = read_particle_filling(*filling, policy, scene_n_grid);
}

SceneDescription read_scene(const json& root, const UnknownKeyPolicy& policy) {
  SceneDescription scene;
  // PhysGaussian's defaults where they differ from scene.hpp's.
  scene.materials[0].E = 1e5;
  scene.frame_dt = 1e-2;
  scene.frame_num = 100;

  ObjectReader top(root, "", policy);
  top.read("name", scene.name);

  top.read("substep_dt", scene.substep_dt);
  top.read("frame_dt", scene.frame_dt);
  top.read("frame_num", scene.frame_num);

  top.read("n_grid", scene.n_grid);
  top.read("grid_lim", scene.grid_lim);
  top.read("decomposition", scene.decomposition);
  if (const json* name = top.find("shape_function")) {
    scene.shape_function = lookup<ShapeFunction>(
        to_string(*name, "shape_function"),
        {{"quadratic", ShapeFunction::QuadraticBSpline}, {"cubic", ShapeFunction::CubicBSpline}}, "shape_function",
        "shape function");
  }

  top.read("g", scene.gravity); // missing: stays zero
  top.read("grid_v_damping_scale", scene.grid_v_damping_scale);
  top.read("rpic_damping", scene.rpic_damping);

  read_material(top, scene.materials[0]);
  if (const json* list = top.find("materials")) {
    const json& materials = require_array(*list, "materials");
    for (std::size_t i = 0; i < materials.size(); ++i) {
      ObjectReader reader(materials[i], element_path("materials", i), policy);
      MaterialParams material = scene.materials[0];
      read_material(reader, material);
      reader.finish();
      scene.materials.push_back(material);
    }
  }
  if (const json* list = top.find("additional_material_params")) {
    const json& regions = require_array(*list, "additional_material_params");
    for (std::size_t i = 0; i < regions.size(); ++i)
      scene.material_regions.push_back(
          read_material_region(regions[i], element_path("additional_material_params", i), policy, scene));
  }

  if (const json* list = top.find("particles")) {
    const json& shapes = require_array(*list, "particles");
    for (std::size_t i = 0; i < shapes.size(); ++i)
      scene.shapes.push_back(read_shape(shapes[i], element_path("particles", i), policy));
  }
  if (const json* list = top.find("boundary_conditions")) {
    const json& conditions = require_array(*list, "boundary_conditions");
    for (std::size_t i = 0; i < conditions.size(); ++i)
      scene.boundary_conditions.push_back(
          read_boundary(conditions[i], element_path("boundary_conditions", i), policy));
  }

  if (const json* name = top.find("integrator")) {
    scene.integrator = lookup<Integrator>(to_string(*name, "integrator"),
                                          {{"explicit", Integrator::Explicit}, {"implicit", Integrator::Implicit}},
                                          "integrator", "integrator");
  }
  top.read("auto_substep", scene.auto_substep);
  top.read("cfl_number", scene.cfl_number);
  if (const json* implicit = top.find("implicit")) read_implicit(*implicit, scene.implicit, policy);
  if (const json* output = top.find("output")) read_output(*output, scene.output, policy);

  top.read("model", scene.model_path);
  read_preprocessing(top, scene.preprocessing, policy, scene.n_grid);
  top.accept({// read by PhysGaussian, unused by its solver
              "pic_damping"});
  CameraSettings& camera = scene.camera;
  top.read("mpm_space_viewpoint_center", camera.viewpoint_center);
  top.read("mpm_space_vertical_upward_axis", camera.vertical_upward_axis);
  top.read("default_camera_index", camera.default_camera_index);
  top.read("show_hint", camera.show_hint);
  int orbit_keys = 0;
  for (const auto& [key, value] : {std::pair<const char*, double*>{"init_azimuthm", &camera.init_azimuth},
                                   {"init_elevation", &camera.init_elevation},
                                   {"init_radius", &camera.init_radius}})
    if (top.find(key)) {
      top.read(key, *value);
      ++orbit_keys;
    }
  camera.has_orbit = orbit_keys == 3;
  top.read("move_camera", camera.move_camera);
  top.read("delta_a", camera.delta_a);
  top.read("delta_e", camera.delta_e);
  top.read("delta_r", camera.delta_r);
  top.finish();

  validate_scene(scene);
  return scene;
}

SceneDescription parse_with_source(const std::string& text, const std::string& source, bool allow_unknown_keys,
                                   std::vector<std::string>* warnings) {
  const json root = parse_json_text(text, source);
  UnknownKeyPolicy policy;
  policy.allow = allow_unknown_keys;
  policy.warnings = warnings;
  if (!root.is_object()) type_error(source, "a JSON object {...} at the top level", root);
  return read_scene(root, policy);
}

} // namespace

SceneDescription parse_scene_json(const std::string& text, bool allow_unknown_keys,
                                  std::vector<std::string>* warnings) {
  return parse_with_source(text, "(json)", allow_unknown_keys, warnings);
}

SceneDescription load_scene_file(const std::string& path, bool allow_unknown_keys,
                                 std::vector<std::string>* warnings) {
  std::ifstream file(path, std::ios::binary);
  if (!file) throw SceneError(path, "cannot open scene file");
  std::ostringstream text;
  text << file.rdbuf();
  if (file.bad()) throw SceneError(path, "cannot read scene file");
  SceneDescription scene = parse_with_source(text.str(), path, allow_unknown_keys, warnings);
  // A model named in the file is found next to the file, wherever the run starts.
  if (!scene.model_path.empty() && std::filesystem::path(scene.model_path).is_relative())
    scene.model_path = (std::filesystem::path(path).parent_path() / scene.model_path).string();
  return scene;
}

} // namespace ipg

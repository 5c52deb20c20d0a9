// Checks on a SceneDescription that do not depend on where it came from (JSON file or
// C++ driver). Key paths in the messages use the JSON names, so a user can find the
// offending entry in the scene file.
#include "core/scene.hpp"

#include <climits>
#include <cmath>
#include <cstdio>
#include <string>

namespace ipg {

int SceneDescription::steps_per_frame() const {
  const double steps = std::round(frame_dt / substep_dt);
  if (!(steps >= 1.0)) return 1; // also catches NaN from invalid dt
  if (steps >= static_cast<double>(INT_MAX)) return INT_MAX;
  return static_cast<int>(steps);
}

void rescale_time_step(SceneDescription& scene, double dt) {
  if (!(dt > 0)) throw SceneError("substep_dt", "must be > 0");
  const double scale = scene.substep_dt / dt;
  for (BoundaryCondition& bc : scene.boundary_conditions)
    if (bc.kind == BoundaryKind::ParticleImpulse && bc.duration <= 0) bc.duration = bc.num_dt * scene.substep_dt;
  // grid_v_damping_scale multiplies the grid velocity once per step: keep its decay per
  // second, not per step, or 20x the step would damp 20x less.
  if (scene.grid_v_damping_scale < 1.0)
    scene.grid_v_damping_scale = std::pow(scene.grid_v_damping_scale, 1.0 / scale);
  scene.substep_dt = dt;
}

namespace {

// Keeps a one-line check per rule below.
void require(bool ok, const std::string& key, const std::string& message) {
  if (!ok) throw SceneError(key, message);
}

std::string format_number(double value) {
  char buffer[64];
  std::snprintf(buffer, sizeof(buffer), "%.6g", value);
  return buffer;
}

void require_finite(double value, const std::string& key) {
  require(std::isfinite(value), key, "must be a finite number, got " + format_number(value));
}

void require_finite(const Vec3d& value, const std::string& key) {
  for (int axis = 0; axis < 3; ++axis)
    require_finite(value[axis], key + "[" + std::to_string(axis) + "]");
}

void require_positive(double value, const std::string& key) {
  require_finite(value, key);
  require(value > 0.0, key, "must be > 0, got " + format_number(value));
}

void require_positive(const Vec3d& value, const std::string& key) {
  for (int axis = 0; axis < 3; ++axis)
    require_positive(value[axis], key + "[" + std::to_string(axis) + "]");
}

void require_poisson_ratio(double nu, const std::string& key) {
  require_finite(nu, key);
  require(nu >= 0.0, key, "Poisson ratio must be >= 0, got " + format_number(nu));
  require(nu < 0.5, key,
          "Poisson ratio must be < 0.5, got " + format_number(nu) +
              " (nu = 0.5 is incompressible: lambda is infinite, which this solver does not support)");
}

void require_time_window(double start, double end, const std::string& prefix) {
  require_finite(start, prefix + "start_time");
  require_finite(end, prefix + "end_time");
  require(start <= end, prefix + "end_time",
          "end_time (" + format_number(end) + ") is before start_time (" + format_number(start) + ")");
}

void require_one_of(const std::string& value, std::initializer_list<const char*> allowed, const std::string& key) {
  std::string names;
  for (const char* name : allowed) {
    if (value == name) return;
    names += names.empty() ? name : std::string(", ") + name;
  }
  throw SceneError(key, "unknown value '" + value + "'; valid: " + names);
}

// JSON key of field `field` of scene.materials[index]: index 0 is the top-level
// material, the others come from the "materials" list (shifted by one).
std::string material_key(std::size_t index, const std::string& field) {
  if (index == 0) return field;
  return "materials[" + std::to_string(index - 1) + "]." + field;
}

void require_nonnegative(double value, const std::string& key) {
  require_finite(value, key);
  require(value >= 0, key, "must be >= 0 (got " + std::to_string(value) + ")");
}

void validate_material(const MaterialParams& material, std::size_t index) {
  const std::string& name = material.name;
  const bool known = name == "jelly" || name == "metal" || name == "sand" || name == "foam" || name == "snow" ||
                     name == "plasticine" || name == "fluid";
  if (!known)
    throw SceneError(material_key(index, "material"),
                     "unknown material '" + name + "'; valid: jelly, metal, sand, foam, snow, plasticine, fluid");
  if (name == "metal" || name == "plasticine")
    require(material.yield_stress > 0, material_key(index, "yield_stress"),
            name + " needs a yield_stress > 0 (got " + std::to_string(material.yield_stress) + ")");
  require_nonnegative(material.yield_stress, material_key(index, "yield_stress"));
  require_nonnegative(material.plastic_viscosity, material_key(index, "plastic_viscosity"));
  require_nonnegative(material.softening, material_key(index, "softening"));
  require_nonnegative(material.xi, material_key(index, "xi"));
  require_nonnegative(material.cohesion, material_key(index, "cohesion"));
  require_nonnegative(material.viscosity, material_key(index, "viscosity"));
  if (name == "sand")
    require(material.friction_angle > 0 && material.friction_angle < 90, material_key(index, "friction_angle"),
            "must be in (0, 90) degrees (got " + std::to_string(material.friction_angle) + ")");
  if (name == "snow") {
    require(material.critical_compression > 0 && material.critical_compression < 1,
            material_key(index, "critical_compression"),
            "must be in (0, 1) (got " + std::to_string(material.critical_compression) + ")");
    require_nonnegative(material.critical_stretch, material_key(index, "critical_stretch"));
  }
  require_positive(material.E, material_key(index, "E"));
  require_poisson_ratio(material.nu, material_key(index, "nu"));
  require_positive(material.density, material_key(index, "density"));
  require_finite(material.hardening, material_key(index, "hardening"));
  require_finite(material.friction_angle, material_key(index, "friction_angle"));
  require_finite(material.critical_stretch, material_key(index, "critical_stretch"));
}

} // namespace

Plasticity plasticity_of(const MaterialParams& material) {
  const std::string& name = material.name;
  if (name == "metal" || name == "foam" || name == "plasticine") return Plasticity::VonMises;
  if (name == "sand") return Plasticity::DruckerPrager;
  if (name == "snow") return Plasticity::Snow;
  if (name == "fluid") return Plasticity::Fluid;
  return Plasticity::None;
}

PlasticParameters plastic_parameters(const MaterialParams& material) {
  PlasticParameters q;
  q.yield_stress = material.yield_stress;
  // PhysGaussian's hardening is a switch and xi its coefficient.
  q.hardening_xi = material.hardening != 0 ? material.xi : 0.0;
  q.softening = material.name == "plasticine" ? material.softening : 0.0;
  q.viscosity = material.name == "foam" ? material.plastic_viscosity : 0.0;
  q.damage = material.name == "plasticine";
  const double sin_phi = std::sin(material.friction_angle * M_PI / 180.0);
  q.friction_alpha = std::sqrt(2.0 / 3.0) * 2.0 * sin_phi / (3.0 - sin_phi);
  q.cohesion = material.cohesion;
  q.volume_correction = material.volume_correction;
  q.critical_compression = material.critical_compression;
  q.critical_stretch = material.critical_stretch;
  q.snow_hardening = material.xi;
  q.fluid_viscosity = material.name == "fluid" ? material.viscosity : 0.0;
  return q;
}

namespace {

void validate_region(const MaterialRegion& region, const std::string& prefix) {
  require_finite(region.center, prefix + "point");
  require_positive(region.half_size, prefix + "size");
  require_positive(region.E, prefix + "E");
  require_poisson_ratio(region.nu, prefix + "nu");
  require_positive(region.density, prefix + "density");
}

// Lower and upper corner of the box around a shape.
void shape_bounds(const ShapeSource& shape, Vec3d& lower, Vec3d& upper) {
  Vec3d extent{};
  switch (shape.kind) {
  case ShapeKind::Box:
    extent = shape.half_size;
    break;
  case ShapeKind::Sphere:
    extent = {shape.radius, shape.radius, shape.radius};
    break;
  case ShapeKind::Cylinder:
    extent = {shape.radius, shape.radius, shape.radius};
    extent[shape.axis] = shape.half_height;
    break;
  }
  for (int axis = 0; axis < 3; ++axis) {
    lower[axis] = shape.center[axis] - extent[axis];
    upper[axis] = shape.center[axis] + extent[axis];
  }
}

void validate_shape(const SceneDescription& scene, const ShapeSource& shape, const std::string& key) {
  const std::string prefix = key + ".";
  require_finite(shape.center, prefix + "center");
  require_finite(shape.velocity, prefix + "velocity");
  switch (shape.kind) {
  case ShapeKind::Box:
    require_positive(shape.half_size, prefix + "half_size");
    break;
  case ShapeKind::Sphere:
    require_positive(shape.radius, prefix + "radius");
    break;
  case ShapeKind::Cylinder:
    require_positive(shape.radius, prefix + "radius");
    require_positive(shape.half_height, prefix + "half_height");
    require(shape.axis >= 0 && shape.axis <= 2, prefix + "axis",
            "must be 0, 1 or 2 (x, y, z), got " + std::to_string(shape.axis));
    break;
  }
  require(shape.particles_per_cell >= 1, prefix + "particles_per_cell",
          "must be >= 1, got " + std::to_string(shape.particles_per_cell));
  require(shape.material >= 0 && static_cast<std::size_t>(shape.material) < scene.materials.size(),
          prefix + "material",
          "material index " + std::to_string(shape.material) + " out of range: the scene has " +
              std::to_string(scene.materials.size()) + " material(s)");

  // Quadratic B-splines reach one cell beyond a particle's cell, cubic ones two.
  const double cells = scene.shape_function == ShapeFunction::CubicBSpline ? 2.0 : 1.0;
  const double margin = cells * scene.h();
  const double tolerance = 1e-12 * scene.grid_lim;
  Vec3d lower{}, upper{};
  shape_bounds(shape, lower, upper);
  for (int axis = 0; axis < 3; ++axis) {
    const bool inside = lower[axis] >= margin - tolerance && upper[axis] <= scene.grid_lim - margin + tolerance;
    require(inside, key,
            std::string("extends over [") + format_number(lower[axis]) + ", " + format_number(upper[axis]) +
                "] along " + "xyz"[axis] + " but must lie inside [" + format_number(margin) + ", " +
                format_number(scene.grid_lim - margin) + "] (" + format_number(cells) +
                " cell(s) from the walls): the B-spline stencil must fit in the grid");
  }
}

void validate_boundary(const SceneDescription& scene, const BoundaryCondition& bc, const std::string& key) {
  const std::string prefix = key + ".";
  require_finite(bc.point, prefix + "point");
  require_finite(bc.size, prefix + "size");
  require_finite(bc.normal, prefix + "normal");
  require_finite(bc.velocity, prefix + "velocity");
  require_finite(bc.force, prefix + "force");
  require_finite(bc.friction, prefix + "friction");
  require_time_window(bc.start_time, bc.end_time, prefix);
  switch (bc.kind) {
  case BoundaryKind::BoundingBox:
    require(bc.layer_cells >= 1 && 2 * bc.layer_cells < scene.n_grid, prefix + "layer_cells",
            "must be >= 1 and less than half of n_grid, got " + std::to_string(bc.layer_cells));
    break;
  case BoundaryKind::SurfaceCollider: {
    const double length =
        std::sqrt(bc.normal[0] * bc.normal[0] + bc.normal[1] * bc.normal[1] + bc.normal[2] * bc.normal[2]);
    require(length > 0.0, prefix + "normal", "must not be the zero vector");
    require(bc.friction >= 0.0, prefix + "friction", "must be >= 0, got " + format_number(bc.friction));
    // A sticky wall has no tangential motion to resist (PhysGaussian rejects it too).
    require(bc.surface != SurfaceType::Sticky || bc.friction == 0.0, prefix + "friction",
            "must be 0 on a sticky surface");
    break;
  }
  case BoundaryKind::Cuboid:
  case BoundaryKind::EnforceParticleTranslation:
    require_positive(bc.size, prefix + "size");
    break;
  case BoundaryKind::ParticleImpulse:
    if (bc.has_box) require_positive(bc.size, prefix + "size");
    require(bc.num_dt >= 1, prefix + "num_dt", "must be >= 1, got " + std::to_string(bc.num_dt));
    break;
  case BoundaryKind::EnforceParticleVelocityRotation:
    require_positive(bc.half_height, prefix + "half_height_and_radius[0]");
    require_positive(bc.radius, prefix + "half_height_and_radius[1]");
    require_finite(bc.rotation_scale, prefix + "rotation_scale");
    require_finite(bc.translation_scale, prefix + "translation_scale");
    break;
  case BoundaryKind::ReleaseParticlesSequentially: {
    int axes = 0;
    for (double n : bc.normal)
      axes += n != 0.0;
    require(axes == 1, prefix + "normal", "must be a coordinate axis (the layers are axis-aligned slabs)");
    require_finite(bc.start_position, prefix + "start_position");
    require_finite(bc.end_position, prefix + "end_position");
    require(bc.start_position != bc.end_position, prefix + "end_position", "must differ from start_position");
    require(bc.num_layers >= 1 && bc.num_layers <= 100000, prefix + "num_layers",
            "must be in [1, 100000], got " + std::to_string(bc.num_layers));
    require(bc.end_time > bc.start_time && bc.end_time < 1e29, prefix + "end_time",
            "must be a finite time after start_time");
    break;
  }
  }
}

void validate_implicit(const ImplicitSettings& implicit) {
  require_finite(implicit.beta, "implicit.beta");
  require(implicit.beta > 0.0 && implicit.beta <= 0.5, "implicit.beta",
          "Newmark beta must be in (0, 0.5], got " + format_number(implicit.beta));
  require_finite(implicit.gamma, "implicit.gamma");
  require(implicit.gamma >= 0.5, "implicit.gamma",
          "Newmark gamma must be >= 0.5 (smaller values are unstable), got " + format_number(implicit.gamma));
  require_one_of(implicit.kinematics, {"newmark", "velocity"}, "implicit.kinematics");
  require_one_of(implicit.jvp, {"exact", "fd"}, "implicit.jvp");
  require_positive(implicit.fd_scale, "implicit.fd_scale");
  require_one_of(implicit.acceleration, {"recompute", "carried", "zero"}, "implicit.acceleration");
  require_one_of(implicit.predictor, {"velocity", "acceleration"}, "implicit.predictor");
  if (!find_preconditioner(implicit.preconditioner))
    throw SceneError("implicit.preconditioner",
                     "unknown value '" + implicit.preconditioner + "'; valid: " + preconditioner_list());
  require_one_of(implicit.jacobian_product, {"auto", "auto_measured", "matrix_free", "assembled"},
                 "implicit.jacobian_product");
  require(!(implicit.jacobian_product == "assembled" && implicit.jvp == "fd"), "implicit.jacobian_product",
          "'assembled' is the exact tangent; it cannot be combined with jvp 'fd'");

  require(implicit.ilu_level >= 0, "implicit.ilu_level", "must be >= 0");
  require_one_of(implicit.forcing, {"eisenstat_walker", "constant"}, "implicit.forcing");
  require_finite(implicit.linear_tolerance, "implicit.linear_tolerance");
  require(implicit.linear_tolerance > 0.0 && implicit.linear_tolerance < 1.0, "implicit.linear_tolerance",
          "must be in (0, 1), got " + format_number(implicit.linear_tolerance));
  require_finite(implicit.forcing_safeguard, "implicit.forcing_safeguard");
  require(implicit.forcing_safeguard >= 0.0 && implicit.forcing_safeguard < 1.0, "implicit.forcing_safeguard",
          "must be in [0, 1), got " + format_number(implicit.forcing_safeguard));
  require_finite(implicit.forcing_initial_tolerance, "implicit.forcing_initial_tolerance");
  require(implicit.forcing_initial_tolerance > 0.0 && implicit.forcing_initial_tolerance < 1.0,
          "implicit.forcing_initial_tolerance",
          "must be in (0, 1), got " + format_number(implicit.forcing_initial_tolerance));
  require_finite(implicit.atol, "implicit.atol");
  require(implicit.atol >= 0.0, "implicit.atol", "must be >= 0");
  require_finite(implicit.rtol, "implicit.rtol");
  require(implicit.rtol >= 0.0, "implicit.rtol", "must be >= 0");
  require(implicit.atol > 0.0 || implicit.rtol > 0.0, "implicit.atol",
          "atol and rtol are both 0: Newton could never converge");
  require(implicit.max_newton >= 0, "implicit.max_newton", "must be >= 1, or 0 for the default");
  require(implicit.gmres_restart >= 1, "implicit.gmres_restart", "must be >= 1");
  require(implicit.gmres_max_iters >= 1, "implicit.gmres_max_iters", "must be >= 1");
  require_one_of(implicit.krylov, {"auto", "gmres", "cg"}, "implicit.krylov");
  require_one_of(implicit.gmres_orthogonalization, {"ICGS", "IMGS", "DGKS"}, "implicit.gmres_orthogonalization");
  require_one_of(implicit.merit, {"auto", "residual", "energy"}, "implicit.merit");
  require(!(implicit.merit == "energy" && implicit.kinematics == "velocity"), "implicit.merit",
          "the energy merit needs kinematics 'newmark' (with velocity kinematics R is not a gradient)");
  require_one_of(implicit.preconditioner_update, {"step", "newton", "lagged"}, "implicit.preconditioner_update");
  require_one_of(implicit.jacobian_update, {"auto", "newton", "converging"}, "implicit.jacobian_update");
  require(implicit.max_step_halvings >= 0, "implicit.max_step_halvings", "must be >= 0");
  require(implicit.easy_steps_to_grow >= 1, "implicit.easy_steps_to_grow", "must be >= 1");
}

void validate_rendering(const OutputSettings& output, const CameraSettings& camera) {
  const auto image_side = [](int side) { return side == 0 || (side >= 1 && side <= 16384); };
  require(image_side(output.image_width), "output.image_width",
          "must be in [1, 16384] (or 0: the camera's), got " + std::to_string(output.image_width));
  require(image_side(output.image_height), "output.image_height",
          "must be in [1, 16384] (or 0: the camera's), got " + std::to_string(output.image_height));
  require_finite(output.fov_degrees, "output.fov_degrees");
  require(output.fov_degrees == 0 || (output.fov_degrees > 0 && output.fov_degrees < 180), "output.fov_degrees",
          "must be in (0, 180) degrees (or 0: the camera's), got " + format_number(output.fov_degrees));
  require(!output.compile_video || output.render_img, "output.compile_video",
          "needs render_img (--render_img): the video is made of the rendered frames");
  require(camera.default_camera_index >= -1, "default_camera_index",
          "must be >= 0 (a camera of cameras.json) or -1 (the orbit camera), got " +
              std::to_string(camera.default_camera_index));
  require(camera.default_camera_index >= 0 || camera.has_orbit, "default_camera_index",
          "-1 (the orbit camera) needs init_azimuthm, init_elevation and init_radius");
  for (double value : {camera.init_azimuth, camera.init_elevation, camera.init_radius, camera.delta_a,
                       camera.delta_e, camera.delta_r})
    require_finite(value, "init_* / delta_*");
  require(!camera.has_orbit || camera.init_radius > 0, "init_radius",
          "must be > 0, got " + format_number(camera.init_radius));
  for (int d = 0; d < 3; ++d) {
    require_finite(camera.viewpoint_center[d], "mpm_space_viewpoint_center");
    require_finite(camera.vertical_upward_axis[d], "mpm_space_vertical_upward_axis");
  }
  const Vec3d& up = camera.vertical_upward_axis;
  require(up[0] * up[0] + up[1] * up[1] + up[2] * up[2] > 0, "mpm_space_vertical_upward_axis",
          "must not be the zero vector");
}

} // namespace

void validate_scene(const SceneDescription& scene) {
  require(scene.output.png_size >= 16 && scene.output.png_size <= 8192, "output.png_size",
          "must be in [16, 8192]");
  require(scene.output.checkpoint_every >= 0, "output.checkpoint_every",
          "must be >= 0 (0: no checkpoints), got " + std::to_string(scene.output.checkpoint_every));
  require(!scene.name.empty(), "name", "must not be empty");

  require_positive(scene.substep_dt, "substep_dt");
  require_positive(scene.frame_dt, "frame_dt");
  require(scene.frame_num >= 0, "frame_num", "must be >= 0, got " + std::to_string(scene.frame_num));
  require(scene.frame_dt / scene.substep_dt < 1e9, "substep_dt",
          "frame_dt / substep_dt = " + format_number(scene.frame_dt / scene.substep_dt) +
              " steps per frame is more than this engine will run");

  // The sparse grid's block table costs n^3 / 16 bytes (0.5 GiB at the limit).
  require(scene.n_grid >= 4 && scene.n_grid <= 2048, "n_grid",
          "must be in [4, 2048], got " + std::to_string(scene.n_grid));
  require_positive(scene.grid_lim, "grid_lim");
  require_one_of(scene.scatter, {"coloured", "atomic", "scatter_view"}, "scatter");
  require_one_of(scene.decomposition, {"slabs", "bisection"}, "decomposition");

  require_finite(scene.gravity, "g");
  require_positive(scene.grid_v_damping_scale, "grid_v_damping_scale");
  require_finite(scene.rpic_damping, "rpic_damping");
  require(scene.rpic_damping <= 1.0, "rpic_damping", "must be <= 1 (1: rigid APIC; negative: PIC)");
  require_positive(scene.cfl_number, "cfl_number");
  require(scene.cfl_number <= 1.0, "cfl_number", "must be <= 1, got " + format_number(scene.cfl_number));

  require(!scene.materials.empty(), "material", "the scene needs at least one material");
  for (std::size_t i = 0; i < scene.materials.size(); ++i)
    validate_material(scene.materials[i], i);
  if (scene.integrator == Integrator::Implicit && scene.implicit.merit == "energy")
    for (std::size_t i = 0; i < scene.materials.size(); ++i)
      require(plasticity_of(scene.materials[i]) == Plasticity::None, "implicit.merit",
              "the energy merit needs hyperelastic materials; '" + scene.materials[i].name +
                  "' flows plastically (use residual or auto)");
  if (scene.integrator == Integrator::Implicit && scene.implicit.merit == "energy")
    for (const BoundaryCondition& bc : scene.boundary_conditions)
      require(bc.friction == 0, "implicit.merit",
              "the energy merit has no term for friction (use residual or auto)");
  for (std::size_t i = 0; i < scene.material_regions.size(); ++i) {
    const std::string prefix = "additional_material_params[" + std::to_string(i) + "].";
    validate_region(scene.material_regions[i], prefix);
    const int material = scene.material_regions[i].material;
    require(material < static_cast<int>(scene.materials.size()), prefix + "material",
            "material index " + std::to_string(material) + " out of range");
  }
  for (std::size_t i = 0; i < scene.shapes.size(); ++i)
    validate_shape(scene, scene.shapes[i], "particles[" + std::to_string(i) + "]");
  require(scene.model_path.empty() || scene.shapes.empty(), "particles",
          "a scene with a 3DGS model takes its particles from the model; remove \"particles\" (or the model)");
  require_one_of(scene.output.ply_format, {"binary", "big_endian", "ascii"}, "output.ply_format");
  for (std::size_t i = 0; i < scene.boundary_conditions.size(); ++i)
    validate_boundary(scene, scene.boundary_conditions[i], "boundary_conditions[" + std::to_string(i) + "]");

  validate_implicit(scene.implicit);
  validate_rendering(scene.output, scene.camera);
}

const std::vector<PreconditionerInfo>& preconditioner_names() {
  static const std::vector<PreconditionerInfo> names = {
      {"amg", true, true, false,
       "MueLu smoothed aggregation (3 DOFs per node, rigid-body near-null space, Chebyshev smoothing)"},
      {"gmg", true, true, false, "MueLu on the grid's own 2h hierarchy (trilinear prolongation, Galerkin PtAP)"},
      {"block_jacobi", false, false, true, "exact 3x3 node-block diagonal"},
      {"patch_jacobi", false, false, true, "exact inverses of 2x2x2-node patches of the assembled tangent"},
      {"paper_diagonal", false, false, true, "the paper's diagonal m/(beta dt^2) + (lambda + 2 mu) term"},
      {"jacobi", true, false, true, "Ifpack2 point Jacobi on the assembled tangent"},
      {"ilu", true, false, false, "Ifpack2 RILUK (ilu_level) on the assembled tangent"},
      {"chebyshev", true, false, true, "Ifpack2 Chebyshev on the assembled tangent"},
      {"schwarz", true, false, false, "Ifpack2 additive Schwarz with RILUK on the assembled tangent"},
      {"none", false, false, true, "no preconditioner"},
  };
  return names;
}

const PreconditionerInfo* find_preconditioner(const std::string& name) {
  for (const PreconditionerInfo& info : preconditioner_names())
    if (name == info.name) return &info;
  return nullptr;
}

std::string preconditioner_list() {
  std::string list;
  for (const PreconditionerInfo& info : preconditioner_names())
    list += (list.empty() ? "" : ", ") + std::string(info.name);
  return list;
}

} // namespace ipg

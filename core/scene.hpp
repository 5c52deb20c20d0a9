#pragma once
// The scene description: everything a run needs, in plain C++ (no Kokkos), filled
// from a JSON scene file (scene_json.cpp) or composed in C++ by a driver.
#include "core/plasticity_parameters.hpp"
#include <array>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace ipg {

using Vec3d = std::array<double, 3>;

enum class ElasticModel { FixedCorotated, NeoHookean };
enum class ShapeFunction { QuadraticBSpline, CubicBSpline };
enum class Integrator { Explicit, Implicit };

// One material: PhysGaussian's parameters (METHOD.md section 4): jelly (elastic),
// metal, foam, plasticine (von Mises), sand (Drucker-Prager), snow (Stomakhin), fluid.
struct MaterialParams {
  std::string name = "jelly";
  ElasticModel elastic_model = ElasticModel::FixedCorotated;
  double E = 2e6;         // Young's modulus [Pa]
  double nu = 0.4;        // Poisson ratio
  double density = 200.0; // [kg/m^3]
  // Plastic parameters (PlasticParameters says what each means for which material).
  double yield_stress = 0.0, hardening = 0.0, xi = 0.0, friction_angle = 25.0;
  double plastic_viscosity = 0.0, softening = 0.0;
  // Our own: sand's cohesion [Pa] and volume correction; snow's critical
  // compression and stretch (Stomakhin et al. 2013: 2.5e-2, 7.5e-3; xi is its hardening).
  double cohesion = 0.0;
  bool volume_correction = true;
  double critical_compression = 2.5e-2, critical_stretch = 7.5e-3;
  double viscosity = 0.0; // fluid: Newtonian viscosity [Pa s]

  double mu() const { return E / (2.0 * (1.0 + nu)); }
  double lambda() const { return E * nu / ((1.0 + nu) * (1.0 - 2.0 * nu)); }
};

// A box region whose particles take their own E, nu, density, and (with `material`
// >= 0, an index into SceneDescription::materials) their own material.
struct MaterialRegion {
  Vec3d center{}, half_size{};
  double E = 0, nu = 0, density = 0;
  int material = -1;
};

enum class ShapeKind { Box, Sphere, Cylinder };

// Particles from a primitive shape, `particles_per_cell` per axis on a lattice of
// spacing h / particles_per_cell. Cylinder axis is `axis` (0,1,2), `radius`, `half_height`.
struct ShapeSource {
  ShapeKind kind = ShapeKind::Box;
  Vec3d center{1, 1, 1};
  Vec3d half_size{0.2, 0.2, 0.2}; // box
  double radius = 0.2;            // sphere, cylinder
  double half_height = 0.2;       // cylinder
  int axis = 2;                   // cylinder
  int particles_per_cell = 2;
  Vec3d velocity{0, 0, 0}; // initial velocity
  int material = 0;        // index into SceneDescription::materials
};

enum class BoundaryKind {
  BoundingBox,
  SurfaceCollider,
  Cuboid,
  ParticleImpulse,
  EnforceParticleTranslation,
  EnforceParticleVelocityRotation,
  ReleaseParticlesSequentially,
};

enum class SurfaceType { Sticky, Slip, Separate };

// One entry of `boundary_conditions`; which fields matter depends on `kind`.
struct BoundaryCondition {
  BoundaryKind kind = BoundaryKind::BoundingBox;
  Vec3d point{}, size{}, normal{0, 0, 1}, velocity{}, force{};
  bool has_box = false; // particle_impulse: point/size given (else all particles)
  SurfaceType surface = SurfaceType::Sticky;
  double friction = 0.0;
  double start_time = 0.0, end_time = 1e30;
  int num_dt = 1;      // particle_impulse: acts over num_dt base steps, or
  double duration = 0; // particle_impulse: ... this many seconds once the step was rescaled
  bool reset = false;  // cuboid: hold its nodes at rest for 15 base steps after end_time
  int layer_cells = 3; // bounding_box: width of the wall layer in cells
  // enforce_particle_velocity_rotation: the particles initially in the cylinder about
  // `normal` through `point` (half_height, radius) rotate at rotation_scale rad/s about
  // that axis and translate along it at translation_scale m/s.
  double half_height = 0, radius = 0, rotation_scale = 0, translation_scale = 0;
  // release_particles_sequentially: along the axis `normal`, particles are held at
  // rest and released in num_layers layers, the layer farthest from end_position
  // (at start_position) first, the last at end_time.
  double start_position = 0, end_position = 0;
  int num_layers = 50;
};

struct ImplicitSettings {
  double beta = 0.25, gamma = 0.5;
  std::string kinematics = "newmark"; // newmark | velocity
  std::string jvp = "exact";          // exact | fd
  double fd_scale = 1e-4;             // ||eps p||_inf for fd
  // Where a^n comes from: "recompute" (the forces at t_n on the grid, one extra
  // stress pass; consistent with the explicit solver as dt -> 0), "carried" (a_p on
  // the particles, Guilkey & Weiss; plateaus at an O(1) error because every P2G/G2P
  // round trip smooths it) or "zero".
  std::string acceleration = "recompute";
  // Newton's first iterate: "velocity" (dt v^n) or "acceleration" (dt v^n + dt^2/2 a^n,
  // which overshoots stiff modes by (omega dt)^2 at large steps).
  std::string predictor = "velocity";
  bool project_spd = false; // PD projection of dP/dF
  // One of preconditioner_names() (core/scene.hpp); amg and gmg are multigrid.
  std::string preconditioner = "block_jacobi";
  // The Hessian product inside GMRES: the matrix-free particle pass, the assembled
  // tangent (work per node instead of per particle, but one assembly per Newton
  // iteration), or auto: per step, whichever ImplicitLinearSolver::choose_product
  // finds cheaper from calibrated costs and the running GMRES count (reproducible),
  // or auto_measured: the same from this run's measured costs (not reproducible).
  std::string jacobian_product = "auto";
  int ilu_level = 0;
  std::string forcing = "eisenstat_walker"; // eisenstat_walker | constant
  double linear_tolerance = 1e-4;           // constant forcing term
  double forcing_initial_tolerance = 1e-2;  // Eisenstat-Walker: the first Newton iteration's
  // Eisenstat-Walker's safeguard near convergence (Kelley, "Iterative Methods for
  // Linear and Nonlinear Equations", 1995, eq. 6.20): a linear solve's tolerance is at
  // least forcing_safeguard x tau / |G|, tau the Newton tolerance max(atol, rtol |G0|),
  // since a more accurate last solve buys accuracy the convergence test does not ask
  // for (0: off). Measured on stiff_impulse (block Jacobi, k = 20-100, 1-4 particles
  // per cell per axis): 5-38 % fewer CG iterations, the same Newton counts and errors
  // against the reference to 3 digits; 1.0 cost Newton iterations at 64 per cell.
  double forcing_safeguard = 0.5;
  // rtol: 1e-4 matched 1e-6's and 1e-9's errors against the reference to 4 digits on
  // the stiff, elastic, plastic and fluid scenes, with one Newton iteration less per
  // step; at E = 1e8 it gave 8 % more error in 0.4x the time (benchmarks/README.md,
  // "Newton tolerance").
  double atol = 1e-10, rtol = 1e-4;
  // Newton iterations before a step is rejected; 0: 30, or 60 when a material is
  // plastic (a return map's kinks make Newton's tail linear: measured on sand and
  // metal at 200x the base step, 60 turns most rejections into converged steps).
  int max_newton = 0;
  // The Krylov method: gmres, cg (conjugate gradients: one product and two reductions
  // per iteration, no basis to orthogonalise against; a breakdown on an indefinite
  // system falls back to GMRES for that solve), or auto (cg where the Newton matrix
  // is symmetric, i.e. the step has a potential and the product is exact, and the
  // preconditioner is symmetric; gmres elsewhere).
  std::string krylov = "auto";
  int gmres_restart = 50, gmres_max_iters = 500;
  std::string gmres_orthogonalization = "ICGS"; // Belos: ICGS | IMGS | DGKS
  // Line-search merit: residual (the paper's 1/2 |R|^2), energy (the incremental
  // potential, newmark kinematics only), or auto (energy where it exists).
  std::string merit = "auto";
  // When the preconditioner is rebuilt: once per step (lagged over its Newton
  // iterations), at every Newton iteration, or lagged over steps (assembled
  // preconditioners: while the layout and dt stay and GMRES counts do not grow).
  std::string preconditioner_update = "step";
  // When the Newton matrix (the particles' tangents, the assembled product) is rebuilt
  // within a step: at every Newton iteration ("newton"), or "converging": an iterate
  // past the second keeps the previous matrix while the last Newton iteration cut |R|
  // tenfold or more (a chord step), or "auto": converging where the step has a
  // potential (no plastic material, no friction, newmark kinematics), else newton.
  std::string jacobian_update = "auto";
  std::string parameter_file; // optional XML/YAML ParameterList for NOX/Belos/Ifpack2/MueLu
  int max_step_halvings = 8;
  int easy_steps_to_grow = 4;
};

// The implicit preconditioners, one registry for parsing, help text and factories.
struct PreconditionerInfo {
  const char* name;
  bool assembled; // needs the assembled (SPD-projected) tangent matrix
  bool multigrid; // MueLu hierarchy on the node-block matrix
  bool symmetric; // a symmetric operator for a symmetric tangent (conjugate gradients may use it)
  const char* description;
};
const std::vector<PreconditionerInfo>& preconditioner_names();
const PreconditionerInfo* find_preconditioner(const std::string& name); // nullptr if unknown
std::string preconditioner_list();                                      // "a, b, c" for messages

struct OutputSettings {
  bool write_frames = true; // HDF5 frames
  bool write_xdmf = true;
  bool write_ply = true;             // with a 3DGS model: ply/frame_NNNNNN.ply, the moved model
  std::string ply_format = "binary"; // binary (little-endian) | big_endian | ascii
  bool render_png = false;           // the cheap side-view preview: preview/frame_NNNNNN.png
  int png_size = 256;
  // The photometric splat render: images/frame_NNNNNN.png, and video.mp4 (ffmpeg) at
  // one frame per frame_dt. Size and vertical field of view: 0 keeps the camera's.
  bool render_img = false;
  bool compile_video = false;
  bool white_bg = false;
  int image_width = 0, image_height = 0;
  double fov_degrees = 0;
  // A checkpoint (checkpoints/checkpoint_NNNNNN.h5, the state --resume continues from)
  // after every this many frames; 0: none. Only the newest two are kept.
  int checkpoint_every = 1;
  // When an output cannot be written (disk full, directory gone): "stop" the run with
  // the error, or "continue" simulating without further output.
  std::string on_write_error = "stop";
};

// PhysGaussian's camera keys. Positions and axes are in the simulation (mpm) space and
// are carried back into the model's frame like the Gaussians are.
struct CameraSettings {
  Vec3d viewpoint_center{1, 1, 1};     // mpm_space_viewpoint_center
  Vec3d vertical_upward_axis{0, 0, 1}; // mpm_space_vertical_upward_axis
  // >= 0: that camera of the model's cameras.json, unmoved; -1: the orbit camera at
  // (init_azimuthm, init_elevation, init_radius), moving by delta_* per frame when
  // move_camera is set.
  int default_camera_index = 0;
  bool show_hint = false; // print the default camera's orbit coordinates
  bool has_orbit = false; // init_azimuthm, init_elevation and init_radius all given
  double init_azimuth = 0, init_elevation = 0, init_radius = 0;
  bool move_camera = false;
  double delta_a = 0, delta_e = 0, delta_r = 0;
};

// PhysGaussian's particle_filling: interior particles for closed objects, found by
// ray casting on an opacity-weighted density grid over the domain.
struct ParticleFillingSettings {
  int n_grid = 200;                 // filling grid cells per axis (PhysGaussian: 4 x the scene's n_grid)
  double density_threshold = 5.0;   // a cell is dense when its density exceeds this
  double search_threshold = 3.0;    // what a search must meet to count as a wall (a depth in cells with smooth)
  int search_exclude_direction = 5; // 0..5 = +x, -x, +y, -y, +z, -z, not searched (the open side); -1: none
  int ray_cast_direction = 4;       // the direction whose crossing parity decides "inside"; -1: no parity test
  long long max_particles_num = 2000000;
  int max_particles_per_cell = 1;
  bool has_boundary = false;
  std::array<double, 6> boundary{}; // [xmin, xmax, ymin, ymax, zmin, zmax], domain frame
  bool smooth = false;
  bool visualize = false; // filled particles take the nearest Gaussian's appearance
};

// What PhysGaussian does to a 3DGS model before simulating it (PHYSGAUSSIAN_CONFIG.md).
struct ModelPreprocessing {
  double opacity_threshold = 0.0;
  std::vector<double> rotation_degree; // applied in order, about rotation_axis[i]
  std::vector<int> rotation_axis;      // 0, 1, 2 = x, y, z
  bool has_sim_area = false;
  std::array<double, 6> sim_area{}; // [xmin, xmax, ymin, ymax, zmin, zmax], rotated model frame
  double scale = 1.0;
  std::optional<ParticleFillingSettings> particle_filling;
};

struct SceneDescription {
  std::string name = "scene";
  // Time
  double substep_dt = 1e-4, frame_dt = 4e-2;
  int frame_num = 10;
  // Grid
  int n_grid = 50;
  double grid_lim = 2.0;
  ShapeFunction shape_function = ShapeFunction::QuadraticBSpline;
  // How particle passes scatter to nodes: "coloured" (block colours without atomics; the
  // default, measured fastest), "atomic", or "scatter_view" (P2G through Kokkos'
  // ScatterView, the other passes atomic); the last two for comparison.
  std::string scatter = "coloured";
  // On several MPI ranks, how the grid's cells are cut into one box per rank: "slabs"
  // (layers along x) or "bisection" (recursive, across each box's longest side).
  std::string decomposition = "slabs";
  // Every grid block active (a dense grid, for comparisons) instead of the blocks the
  // particles reach.
  bool dense_grid = false;
  // Particles stored in grid-block order at the start (outputs stay in input order),
  // and sorted again at a step's start once the bins' order breaks (jumps in memory)
  // exceed resort_breaks per particle (0: never again).
  bool sort_particles = true;
  double resort_breaks = 0.1;
  // Physics
  Vec3d gravity{0, 0, 0};
  double grid_v_damping_scale = 1.1; // >= 1: no damping
  double rpic_damping = 0.0;
  std::vector<MaterialParams> materials{MaterialParams{}};
  std::vector<MaterialRegion> material_regions;
  std::vector<ShapeSource> shapes;
  std::vector<BoundaryCondition> boundary_conditions;
  // Integrator
  Integrator integrator = Integrator::Explicit;
  bool auto_substep = false; // explicit: sub-step to a CFL-safe dt
  double cfl_number = 0.3;
  ImplicitSettings implicit;
  OutputSettings output;
  CameraSettings camera;
  // A 3DGS model (a .ply, or a model folder whose largest point_cloud/iteration_N is
  // used): its Gaussians become the particles, after `preprocessing`. Empty: the
  // particles come from `shapes`.
  std::string model_path;
  ModelPreprocessing preprocessing;

  double h() const { return grid_lim / n_grid; }
  int steps_per_frame() const;
};

// The return map a material name selects, and its parameters for the kernels.
Plasticity plasticity_of(const MaterialParams& material);
PlasticParameters plastic_parameters(const MaterialParams& material);

// Raised for an invalid scene; `key` names the offending JSON key path.
struct SceneError : std::runtime_error {
  std::string key;
  SceneError(const std::string& key_path, const std::string& message)
      : std::runtime_error(key_path + ": " + message), key(key_path) {}
};

// Sets the base step to dt keeping the physical problem: each impulse keeps its window
// in seconds (num_dt old steps) and its force, so a step longer than the window gets
// the whole impulse; and the grid damping's decay per second: grid_v_damping_scale
// becomes s^(new/old dt).
void rescale_time_step(SceneDescription& scene, double dt);

// Checks values (E > 0, 0 <= nu < 0.5, dt > 0, ...) independent of the source.
void validate_scene(const SceneDescription& scene);

} // namespace ipg

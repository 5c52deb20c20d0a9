#include "benchmarks/reference_problems.hpp"
#include "kernels/transfers.hpp"
#include "solvers/simulation_state.hpp"
#include <cmath>
#include <stdexcept>

namespace ipg::bench {
namespace {

constexpr double kPi = 3.14159265358979323846;

// In input order (row i: particle id i): the run sorts the stored particles again.
std::vector<double> host_positions(const Particles& p) {
  return host_rows_by_id(p.x, p);
}
std::vector<double> host_mass(const Particles& p) {
  return host_rows_by_id(p.mass, p);
}

// The grid spacing must tile the domain exactly: features sit on node planes.
int cells_for(double length, double h) {
  const double n = length / h;
  if (std::abs(n - std::round(n)) > 1e-6) throw std::invalid_argument("h must divide the domain length");
  return static_cast<int>(std::round(n));
}

BoundaryCondition clamp_below_x(double x_end, double h, double centre) {
  BoundaryCondition bc; // grid nodes with x <= x_end (and a little): held at rest
  bc.kind = BoundaryKind::Cuboid;
  bc.point = {0.5 * x_end, centre, centre};
  bc.size = {0.5 * x_end + 1e-3 * h, centre + h, centre + h};
  bc.velocity = {0, 0, 0};
  return bc;
}

// About `frames` frames over `duration`, each a whole number of steps dt (the time
// loop shortens a step that would cross a frame time; these runs need uniform dt).
void set_uniform_frames(SceneDescription& scene, double dt, double duration, int frames) {
  const long steps_per_frame = std::max(1L, std::lround(duration / frames / dt));
  scene.substep_dt = dt;
  scene.frame_dt = steps_per_frame * dt;
  scene.frame_num = static_cast<int>(std::max(1L, std::lround(duration / scene.frame_dt)));
}

} // namespace

// --- Bar ----------------------------------------------------------------------

namespace bar {
constexpr double kLength = 0.8, kFixedX = 0.4, kCentre = 0.8, kHalfSection = 0.1, kDomain = 1.6;
constexpr double kE = 1e5, kDensity = 1000, kAmplitude = 0.01;
} // namespace bar

BarResult run_bar(const BarSetup& setup) {
  using namespace bar;
  BarResult result;
  const double c = std::sqrt(kE / kDensity); // nu = 0: uniaxial stress = uniaxial strain
  const double omega = kPi * c / (2 * kLength);
  result.period_exact = 2 * kPi / omega;
  result.amplitude = kAmplitude;
  const double frame_dt = result.period_exact / 16;
  const int steps_per_frame = std::max(1, static_cast<int>(std::ceil(frame_dt / (setup.courant * setup.h / c))));
  result.dt = frame_dt / steps_per_frame;

  SceneDescription scene;
  scene.name = "bar_vibration";
  scene.grid_lim = kDomain;
  scene.n_grid = cells_for(kDomain, setup.h);
  scene.substep_dt = result.dt;
  scene.frame_dt = frame_dt;
  scene.frame_num = static_cast<int>(std::lround(16 * setup.periods));
  MaterialParams m;
  m.E = kE;
  m.nu = 0.0;
  m.density = kDensity;
  scene.materials = {m};
  ShapeSource body;
  body.center = {kFixedX + 0.5 * kLength, kCentre, kCentre};
  body.half_size = {0.5 * kLength, kHalfSection, kHalfSection};
  body.particles_per_cell = setup.particles_per_cell;
  scene.shapes = {body};
  scene.boundary_conditions = {clamp_below_x(kFixedX, setup.h, kCentre)};
  scene.output.write_frames = false;
  apply_method(scene, setup.method);

  // The first mode from rest position with velocity V sin(pi X / 2L), V = U w; APIC's
  // C starts at the velocity gradient so the transfer sees the exact field.
  std::vector<double> rest, mass, shape_of;
  double modal_mass = 0;
  auto initialise = [&](SimulationState& state) {
    Particles& p = state.particles;
    rest = host_positions(p);
    mass = host_mass(p);
    auto v = Kokkos::create_mirror_view(p.v);
    auto C = Kokkos::create_mirror_view(p.C);
    Kokkos::deep_copy(v, 0.0);
    Kokkos::deep_copy(C, 0.0);
    const double speed = kAmplitude * omega, k = kPi / (2 * kLength);
    shape_of.resize(p.count);
    const auto id = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p.id);
    for (int q = 0; q < p.count; ++q) { // q as stored, i = its id
      const int i = id(q);
      const double xi = rest[3 * i] - kFixedX;
      shape_of[i] = std::sin(k * xi);
      modal_mass += mass[i] * shape_of[i] * shape_of[i];
      v(q, 0) = speed * shape_of[i];
      C(q, 0, 0) = speed * k * std::cos(k * xi);
    }
    Kokkos::deep_copy(p.v, v);
    Kokkos::deep_copy(p.C, C);
  };
  auto modal_amplitude = [&](const std::vector<double>& x) {
    double q = 0;
    for (std::size_t i = 0; i < mass.size(); ++i)
      q += mass[i] * (x[3 * i] - rest[3 * i]) * shape_of[i];
    return q / modal_mass;
  };
  auto on_step = [&](const SimulationState& state, double t) {
    result.history.push_back(
        {t, modal_amplitude(host_positions(state.particles)), kAmplitude * std::sin(omega * t)});
  };
  const RecordedRun run = run_recorded(scene, 0, false, initialise, on_step);
  result.summary = run.summary;
  for (const std::vector<double>& x : run.frames.positions)
    result.frame_q.push_back(modal_amplitude(x));

  double sum_sq = 0;
  for (const auto& [t, q, exact] : result.history) {
    result.max_error = std::max(result.max_error, std::abs(q - exact) / kAmplitude);
    sum_sq += (q - exact) * (q - exact);
  }
  if (!result.history.empty()) result.rms_error = std::sqrt(sum_sq / result.history.size()) / kAmplitude;
  // Period from the zero crossings of q (linear interpolation between steps).
  std::vector<double> crossings;
  for (std::size_t i = 1; i < result.history.size(); ++i) {
    const auto &a = result.history[i - 1], &b = result.history[i];
    if (a[1] != 0 && a[1] * b[1] <= 0 && b[1] != a[1])
      crossings.push_back(a[0] + (b[0] - a[0]) * a[1] / (a[1] - b[1]));
  }
  result.period_measured = crossings.size() >= 2
                               ? 2 * (crossings.back() - crossings.front()) / (crossings.size() - 1)
                               : std::nan(""); // under a period simulated
  return result;
}

double bar_difference(const BarResult& run, const BarResult& reference) {
  double worst = 0;
  for (std::size_t f = 0; f < run.frame_q.size() && f < reference.frame_q.size(); ++f)
    worst = std::max(worst, std::abs(run.frame_q[f] - reference.frame_q[f]) / run.amplitude);
  return worst;
}

// --- Cantilever ---------------------------------------------------------------

namespace cantilever {
constexpr double kLength = 0.8, kThickness = 0.08, kFixedX = 0.2, kCentre = 0.6, kDomain = 1.2;
constexpr double kE = 1.2e8, kDensity = 1000, kGravity = 10; // tip deflection ~ L / 100
} // namespace cantilever

CantileverResult run_cantilever(const CantileverSetup& setup) {
  using namespace cantilever;
  CantileverResult result;
  SceneDescription scene;
  scene.name = "cantilever";
  scene.grid_lim = kDomain;
  scene.n_grid = cells_for(kDomain, setup.h);
  set_uniform_frames(scene, setup.dt, setup.duration, 10);
  scene.gravity = {0, 0, -kGravity};
  scene.grid_v_damping_scale = std::exp(-setup.damping_rate * setup.dt);
  MaterialParams m;
  m.E = kE;
  m.nu = 0.0; // Euler-Bernoulli's beam: no Poisson (plate) stiffening
  m.density = kDensity;
  scene.materials = {m};
  ShapeSource beam;
  beam.center = {kFixedX + 0.5 * kLength, kCentre, kCentre};
  beam.half_size = {0.5 * kLength, 0.5 * kThickness, 0.5 * kThickness};
  beam.particles_per_cell = setup.particles_per_cell;
  scene.shapes = {beam};
  scene.boundary_conditions = {clamp_below_x(kFixedX, setup.h, kCentre)};
  scene.output.write_frames = false;
  apply_method(scene, setup.method);

  // Square section t x t: q = rho g t^2, I = t^4 / 12, shear correction 5/6, G = E / 2.
  const double load = kDensity * kGravity * kThickness * kThickness;
  const double inertia = std::pow(kThickness, 4) / 12;
  result.euler_bernoulli = load * std::pow(kLength, 4) / (8 * kE * inertia);
  result.timoshenko =
      result.euler_bernoulli + load * kLength * kLength / (2 * (5.0 / 6.0) * (kE / 2) * kThickness * kThickness);

  std::vector<double> rest, mass;
  auto initialise = [&](SimulationState& state) {
    rest = host_positions(state.particles);
    mass = host_mass(state.particles);
  };
  const double tip_from = kFixedX + kLength - setup.h / 2; // the last half cell of particles
  auto tip_deflection = [&](const std::vector<double>& x) {
    double sum = 0, weight = 0;
    for (std::size_t i = 0; i < mass.size(); ++i)
      if (rest[3 * i] > tip_from) {
        sum += mass[i] * (rest[3 * i + 2] - x[3 * i + 2]);
        weight += mass[i];
      }
    return sum / weight;
  };
  const RecordedRun run = run_recorded(scene, 0, false, initialise);
  result.summary = run.summary;
  const std::size_t frames = run.frames.positions.size();
  if (frames >= 2) {
    result.tip_deflection = tip_deflection(run.frames.positions.back());
    const double before = tip_deflection(run.frames.positions[frames - 2]);
    result.last_tenth_change = std::abs(result.tip_deflection - before) / std::abs(result.tip_deflection);
    result.tip_speed = std::abs(result.tip_deflection - before) / scene.frame_dt;
    result.relative_error = std::abs(result.tip_deflection - result.euler_bernoulli) / result.euler_bernoulli;
  }
  return result;
}

// --- Free fall and spin -------------------------------------------------------

RigidResult run_rigid(const RigidSetup& setup) {
  RigidResult result;
  SceneDescription scene;
  scene.grid_lim = 2.0;
  scene.n_grid = cells_for(scene.grid_lim, setup.h);
  set_uniform_frames(scene, setup.dt, setup.duration, 8);
  scene.output.write_frames = false;
  MaterialParams m;
  m.nu = 0.3;
  ShapeSource body;
  body.particles_per_cell = setup.particles_per_cell;
  const Vec3d start{1.0, 1.0, 1.5}, initial_velocity{0.5, 0.0, 0.2}, gravity{0, 0, -9.8};
  const double omega = 2 * kPi; // one turn per second about z
  if (setup.kind == RigidKind::FreeFall) {
    scene.name = "free_fall";
    m.E = 1e5;
    m.density = 1000;
    scene.gravity = gravity;
    body.kind = ShapeKind::Box;
    body.center = start;
    body.half_size = {0.1, 0.1, 0.1};
    body.velocity = initial_velocity;
  } else {
    scene.name = "spin";
    m.E = 1e6; // centrifugal strain rho w^2 R^2 / E ~ 1.6e-4
    m.density = 100;
    body.kind = ShapeKind::Sphere;
    body.center = {1.0, 1.0, 1.0};
    body.radius = 0.2;
  }
  scene.materials = {m};
  scene.shapes = {body};
  apply_method(scene, setup.method);

  std::vector<double> rest, mass;
  double total_mass = 0;
  Vec3 initial_angular{{0, 0, 0}};
  auto initialise = [&](SimulationState& state) {
    Particles& p = state.particles;
    rest = host_positions(p);
    mass = host_mass(p);
    for (double mi : mass)
      total_mass += mi;
    if (setup.kind != RigidKind::Spin) return;
    // Rigid rotation v = w x (x - c); its gradient is APIC's C.
    auto v = Kokkos::create_mirror_view(p.v);
    auto C = Kokkos::create_mirror_view(p.C);
    Kokkos::deep_copy(C, 0.0);
    const auto id = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), p.id);
    for (int q = 0; q < p.count; ++q) { // q as stored, rest in input order
      const int i = id(q);
      v(q, 0) = -omega * (rest[3 * i + 1] - body.center[1]);
      v(q, 1) = omega * (rest[3 * i] - body.center[0]);
      v(q, 2) = 0;
      C(q, 0, 1) = -omega;
      C(q, 1, 0) = omega;
    }
    Kokkos::deep_copy(p.v, v);
    Kokkos::deep_copy(p.C, C);
    initial_angular = particle_momentum(p, scene.shape_function, scene.h()).angular;
  };
  auto on_step = [&](const SimulationState& state, double t) {
    const std::vector<double> x = host_positions(state.particles);
    double com[3] = {0, 0, 0};
    for (std::size_t i = 0; i < mass.size(); ++i)
      for (int d = 0; d < 3; ++d)
        com[d] += mass[i] * x[3 * i + d] / total_mass;
    if (setup.kind == RigidKind::FreeFall) {
      double error = 0;
      for (int d = 0; d < 3; ++d) {
        const double exact = start[d] + initial_velocity[d] * t + 0.5 * gravity[d] * t * t;
        error += (com[d] - exact) * (com[d] - exact);
      }
      result.com_error = std::max(result.com_error, std::sqrt(error));
      return;
    }
    double drift_sq = 0, cross = 0, dot = 0;
    for (int d = 0; d < 3; ++d)
      drift_sq += (com[d] - body.center[d]) * (com[d] - body.center[d]);
    for (std::size_t i = 0; i < mass.size(); ++i) {
      const double X = rest[3 * i] - body.center[0], Y = rest[3 * i + 1] - body.center[1];
      const double px = x[3 * i] - com[0], py = x[3 * i + 1] - com[1];
      cross += mass[i] * (X * py - Y * px);
      dot += mass[i] * (X * px + Y * py);
    }
    result.com_error = std::max(result.com_error, std::sqrt(drift_sq));
    double angle = std::atan2(cross, dot);
    const double expected = omega * t;
    angle += 2 * kPi * std::round((expected - angle) / (2 * kPi)); // unwrap near w t
    result.angle_error = std::max(result.angle_error, std::abs(angle - expected));
    const Vec3 L = particle_momentum(state.particles, scene.shape_function, scene.h()).angular;
    const double norm0 =
        std::sqrt(initial_angular[0] * initial_angular[0] + initial_angular[1] * initial_angular[1] +
                  initial_angular[2] * initial_angular[2]);
    double change = 0;
    for (int d = 0; d < 3; ++d)
      change += (L[d] - initial_angular[d]) * (L[d] - initial_angular[d]);
    result.angular_momentum_drift = std::max(result.angular_momentum_drift, std::sqrt(change) / norm0);
  };
  result.summary = run_recorded(scene, 0, false, initialise, on_step).summary;
  return result;
}

} // namespace ipg::bench

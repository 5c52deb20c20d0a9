// A 3DGS model as a run's particles and back out as PLY frames: the identity at rest,
// a rigid rotation carried into positions, covariances and SH, sim_area's unmoved
// Gaussians, and the particle volumes.
#include "core/gaussian_math.hpp"
#include "core/gaussian_ply.hpp"
#include "core/model_generator.hpp"
#include "solvers/model_input.hpp"
#include "solvers/simulation_state.hpp"
#include <cmath>
#include <filesystem>
#include <gtest/gtest.h>
#include <set>

namespace ipg {
namespace {

namespace fs = std::filesystem;

struct TempDir {
  fs::path path;
  explicit TempDir(const std::string& name) : path(fs::temp_directory_path() / ("ipg_model_input_" + name)) {
    fs::remove_all(path);
    fs::create_directories(path);
  }
  ~TempDir() { fs::remove_all(path); }
};

SceneDescription model_scene(const std::string& ply) {
  SceneDescription scene;
  scene.name = "model_input_test";
  scene.n_grid = 32;
  scene.grid_lim = 2.0;
  scene.model_path = ply;
  scene.preprocessing.opacity_threshold = 0.02;
  return scene;
}

std::string write_model(const TempDir& dir, SyntheticShape shape, std::size_t count, int sh_degree) {
  const std::string ply = (dir.path / "model.ply").string();
  write_gaussian_ply(ply, generate_model(shape, count, sh_degree, 7u));
  return ply;
}

TEST(ModelInput, FrameZeroIsTheThresholdedInputBitForBit) {
  TempDir dir("identity");
  const std::string ply = write_model(dir, SyntheticShape::Sphere, 3000, 3);
  SimulationState state(model_scene(ply));
  ASSERT_TRUE(state.model);
  ModelFrameWriter writer(state.model, dir.path.string(), PlyFormat::BinaryLittleEndian);
  writer.write(state, 0);
  const GaussianModel input = read_gaussian_ply(ply);
  const GaussianModel frame = read_gaussian_ply((dir.path / "ply/frame_000000.ply").string());
  const GaussianModel& kept = state.model->prepared.model;
  EXPECT_LT(kept.count, input.count); // the floaters fall below the threshold
  ASSERT_EQ(frame.count, kept.count);
  for (std::size_t g = 0; g < kept.count; ++g) {
    ASSERT_EQ(frame.position[g], kept.position[g]);
    ASSERT_EQ(frame.log_scale[g], kept.log_scale[g]);
    ASSERT_EQ(frame.rotation[g], kept.rotation[g]);
  }
  EXPECT_EQ(frame.f_rest, kept.f_rest);
}

// Every particle turned rigidly by R about the domain point c: x -> c + R (x - c), F = R.
void rotate_state(SimulationState& state, const Mat3& r, const Vec3& c) {
  auto x = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), state.particles.x);
  auto f = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), state.particles.F);
  for (int p = 0; p < state.particles.count; ++p) {
    const Vec3 d = vec3(x(p, 0) - c[0], x(p, 1) - c[1], x(p, 2) - c[2]);
    const Vec3 turned = r * d;
    for (int a = 0; a < 3; ++a) {
      x(p, a) = c[a] + turned[a];
      for (int b = 0; b < 3; ++b)
        f(p, a, b) = r(a, b);
    }
  }
  Kokkos::deep_copy(state.particles.x, x);
  Kokkos::deep_copy(state.particles.F, f);
}

TEST(ModelInput, RigidRotationTurnsPositionsCovariancesAndColours) {
  TempDir dir("rotation");
  const std::string ply = write_model(dir, SyntheticShape::Box, 2000, 3);
  SceneDescription scene = model_scene(ply);
  scene.preprocessing.rotation_degree = {30.0}; // the model frame differs from the domain's
  scene.preprocessing.rotation_axis = {1};
  SimulationState state(scene);
  const ModelInput& input = *state.model;
  const Mat3 r =
      rotation_from_quaternion(Quat{std::cos(0.4), 0.3 * std::sin(0.4), 0.0, std::sqrt(0.91) * std::sin(0.4)});
  rotate_state(state, r, vec3(1, 1, 1));
  ModelFrameWriter writer(state.model, dir.path.string(), PlyFormat::BinaryLittleEndian);
  writer.write(state, 1);
  const GaussianModel frame = read_gaussian_ply((dir.path / "ply/frame_000001.ply").string());
  const GaussianModel& rest = input.prepared.model;
  ASSERT_EQ(frame.count, rest.count);
  // In the model frame the same rotation is Rm = T^T R T (T the preprocessing rotation).
  const Mat3& t = input.prepared.transform.rotation;
  const Mat3 rm = transpose(t) * r * t;
  const Vec3d centre_domain{1, 1, 1};
  const Vec3d centre = input.prepared.transform.to_model(centre_domain);
  double worst_position = 0, worst_covariance = 0, worst_colour = 0;
  for (std::size_t g = 0; g < rest.count; ++g) {
    const Vec3 d =
        vec3(rest.position[g][0] - centre[0], rest.position[g][1] - centre[1], rest.position[g][2] - centre[2]);
    const Vec3 expected = rm * d;
    for (int a = 0; a < 3; ++a)
      worst_position = std::max(worst_position, std::abs(frame.position[g][a] - centre[a] - expected[a]));
    const auto& s0 = rest.log_scale[g];
    const auto& q0 = rest.rotation[g];
    const Mat3 sigma0 =
        covariance_from_log_scale_rotation(vec3(s0[0], s0[1], s0[2]), Quat{q0[0], q0[1], q0[2], q0[3]});
    const auto& s1 = frame.log_scale[g];
    const auto& q1 = frame.rotation[g];
    const Mat3 sigma1 =
        covariance_from_log_scale_rotation(vec3(s1[0], s1[1], s1[2]), Quat{q1[0], q1[1], q1[2], q1[3]});
    const Mat3 expected_sigma = rm * sigma0 * transpose(rm);
    double scale = 0;
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b)
        scale = std::max(scale, std::abs(expected_sigma(a, b)));
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b)
        worst_covariance = std::max(worst_covariance, std::abs(sigma1(a, b) - expected_sigma(a, b)) / scale);
    // What the Gaussian showed toward d it now shows toward Rm d.
    const double* rest0 = &rest.f_rest[g * rest.rest_per_gaussian()];
    const double* rest1 = &frame.f_rest[g * frame.rest_per_gaussian()];
    const Vec3 view = vec3(0.48, -0.6, 0.64);
    const Vec3 turned = rm * view;
    for (int c = 0; c < 3; ++c) {
      const double before = sh_evaluate(3, rest.f_dc[g][c], rest0 + 15 * c, view);
      const double after = sh_evaluate(3, frame.f_dc[g][c], rest1 + 15 * c, turned);
      worst_colour = std::max(worst_colour, std::abs(after - before));
    }
  }
  // The PLY stores float: positions and coefficients round to about 1e-7 relative.
  EXPECT_LT(worst_position, 1e-6);
  EXPECT_LT(worst_covariance, 1e-5);
  EXPECT_LT(worst_colour, 1e-5);
}

TEST(ModelInput, GaussiansOutsideSimAreaStayUnmoved) {
  TempDir dir("sim_area");
  const std::string ply = write_model(dir, SyntheticShape::Sphere, 3000, 1);
  SceneDescription scene = model_scene(ply);
  scene.preprocessing.has_sim_area = true;
  scene.preprocessing.sim_area = {-10, 0.0, -10, 10, -10, 10}; // the half with x < 0
  SimulationState state(scene);
  const ModelInput& input = *state.model;
  const std::size_t simulated = input.prepared.simulated.size();
  ASSERT_GT(simulated, 0u);
  ASSERT_LT(simulated, input.prepared.model.count);
  EXPECT_EQ(static_cast<std::size_t>(state.particles.count), simulated);
  const Mat3 r = rotation_from_quaternion(Quat{std::cos(0.2), 0, 0, std::sin(0.2)});
  rotate_state(state, r, vec3(1, 1, 1));
  ModelFrameWriter writer(state.model, dir.path.string(), PlyFormat::Ascii);
  writer.write(state, 3);
  const GaussianModel frame = read_gaussian_ply((dir.path / "ply/frame_000003.ply").string());
  const GaussianModel& rest = input.prepared.model;
  std::set<std::size_t> moved(input.prepared.simulated.begin(), input.prepared.simulated.end());
  int unmoved_checked = 0;
  for (std::size_t g = 0; g < rest.count; ++g) {
    if (moved.count(g)) continue;
    ASSERT_EQ(frame.position[g], rest.position[g]) << g;
    ASSERT_EQ(frame.rotation[g], rest.rotation[g]) << g;
    ++unmoved_checked;
  }
  EXPECT_GT(unmoved_checked, 0);
}

TEST(ModelInput, VolumesSumToTheOccupiedCellsAndMassesFollowTheRegions) {
  TempDir dir("volume");
  const std::string ply = write_model(dir, SyntheticShape::Sphere, 4000, 0);
  SceneDescription scene = model_scene(ply);
  scene.materials[0].density = 200;
  MaterialRegion light; // the upper half is lighter
  light.center = {1, 1, 1.5};
  light.half_size = {1, 1, 0.5};
  light.E = scene.materials[0].E;
  light.nu = scene.materials[0].nu;
  light.density = 70;
  scene.material_regions = {light};
  SimulationState state(scene);
  auto x = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), state.particles.x);
  auto volume = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), state.particles.volume0);
  auto mass = Kokkos::create_mirror_view_and_copy(Kokkos::HostSpace(), state.particles.mass);
  std::set<long long> cells;
  double sum = 0;
  const double h = scene.h();
  for (int p = 0; p < state.particles.count; ++p) {
    long long key = 0;
    for (int a = 0; a < 3; ++a)
      key = key * scene.n_grid + static_cast<long long>(std::floor(x(p, a) / h));
    cells.insert(key);
    sum += volume(p);
    const double density = x(p, 2) >= 1.0 ? 70.0 : 200.0;
    ASSERT_NEAR(mass(p), density * volume(p), 1e-12 * mass(p)) << p;
  }
  EXPECT_NEAR(sum, cells.size() * h * h * h, 1e-9 * sum);
}

TEST(ModelInput, FilledParticlesAreSimulatedAndWrittenWhenVisible) {
  TempDir dir("filling");
  const std::string ply = write_model(dir, SyntheticShape::Sphere, 20000, 1);
  SceneDescription scene = model_scene(ply);
  ParticleFillingSettings filling;
  filling.n_grid = 64;
  filling.visualize = true;
  scene.preprocessing.particle_filling = filling;
  SimulationState state(scene);
  const ModelInput& input = *state.model;
  const std::size_t filled = input.filled_position.size();
  // The unit sphere normalised to diameter 1 around (1, 1, 1): its interior is about
  // (pi / 6) / (2 / 64)^3 = 17k filling cells, one particle each.
  EXPECT_GT(filled, 10000u);
  EXPECT_EQ(static_cast<std::size_t>(state.particles.count), input.prepared.position.size() + filled);
  for (const Vec3d& x : input.filled_position) {
    const double r = std::sqrt((x[0] - 1) * (x[0] - 1) + (x[1] - 1) * (x[1] - 1) + (x[2] - 1) * (x[2] - 1));
    ASSERT_LT(r, 0.5 + 2.0 / 64 * std::sqrt(3.0));
  }
  ModelFrameWriter writer(state.model, dir.path.string(), PlyFormat::BinaryLittleEndian);
  writer.write(state, 0);
  const GaussianModel frame = read_gaussian_ply((dir.path / "ply/frame_000000.ply").string());
  EXPECT_EQ(frame.count, input.prepared.model.count + filled);
}

TEST(ModelInput, ModelThatDoesNotFitTheGridIsRefusedNamingTheKeys) {
  TempDir dir("too_big");
  const std::string ply = write_model(dir, SyntheticShape::Sphere, 500, 0);
  SceneDescription scene = model_scene(ply);
  scene.preprocessing.scale = 2.5; // spans [-0.25, 2.25]: beyond the 2 m domain
  try {
    SimulationState state(scene);
    FAIL() << "expected a SceneError";
  } catch (const SceneError& e) {
    EXPECT_NE(std::string(e.what()).find("scale"), std::string::npos) << e.what();
  }
}

} // namespace
} // namespace ipg

// The splat renderer against closed forms: one Gaussian's footprint, depth order,
// SH colour by direction, an empty view; cameras from cameras.json and the orbit; and
// the rest state of a simulated model rendering as the model itself.
#include "core/camera.hpp"
#include "core/gaussian_math.hpp"
#include "core/gaussian_ply.hpp"
#include "core/model_generator.hpp"
#include "kernels/splat_renderer.hpp"
#include "solvers/frame_renderer.hpp"
#include "solvers/integrator_factory.hpp"
#include "solvers/model_input.hpp"
#include "solvers/simulation_state.hpp"
#include <cmath>
#include <filesystem>
#include <fstream>
#include <gtest/gtest.h>
#include <limits>

namespace ipg {
namespace {

namespace fs = std::filesystem;

struct Blob {
  Vec3d mean;
  double sigma;
  float opacity;
  Vec3d colour;                  // the view-independent colour (DC)
  std::vector<double> rest = {}; // degree-1 rest coefficients, 3 per channel (channel-major)
};

// Isotropic Gaussians; degree 1 when any has rest coefficients.
SplatCloud cloud_of(const std::vector<Blob>& blobs) {
  int degree = 0;
  for (const Blob& b : blobs)
    if (!b.rest.empty()) degree = 1;
  SplatCloud cloud(static_cast<int>(blobs.size()), degree);
  auto mean = Kokkos::create_mirror_view(cloud.mean);
  auto cov = Kokkos::create_mirror_view(cloud.covariance);
  auto opacity = Kokkos::create_mirror_view(cloud.opacity);
  auto sh = Kokkos::create_mirror_view(cloud.sh);
  Kokkos::deep_copy(sh, 0.0f);
  const int k = cloud.coefficients();
  for (std::size_t g = 0; g < blobs.size(); ++g) {
    const Blob& b = blobs[g];
    for (int d = 0; d < 3; ++d)
      mean(g, d) = b.mean[d];
    const double var = b.sigma * b.sigma;
    const double c[6] = {var, 0, 0, var, 0, var};
    for (int e = 0; e < 6; ++e)
      cov(g, e) = c[e];
    opacity(g) = b.opacity;
    for (int ch = 0; ch < 3; ++ch) {
      sh(g, ch * k) = static_cast<float>((b.colour[ch] - 0.5) / kShC0);
      for (std::size_t j = 0; j < b.rest.size() / 3; ++j)
        sh(g, ch * k + 1 + j) = static_cast<float>(b.rest[3 * ch + j]);
    }
  }
  Kokkos::deep_copy(cloud.mean, mean);
  Kokkos::deep_copy(cloud.covariance, cov);
  Kokkos::deep_copy(cloud.opacity, opacity);
  Kokkos::deep_copy(cloud.sh, sh);
  return cloud;
}

// Looking along +z from the origin; an odd size puts the optical axis on a pixel centre.
Camera axis_camera(int size = 65, double focal = 400) {
  Camera c;
  c.width = c.height = size;
  c.fx = c.fy = focal;
  c.cx = c.cy = 0.5 * size;
  return c;
}

float pixel(const std::vector<float>& image, const Camera& c, int x, int y, int ch) {
  return image[3 * (static_cast<std::size_t>(y) * c.width + x) + ch];
}

} // namespace

// An isotropic Gaussian of std sigma at depth z on the axis projects to a 2D Gaussian of
// variance (f sigma / z)^2 + 0.3 px^2 (the low-pass dilation), peak = its opacity.
TEST(SplatRenderer, IsotropicGaussianHeadOnHasTheAnalyticFootprint) {
  const double sigma = 0.05, z = 2.0, focal = 400;
  const float opacity = 0.6f;
  const Camera camera = axis_camera(65, focal);
  SplatRenderer renderer;
  const std::vector<float> image = renderer.render(cloud_of({{{0, 0, z}, sigma, opacity, {1, 1, 1}}}), camera, {});
  const double s2 = std::pow(focal * sigma / z, 2) + 0.3;
  const float peak = pixel(image, camera, 32, 32, 0);
  EXPECT_NEAR(peak, opacity, 0.01 * opacity);
  // Width: where the row through the centre falls to half the peak (interpolated).
  double half_width = 0;
  for (int x = 32; x < 64; ++x) {
    const float a = pixel(image, camera, x, 32, 0), b = pixel(image, camera, x + 1, 32, 0);
    if (a >= 0.5f * peak && b < 0.5f * peak) {
      half_width = (x - 32) + (a - 0.5 * peak) / (a - b);
      break;
    }
  }
  const double expected_half_width = std::sqrt(2.0 * std::log(2.0) * s2);
  std::printf("peak %.5f (opacity %.2f), half width %.4f px (analytic %.4f)\n", peak, opacity, half_width,
              expected_half_width);
  EXPECT_NEAR(half_width, expected_half_width, 0.01 * expected_half_width);
  // Every pixel above the 1/255 cut-off follows the closed form; the rest is background.
  for (int y = 0; y < 65; ++y)
    for (int x = 0; x < 65; ++x) {
      const double r2 = std::pow(x - 32, 2) + std::pow(y - 32, 2);
      const double alpha = opacity * std::exp(-0.5 * r2 / s2);
      const double expected = alpha >= 1.0 / 255 ? alpha : 0.0;
      ASSERT_NEAR(pixel(image, camera, x, y, 1), expected, 2e-6) << x << ", " << y;
    }
}

// A red Gaussian in front of a blue one: C = a r + (1 - a) a b over a black
// background, in either input order.
TEST(SplatRenderer, OverlappingGaussiansCompositeInDepthOrder) {
  const Blob red{{0, 0, 2.0}, 0.05, 0.8f, {1, 0, 0}}, blue{{0, 0, 3.0}, 0.08, 0.8f, {0, 0, 1}};
  const Camera camera = axis_camera();
  SplatRenderer renderer;
  const std::vector<float> front_first = renderer.render(cloud_of({red, blue}), camera, {});
  const std::vector<float> back_first = renderer.render(cloud_of({blue, red}), camera, {});
  EXPECT_EQ(front_first, back_first);
  EXPECT_NEAR(pixel(front_first, camera, 32, 32, 0), 0.8, 1e-6);
  EXPECT_NEAR(pixel(front_first, camera, 32, 32, 1), 0.0, 1e-6);
  EXPECT_NEAR(pixel(front_first, camera, 32, 32, 2), 0.2 * 0.8, 1e-6);
  // Moved behind, the blue one is the one in front.
  Blob near_blue = blue;
  near_blue.mean[2] = 1.5;
  const std::vector<float> swapped = renderer.render(cloud_of({red, near_blue}), camera, {});
  EXPECT_NEAR(pixel(swapped, camera, 32, 32, 2), 0.8, 1e-6);
  EXPECT_NEAR(pixel(swapped, camera, 32, 32, 0), 0.2 * 0.8, 1e-6);
}

// Degree 0 looks the same from every side; a degree-1 term changes the colour by
// -C1 y c1 + C1 z c2 - C1 x c3 for the unit direction (x, y, z) from the camera.
TEST(SplatRenderer, ShColourFollowsTheViewDirection) {
  const Vec3d centre{0.3, -0.2, 0.5};
  const OrbitFrame frame = orbit_frame(centre, {0, 0, 1});
  const Camera intrinsics = axis_camera();
  const Blob flat{centre, 0.05, 0.5f, {0.5, 0.6, 0.9}};
  Blob shaded = flat;
  shaded.rest = {0.3, -0.2, 0.25, 0, 0, 0, 0, 0, 0}; // red only
  SplatRenderer renderer;
  for (double azimuth : {0.0, 70.0, 160.0, -110.0})
    for (double elevation : {-30.0, 10.0, 55.0}) {
      const Camera camera = orbit_camera(frame, azimuth, elevation, 2.0, intrinsics);
      const std::vector<float> plain = renderer.render(cloud_of({flat}), camera, {});
      // The orbit centre projects onto the principal point, the centre pixel.
      for (int ch = 0; ch < 3; ++ch)
        ASSERT_NEAR(pixel(plain, camera, 32, 32, ch), 0.5 * flat.colour[ch], 1e-6);
      Vec3d dir;
      for (int d = 0; d < 3; ++d)
        dir[d] = (centre[d] - camera.centre[d]) / 2.0;
      const double red = flat.colour[0] - kShC1 * dir[1] * 0.3 + kShC1 * dir[2] * -0.2 - kShC1 * dir[0] * 0.25;
      const std::vector<float> lit = renderer.render(cloud_of({shaded}), camera, {});
      ASSERT_NEAR(pixel(lit, camera, 32, 32, 0), 0.5 * red, 1e-6) << azimuth << ", " << elevation;
      ASSERT_NEAR(pixel(lit, camera, 32, 32, 1), 0.5 * flat.colour[1], 1e-6);
    }
}

TEST(SplatRenderer, EmptyViewIsTheBackground) {
  const Camera camera = axis_camera(40);
  RenderSettings white;
  white.background = {1, 1, 1};
  SplatRenderer renderer;
  // Behind the camera, and in front but closer than the near plane.
  const SplatCloud cloud = cloud_of({{{0, 0, -1}, 0.3, 0.9f, {1, 0, 0}}, {{0, 0, 0.1}, 0.3, 0.9f, {1, 0, 0}}});
  const std::vector<float> image = renderer.render(cloud, camera, white);
  for (float v : image)
    ASSERT_EQ(v, 1.0f);
  EXPECT_EQ(renderer.stats().visible, 0);
  EXPECT_EQ(renderer.render(SplatCloud(0, 0), camera, white), image);
}

TEST(Camera, CamerasJsonIsReadAsCameraToWorldAndBadFilesAreRefused) {
  const fs::path dir = fs::temp_directory_path() / "ipg_cameras_json";
  fs::create_directories(dir);
  const std::string path = (dir / "cameras.json").string();
  // Camera at (0, -3, 0) looking along +y, z up: right = +x, down = -z, forward = +y.
  std::ofstream(path) << R"([{"id": 0, "img_name": "a", "width": 64, "height": 48, "position": [0, -3, 0],
      "rotation": [[1, 0, 0], [0, 0, 1], [0, -1, 0]], "fy": 50, "fx": 60}])";
  const std::vector<Camera> cameras = read_cameras_json(path);
  ASSERT_EQ(cameras.size(), 1u);
  const Camera& c = cameras[0];
  EXPECT_EQ(c.axes[0], (Vec3d{1, 0, 0}));
  EXPECT_EQ(c.axes[1], (Vec3d{0, 0, -1}));
  EXPECT_EQ(c.axes[2], (Vec3d{0, 1, 0}));
  EXPECT_EQ(c.fx, 60);
  EXPECT_EQ(c.cx, 32);
  // A Gaussian at the world origin appears at the image centre; one above it, higher up.
  SplatRenderer renderer;
  const std::vector<float> image =
      renderer.render(cloud_of({{{0, 0, 0.5}, 0.02, 0.9f, {1, 1, 1}}}), resized(c, 64, 48), {});
  int brightest = 0;
  for (int y = 0; y < 48; ++y)
    if (pixel(image, c, 32, y, 0) > pixel(image, c, 32, brightest, 0)) brightest = y;
  EXPECT_EQ(brightest, 24 - 9); // 0.5 m up at 3 m: 50 * 0.5 / 3 = 8.3 px above the centre row
  for (const char* bad : {"[]", "{", R"([{"width": 64}])",
                          R"([{"width": 64, "height": 48, "fx": 1, "fy": 1, "position": [0, 0, 0],
                               "rotation": [[2, 0, 0], [0, 1, 0], [0, 0, 1]]}])"}) {
    std::ofstream(path, std::ios::trunc) << bad;
    EXPECT_THROW(read_cameras_json(path), std::runtime_error) << bad;
  }
  fs::remove_all(dir);
}

// PhysGaussian's orbit: the camera sits at its (azimuth, elevation, radius) and looks at
// the centre with its y axis toward -up; orbit_coordinates inverts it.
TEST(Camera, OrbitCameraLooksAtTheCentreFromItsCoordinates) {
  const OrbitFrame frame = orbit_frame({1, 2, 3}, {0, 0, 2});
  const Camera c = orbit_camera(frame, 40, 25, 3.5, axis_camera());
  const Vec3d rae = orbit_coordinates(frame, c.centre);
  EXPECT_NEAR(rae[0], 3.5, 1e-12);
  EXPECT_NEAR(rae[1], 40, 1e-9);
  EXPECT_NEAR(rae[2], 25, 1e-9);
  double forward_dot = 0, down_up = 0;
  for (int d = 0; d < 3; ++d) {
    forward_dot += c.axes[2][d] * (frame.centre[d] - c.centre[d]) / 3.5;
    down_up += c.axes[1][d] * frame.up[d];
  }
  EXPECT_NEAR(forward_dot, 1.0, 1e-12);
  EXPECT_LT(down_up, 0); // image "down" points down
  EXPECT_THROW(orbit_camera(frame, 0, 90, 1, axis_camera()), std::invalid_argument);
}

// A generated model simulated at rest (no gravity, no load) and written back renders as
// the input model itself: the simulation's identity transform is exact to >= 40 dB.
TEST(SplatRenderer, RestFrameOfASimulatedModelRendersAsTheModel) {
  const fs::path dir = fs::temp_directory_path() / "ipg_render_rest";
  fs::remove_all(dir);
  fs::create_directories(dir);
  const std::string ply = (dir / "model.ply").string();
  write_gaussian_ply(ply, generate_model(SyntheticShape::Plant, 4000, 3, 5u));
  SceneDescription scene;
  scene.name = "render_rest";
  scene.n_grid = 32;
  scene.model_path = ply;
  scene.substep_dt = 1e-4;
  scene.preprocessing.opacity_threshold = 0.0;
  SimulationState state(scene);
  auto integrator = make_integrator(state);
  for (int s = 0; s < 5; ++s)
    ASSERT_TRUE(integrator->step(s * 1e-4, 1e-4).converged);
  ModelFrameWriter moved(state.model, dir.string(), PlyFormat::BinaryLittleEndian);
  moved.update(state.particles, 1);
  const GaussianModel input = read_gaussian_ply(ply);
  const SyntheticBounds bounds = synthetic_bounds(SyntheticShape::Plant);
  const Vec3d centre{0.5 * (bounds.lower[0] + bounds.upper[0]), 0.5 * (bounds.lower[1] + bounds.upper[1]),
                     0.5 * (bounds.lower[2] + bounds.upper[2])};
  const Camera camera = orbit_camera(orbit_frame(centre, {0, 0, 1}), 30, 20, 2.5, pinhole_camera(400, 400, 40));
  SplatRenderer renderer;
  const std::vector<float> reference = renderer.render(splat_cloud_from_model(input), camera, {});
  const auto psnr_against_reference = [&](const GaussianModel& model) {
    const std::vector<float> image = renderer.render(splat_cloud_from_model(model), camera, {});
    double squared = 0;
    for (std::size_t i = 0; i < reference.size(); ++i)
      squared += std::pow(double(reference[i]) - image[i], 2);
    const double mse = squared / reference.size();
    return mse > 0 ? 10 * std::log10(1.0 / mse) : std::numeric_limits<double>::infinity();
  };
  double lit = 0;
  for (float v : reference)
    lit += v > 0.05f ? 1 : 0;
  EXPECT_GT(lit, 0.02 * reference.size()); // the plant is in view
  const double rest = psnr_against_reference(moved.model());
  // The measure is not blind: every Gaussian widened by 25 % (F = 1.25 I, positions
  // kept) falls below 40 dB (the plant covers a small part of the view).
  Kokkos::deep_copy(state.particles.F, 0.0);
  auto f = Kokkos::create_mirror_view(state.particles.F);
  Kokkos::deep_copy(f, state.particles.F);
  for (int p = 0; p < state.particles.count; ++p)
    for (int d = 0; d < 3; ++d)
      f(p, d, d) = 1.25;
  Kokkos::deep_copy(state.particles.F, f);
  moved.update(state.particles, 2);
  const double widened = psnr_against_reference(moved.model());
  std::printf("against the model: rest frame PSNR %.1f dB, Gaussians 25 %% wider %.1f dB\n", rest, widened);
  EXPECT_GE(rest, 40.0);
  EXPECT_LT(widened, 40.0);
  fs::remove_all(dir);
}

TEST(FrameRenderer, CamerasJsonIsFoundBesideTheModel) {
  const fs::path dir = fs::temp_directory_path() / "ipg_find_cameras";
  fs::remove_all(dir);
  fs::create_directories(dir / "point_cloud/iteration_30000");
  std::ofstream(dir / "point_cloud/iteration_30000/point_cloud.ply") << "ply";
  EXPECT_EQ(find_cameras_json(dir.string()), "");
  std::ofstream(dir / "cameras.json") << "[]";
  EXPECT_EQ(find_cameras_json(dir.string()), (dir / "cameras.json").string());
  EXPECT_EQ(find_cameras_json((dir / "point_cloud/iteration_30000/point_cloud.ply").string()),
            (dir / "cameras.json").string());
  fs::remove_all(dir);
}

} // namespace ipg

// PhysGaussian's preprocessing of a 3DGS model against positions computed by hand.
#include "core/model_preprocessing.hpp"
#include <cmath>
#include <gtest/gtest.h>

namespace ipg {
namespace {

double logit(double p) {
  return std::log(p / (1 - p));
}

// Four Gaussians: one nearly transparent, three opaque at known places.
GaussianModel four_gaussians() {
  GaussianModel model;
  model.sh_degree = 0;
  model.resize(4, false);
  const Vec3d positions[4] = {{0, 0, 0}, {2, 0, 0}, {0, 1, 0}, {5, 5, 5}};
  const double opacity[4] = {0.9, 0.9, 0.9, 0.01};
  for (std::size_t g = 0; g < 4; ++g) {
    model.position[g] = positions[g];
    model.opacity_logit[g] = logit(opacity[g]);
    model.log_scale[g] = {std::log(0.1), std::log(0.1), std::log(0.1)};
    model.rotation[g] = {1, 0, 0, 0};
    model.f_dc[g] = {0.1 * g, 0, 0};
  }
  return model;
}

void expect_near(const Vec3d& a, const Vec3d& b, double tolerance = 1e-12) {
  for (int d = 0; d < 3; ++d)
    EXPECT_NEAR(a[d], b[d], tolerance) << "component " << d;
}

TEST(ModelPreprocessing, ThresholdRotationNormalisation) {
  ModelPreprocessing settings;
  settings.opacity_threshold = 0.02;
  settings.rotation_degree = {90.0};
  settings.rotation_axis = {0}; // about x: (x, y, z) -> (x, -z, y)
  settings.scale = 0.5;
  const PreparedModel prepared = preprocess_model(four_gaussians(), settings);
  EXPECT_EQ(prepared.dropped_by_opacity, 1u);
  ASSERT_EQ(prepared.model.count, 3u);
  ASSERT_EQ(prepared.simulated.size(), 3u);
  // Rotated: (0,0,0), (2,0,0), (0,0,1). Bounding box [0,2]x[0,0]x[0,1]: centre
  // (1, 0, 0.5), largest extent 2, factor 0.5 / 2 = 0.25, then + (1, 1, 1).
  EXPECT_DOUBLE_EQ(prepared.transform.factor, 0.25);
  expect_near(prepared.position[0], {0.75, 1.0, 0.875});
  expect_near(prepared.position[1], {1.25, 1.0, 0.875});
  expect_near(prepared.position[2], {0.75, 1.0, 1.125});
  // Isotropic sigma 0.1 scaled by 0.25: variance 6.25e-4 on the diagonal.
  EXPECT_NEAR(prepared.covariance[0][0], 6.25e-4, 1e-15);
  EXPECT_NEAR(prepared.covariance[0][4], 6.25e-4, 1e-15);
  EXPECT_NEAR(prepared.covariance[0][1], 0.0, 1e-15);
  EXPECT_NEAR(prepared.opacity[0], 0.9, 1e-12);
  // The inverse transform returns the model frame.
  for (std::size_t i = 0; i < 3; ++i)
    expect_near(prepared.transform.to_model(prepared.position[i]), prepared.model.position[prepared.simulated[i]]);
}

TEST(ModelPreprocessing, SimAreaSelectsInTheRotatedFrameAndNormalisesTheSelection) {
  ModelPreprocessing settings;
  settings.opacity_threshold = 0.02;
  settings.rotation_degree = {90.0};
  settings.rotation_axis = {2}; // about z: (x, y, z) -> (-y, x, z)
  settings.has_sim_area = true;
  // Rotated positions: (0,0,0), (0,2,0), (-1,0,0). Keep x > -0.5 strictly.
  settings.sim_area = {-0.5, 1, -1, 3, -1, 1};
  const PreparedModel prepared = preprocess_model(four_gaussians(), settings);
  ASSERT_EQ(prepared.simulated.size(), 2u);
  EXPECT_EQ(prepared.simulated[0], 0u);
  EXPECT_EQ(prepared.simulated[1], 1u);
  // Selected bounding box [0,0]x[0,2]x[0,0]: centre (0,1,0), extent 2, factor 0.5.
  expect_near(prepared.position[0], {1.0, 0.5, 1.0});
  expect_near(prepared.position[1], {1.0, 1.5, 1.0});
  EXPECT_EQ(prepared.model.count, 3u); // the unselected one is kept for output, unmoved
}

TEST(ModelPreprocessing, RotationsApplyInOrder) {
  // x then z (90 degrees each): (1,0,0) -x-> (1,0,0) -z-> (0,1,0); reversed: (0,1,0) -x-> (0,0,1).
  ModelPreprocessing settings;
  settings.rotation_degree = {90.0, 90.0};
  settings.rotation_axis = {0, 2};
  GaussianModel model = four_gaussians();
  const PreparedModel first = preprocess_model(model, settings);
  const Vec3d unit_x = {1, 0, 0};
  const Mat3& r = first.transform.rotation;
  const Vec3d turned = {r(0, 0) * unit_x[0], r(1, 0) * unit_x[0], r(2, 0) * unit_x[0]};
  expect_near(turned, {0, 1, 0});
  settings.rotation_axis = {2, 0};
  const Mat3 r2 = preprocess_model(model, settings).transform.rotation;
  expect_near({r2(0, 0), r2(1, 0), r2(2, 0)}, {0, 0, 1});
}

TEST(ModelPreprocessing, NothingLeftIsAnErrorNamingTheKey) {
  ModelPreprocessing settings;
  settings.opacity_threshold = 0.95;
  try {
    preprocess_model(four_gaussians(), settings);
    FAIL() << "expected a SceneError";
  } catch (const SceneError& e) {
    EXPECT_EQ(e.key, "opacity_threshold");
  }
  settings.opacity_threshold = 0;
  settings.has_sim_area = true;
  settings.sim_area = {10, 11, 10, 11, 10, 11};
  try {
    preprocess_model(four_gaussians(), settings);
    FAIL() << "expected a SceneError";
  } catch (const SceneError& e) {
    EXPECT_EQ(e.key, "sim_area");
  }
}

TEST(ModelPreprocessing, VolumesShareTheCellAndSumToTheOccupiedCells) {
  const int n_grid = 10;
  const double lim = 2.0, h = lim / n_grid;
  // Three particles in cell (5,5,5), one in (2,3,4).
  const std::vector<Vec3d> positions = {
      {1.01, 1.02, 1.03}, {1.15, 1.1, 1.05}, {1.19, 1.19, 1.19}, {0.45, 0.65, 0.85}};
  const std::vector<double> volume = cell_count_volumes(positions, n_grid, lim, false);
  const double cell = h * h * h;
  EXPECT_NEAR(volume[0], cell / 3, 1e-15);
  EXPECT_NEAR(volume[2], cell / 3, 1e-15);
  EXPECT_NEAR(volume[3], cell, 1e-15);
  EXPECT_NEAR(volume[0] + volume[1] + volume[2] + volume[3], 2 * cell, 1e-15);
  const std::vector<double> mean = cell_count_volumes(positions, n_grid, lim, true); // sand
  for (double v : mean)
    EXPECT_NEAR(v, 2 * cell / 4, 1e-15);
}

} // namespace
} // namespace ipg

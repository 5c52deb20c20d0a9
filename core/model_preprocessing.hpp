#pragma once
// PhysGaussian's preprocessing of a 3DGS model (PHYSGAUSSIAN_CONFIG.md, "What
// PhysGaussian does with a model"), steps 1-5 and 7: opacity threshold, rotations,
// sim_area selection, normalisation into the domain, and the particle volumes from
// the simulation grid's cell counts. Filling (step 6) is a kernel
// (kernels/particle_filling.hpp); the drivers compose the two.
#include "core/gaussian_model.hpp"
#include "core/math3.hpp"
#include "core/scene.hpp"
#include <array>
#include <vector>

namespace ipg {

using Sym3d = std::array<double, 9>; // a 3x3 matrix, row-major (the filling kernel's layout)
Mat3 to_mat3(const Sym3d& s);
Sym3d to_sym3d(const Mat3& m);

// x_domain = factor * (R x_model - center) + offset, and its inverse. Covariances
// transform as factor^2 R Sigma R^T.
struct ModelTransform {
  Mat3 rotation = identity_mat3(); // the product of the rotations, in order
  Vec3d center{};                  // bounding-box centre (rotated frame)
  double factor = 1.0;             // scale / largest bounding-box extent
  Vec3d offset{1, 1, 1};

  Vec3d to_domain(const Vec3d& model) const;
  Vec3d to_model(const Vec3d& domain) const;
  Sym3d covariance_to_domain(const Sym3d& model) const;
  Sym3d covariance_to_model(const Sym3d& domain) const;
  // A domain-frame linear map (a deformation gradient) expressed in the model frame:
  // R^T F R (the scale factor cancels).
  Mat3 linear_to_model(const Mat3& domain) const;
};

// PhysGaussian's rotation about axis 0/1/2 (x/y/z) by `degrees`, right-handed.
Mat3 axis_rotation(int axis, double degrees);

struct PreparedModel {
  GaussianModel model;                // the input minus the Gaussians below opacity_threshold
  std::size_t dropped_by_opacity = 0; // how many the threshold removed
  std::vector<std::size_t> simulated; // indices into `model` of the Gaussians inside sim_area
  ModelTransform transform;
  std::vector<Vec3d> position;   // per simulated Gaussian, domain frame
  std::vector<Sym3d> covariance; // per simulated Gaussian, domain frame
  std::vector<double> opacity;   // per simulated Gaussian, after the sigmoid
};

// Steps 1-5. Throws SceneError (naming the key) when nothing is left to simulate.
PreparedModel preprocess_model(GaussianModel model, const ModelPreprocessing& settings);

// Step 7: each particle's volume is the simulation-grid cell's volume divided by the
// number of particles in that cell; `mean_over_particles` (PhysGaussian's sand) gives
// every particle the mean of those volumes instead.
std::vector<double> cell_count_volumes(const std::vector<Vec3d>& position, int n_grid, double grid_lim,
                                       bool mean_over_particles);

double sigmoid(double logit);

} // namespace ipg

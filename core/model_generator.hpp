#pragma once
// Synthetic 3D Gaussian Splatting models, so that tests, demos and benchmarks have
// models without downloads. The Gaussians look like a trained model's: flat surface
// Gaussians (one small log scale, its axis along the surface normal through the
// quaternion), sized to the sampling spacing so the surface is covered, opacities
// mostly high with a few low-opacity floaters, plausible colours in f_dc, small
// random view-dependent f_rest terms, and unit normals in nx ny nz.
//
// Model frame: z up, roughly unit size, centred near the origin (synthetic_bounds()
// gives the box every position lies in):
//   Sphere  radius 0.5 about the origin (closed shell).
//   Box     half extents (0.5, 0.4, 0.3) about the origin (closed shell).
//   Loaf    a closed rounded bread loaf, x in [-0.5, 0.5], y in [-0.26, 0.26],
//           z in [-0.1, 0.22] (flat-ish bottom, domed top with scoring cuts).
//   Plant   a potted plant modelled on PhysGaussian's "ficus" (scenes/ficus_physgaussian.json):
//           height (z from -0.5 to about 0.5..0.58, by seed) is the largest extent; a
//           terracotta pot (radius <= 0.152), a closed shell with a soil top, in the
//           bottom ~24 % (z <= -0.26); a thin trunk (within 0.05 of the z axis) with nine
//           branches; a crown of leaf clusters over roughly the upper 50..55 %, 0.45..0.6
//           wide. After PhysGaussian's normalisation (bounding-box centre to (1, 1, 1),
//           height to 1) the pot lies inside the scene's fixed cuboid (z in [0.22, 0.78];
//           its top at 0.73..0.75) and >= 97 % of the crown above z = 1 (the lighter material's
//           box). Bounds x, y in [-0.4, 0.4], z in [-0.5, 0.6].
//
// Deterministic for a seed (own random generator and distributions, no std::
// distribution; values may differ in the last bit only where libm's exp/log/sin do).
// The total equals `count` exactly; the parts share it in fixed proportions (plant:
// pot 14 %, soil 3 %, trunk 4 %, branches 5 %, leaves 74 %), and exactly
// floor(synthetic_floater_fraction * count) of them, chosen at random, are floaters.
// Flat axis: any of scale_0..2 at random (its rotation column is the normal);
// quaternions unnormalised (norm 0.6..1.4) with a random sign, as trained ones are.
#include "core/gaussian_model.hpp"

#include <array>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace ipg {

enum class SyntheticShape { Plant, Loaf, Box, Sphere };

// Which part of the object a Gaussian was sampled on.
enum class SyntheticPart : std::uint8_t { Surface, Pot, Soil, Trunk, Branch, Leaf, Crust, Cut };

// "plant", "loaf", "box", "sphere"; parse throws std::invalid_argument naming the
// accepted names.
SyntheticShape parse_synthetic_shape(const std::string& name);
std::string synthetic_shape_name(SyntheticShape shape);
std::string synthetic_part_name(SyntheticPart part);

struct SyntheticBounds {
  std::array<double, 3> lower;
  std::array<double, 3> upper;
};
// The box, in the model frame, that holds every position of the shape (any seed).
SyntheticBounds synthetic_bounds(SyntheticShape shape);

// The opacity logit below which a Gaussian is a generated floater: every floater's
// sigmoid(opacity) is below 0.01, every other Gaussian's above 0.5 (most near 0.97).
// Floaters keep their part label, are twice as large, and sit up to 0.04 behind their
// surface (against the normal), clamped to synthetic_bounds().
constexpr double synthetic_floater_logit = -4.6;
// The fraction of `count` made floaters (rounded down).
constexpr double synthetic_floater_fraction = 0.02;

// `count` Gaussians of `shape` with SH degree `sh_degree` (0..3; throws
// std::invalid_argument otherwise). When `parts` is given it receives each
// Gaussian's part. The model has normals, no extra properties and an empty layout
// (writers use the standard 3DGS layout).
GaussianModel generate_model(SyntheticShape shape, std::size_t count, int sh_degree, unsigned seed,
                             std::vector<SyntheticPart>* parts = nullptr);

} // namespace ipg

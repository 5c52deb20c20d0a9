#pragma once
// A photometric 3D Gaussian Splatting rasteriser in Kokkos, after Kerbl et al. 2023's
// model: each Gaussian is projected to a 2D covariance by the local affine (EWA)
// approximation of the perspective map, dilated by a low-pass filter of 0.3 px^2,
// culled at the near plane, binned into 16 x 16 pixel tiles, depth sorted per tile and
// alpha composited front to back with early termination; colour comes from its SH
// (degree 0-3) evaluated in the viewing direction.
//
// Everything but the per-tile depth sort is a Kokkos kernel in the execution space;
// that sort runs std::sort on host-accessible memory (a device build swaps in a
// segmented radix sort there, the one host-only piece).
#include "core/camera.hpp"
#include "core/gaussian_model.hpp"
#include "core/splat_preview.hpp"
#include "core/types.hpp"
#include <array>
#include <vector>

namespace ipg {

// The Gaussians of one frame, world coordinates.
struct SplatCloud {
  int count = 0;
  int sh_degree = 0;
  DeviceView<double* [3]> mean;
  DeviceView<double* [6]> covariance; // xx, xy, xz, yy, yz, zz
  DeviceView<float*> opacity;         // in [0, 1]
  DeviceView<float**> sh;             // count x 3 (d + 1)^2: R coefficients, then G, then B; DC first
  SplatCloud() = default;
  SplatCloud(int n, int degree);
  int coefficients() const { return (sh_degree + 1) * (sh_degree + 1); }
};

// A 3DGS model as it renders: positions, Sigma from (log_scale, rotation), the
// sigmoid of the opacity logit, f_dc and f_rest as SH coefficients.
SplatCloud splat_cloud_from_model(const GaussianModel& model);
// Particles without SH (primitive scenes): their flat colour as the DC term.
SplatCloud splat_cloud_from_particles(const SplatInput& input);

struct RenderSettings {
  std::array<float, 3> background{0, 0, 0}; // --white_bg: {1, 1, 1}
  double low_pass = 0.3;                    // px^2 added to the 2D covariance's diagonal
  double near_plane = 0.2;                  // Gaussians closer than this (camera z) are culled
};

struct RenderStats {
  int visible = 0;            // Gaussians in front of the near plane that touch a tile
  long long tile_entries = 0; // (Gaussian, tile) pairs composited
  // Wall time of the last frame's phases [s].
  double project_seconds = 0, bin_seconds = 0, sort_seconds = 0, composite_seconds = 0;
};

// Holds the work buffers between frames, so rendering a sequence allocates once.
class SplatRenderer {
public:
  // Linear RGB in [0, 1] (3DGS's output before quantisation), rows top to bottom,
  // width * height * 3 floats.
  std::vector<float> render(const SplatCloud& cloud, const Camera& camera, const RenderSettings& settings);
  const RenderStats& stats() const { return stats_; }

private:
  RenderStats stats_;
  DeviceView<float* [2]> centre_;   // pixel coordinates of the mean
  DeviceView<float* [3]> conic_;    // inverse 2D covariance (a, b, c)
  DeviceView<float* [3]> colour_;   // RGB in the view direction
  DeviceView<double*> depth_;       // camera z
  DeviceView<int* [4]> tile_rect_;  // tiles [x0, x1) x [y0, y1); empty when culled
  DeviceView<int* [4]> pixel_rect_; // pixels [x0, x1) x [y0, y1) where alpha can reach 1/255
  DeviceView<int*> tile_count_, tile_start_, tile_cursor_;
  DeviceView<int*> tile_list_; // Gaussian indices, grouped by tile, depth order
};

// 8-bit sRGB-less quantisation as 3DGS saves its PNGs: round(255 * clamp(c, 0, 1)).
std::vector<unsigned char> to_rgb8(const std::vector<float>& image);

} // namespace ipg

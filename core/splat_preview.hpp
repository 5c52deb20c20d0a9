#pragma once
// An orthographic Gaussian-splat preview of a frame: each particle is drawn as its
// covariance projected onto the x-z plane (viewed along +y, z up), alpha-composited
// front to back. A look at the motion, not a photometric 3DGS render.
#include <vector>

namespace ipg {

struct SplatInput {
  int count = 0;
  const double* x = nullptr;     // count x 3
  const double* cov = nullptr;   // count x 3 x 3
  const float* colour = nullptr; // count x colour_stride (RGB first)
  int colour_stride = 3;
  const float* opacity = nullptr; // count
  double domain = 2.0;            // the view spans [0, domain] in x and z
};

// Returns width * width RGB bytes on a white background.
std::vector<unsigned char> render_splat_preview(const SplatInput& input, int width);

} // namespace ipg

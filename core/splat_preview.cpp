#include "core/splat_preview.hpp"
#include <algorithm>
#include <cmath>
#include <numeric>

namespace ipg {

std::vector<unsigned char> render_splat_preview(const SplatInput& in, int width) {
  const double scale = width / in.domain; // pixels per metre
  std::vector<float> rgb(3 * width * width, 0.0f), transmittance(width * width, 1.0f);
  // Front to back along the view direction +y: smallest y first.
  std::vector<int> order(in.count);
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](int a, int b) { return in.x[3 * a + 1] < in.x[3 * b + 1]; });
  for (int p : order) {
    // Projected 2x2 covariance (x, z) in pixels^2, with a pixel of blur for tiny splats.
    const double* c = in.cov + 9 * p;
    const double a = c[0] * scale * scale + 0.3, b = c[2] * scale * scale, d = c[8] * scale * scale + 0.3;
    const double det = a * d - b * b;
    if (!(det > 0)) continue;
    const double ia = d / det, ib = -b / det, id = a / det;
    const double px = in.x[3 * p] * scale, pz = (in.domain - in.x[3 * p + 2]) * scale; // image row grows down
    const double radius = 3.0 * std::sqrt(std::max(a, d));
    const int x0 = std::max(0, static_cast<int>(px - radius)),
              x1 = std::min(width - 1, static_cast<int>(px + radius));
    const int y0 = std::max(0, static_cast<int>(pz - radius)),
              y1 = std::min(width - 1, static_cast<int>(pz + radius));
    const float alpha0 = in.opacity ? in.opacity[p] : 1.0f;
    const float* col = in.colour + in.colour_stride * p;
    for (int y = y0; y <= y1; ++y)
      for (int x = x0; x <= x1; ++x) {
        const double dx = x + 0.5 - px, dz = y + 0.5 - pz;
        const double q = ia * dx * dx + 2 * ib * dx * dz + id * dz * dz;
        const float alpha = std::min(0.99f, alpha0 * static_cast<float>(std::exp(-0.5 * q)));
        if (alpha < 1.0f / 255) continue;
        const int pixel = y * width + x;
        const float weight = alpha * transmittance[pixel];
        for (int k = 0; k < 3; ++k)
          rgb[3 * pixel + k] += weight * col[k];
        transmittance[pixel] *= 1.0f - alpha;
      }
  }
  std::vector<unsigned char> out(3 * width * width);
  for (int pixel = 0; pixel < width * width; ++pixel)
    for (int k = 0; k < 3; ++k) {
      const float value = rgb[3 * pixel + k] + transmittance[pixel]; // white background
      out[3 * pixel + k] = static_cast<unsigned char>(std::lround(255.0f * std::clamp(value, 0.0f, 1.0f)));
    }
  return out;
}

} // namespace ipg

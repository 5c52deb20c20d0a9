// A quick look at 3DGS PLY files without a 3DGS viewer: each file drawn as the
// orthographic splat preview (along +y, z up; colour from the SH degree-0 term,
// opacity from the logit), side by side in one PNG, all in the first file's framing.
//   ipg-ply-preview OUT.png FRAME.ply [FRAME.ply ...] [--size PIXELS]
#include "core/gaussian_math.hpp"
#include "core/gaussian_ply.hpp"
#include "core/model_preprocessing.hpp"
#include "core/png_writer.hpp"
#include "core/splat_preview.hpp"
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <string>
#include <vector>

namespace {

using namespace ipg;

// The first model's bounding box, padded, becomes the preview's [0, domain]^2 square.
struct Framing {
  double lo[3] = {0, 0, 0};
  double domain = 1;
};

Framing framing_of(const GaussianModel& model) {
  double lo[3] = {1e300, 1e300, 1e300}, hi[3] = {-1e300, -1e300, -1e300};
  for (const auto& p : model.position)
    for (int a = 0; a < 3; ++a) {
      lo[a] = std::min(lo[a], p[a]);
      hi[a] = std::max(hi[a], p[a]);
    }
  Framing f;
  const double extent = std::max({hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]});
  f.domain = 1.3 * extent;
  for (int a = 0; a < 3; ++a)
    f.lo[a] = 0.5 * (lo[a] + hi[a]) - 0.5 * f.domain;
  return f;
}

std::vector<unsigned char> render(const GaussianModel& model, const Framing& framing, int size) {
  const std::size_t n = model.count;
  if (n > (std::size_t{1} << 28)) throw std::runtime_error("too many Gaussians for a preview");
  std::vector<double> x(3 * n), cov(9 * n);
  std::vector<float> colour(3 * n), opacity(n);
  for (std::size_t g = 0; g < n; ++g) {
    for (int a = 0; a < 3; ++a)
      x[3 * g + a] = model.position[g][a] - framing.lo[a];
    const auto& s = model.log_scale[g];
    const auto& q = model.rotation[g];
    const Mat3 c = covariance_from_log_scale_rotation(vec3(s[0], s[1], s[2]), Quat{q[0], q[1], q[2], q[3]});
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b)
        cov[9 * g + 3 * a + b] = c(a, b);
    for (int a = 0; a < 3; ++a)
      colour[3 * g + a] = sh_dc_colour(model.f_dc[g][a]);
    opacity[g] = static_cast<float>(sigmoid(model.opacity_logit[g]));
  }
  SplatInput input;
  input.count = static_cast<int>(n);
  input.x = x.data();
  input.cov = cov.data();
  input.colour = colour.data();
  input.opacity = opacity.data();
  input.domain = framing.domain;
  return render_splat_preview(input, size);
}

} // namespace

int main(int argc, char** argv) {
  int size = 384;
  std::vector<std::string> files;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--size" && i + 1 < argc)
      size = std::max(16, std::min(4096, std::atoi(argv[++i])));
    else
      files.push_back(a);
  }
  if (files.size() < 2 || files.size() > 17) {
    std::fprintf(stderr, "usage: %s OUT.png FRAME.ply [FRAME.ply ...] (at most 16) [--size PIXELS]\n", argv[0]);
    return 2;
  }
  try {
    std::vector<GaussianModel> models;
    for (std::size_t i = 1; i < files.size(); ++i)
      models.push_back(read_gaussian_ply(files[i]));
    const Framing framing = framing_of(models.front());
    const std::size_t panel_width = static_cast<std::size_t>(size), panels = models.size();
    const std::size_t width = panel_width * panels;
    std::vector<unsigned char> image(width * panel_width * 3);
    for (std::size_t m = 0; m < panels; ++m) {
      const std::vector<unsigned char> panel = render(models[m], framing, size);
      for (std::size_t row = 0; row < panel_width; ++row)
        std::copy_n(panel.begin() + row * panel_width * 3, panel_width * 3,
                    image.begin() + (row * width + m * panel_width) * 3);
    }
    write_png_rgb(files[0], static_cast<int>(width), size, image);
    std::printf("ok: %zu panel(s) -> %s\n", models.size(), files[0].c_str());
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  }
}

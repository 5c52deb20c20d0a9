// compare_frames A.h5 B.h5 TOLERANCE: the largest difference between two frame files'
// positions, velocities and deformation gradients, relative to B's largest magnitude
// per array; exit 0 when every one is within TOLERANCE (the same particles, in input
// order, are required).
#include "core/frame_writer.hpp"
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <exception>

namespace {
double relative_difference(const std::vector<double>& a, const std::vector<double>& b) {
  double diff = 0, scale = 0;
  for (std::size_t i = 0; i < b.size(); ++i) {
    diff = std::max(diff, std::abs(a[i] - b[i]));
    scale = std::max(scale, std::abs(b[i]));
  }
  return scale > 0 ? diff / scale : diff;
}
} // namespace

int main(int argc, char** argv) {
  if (argc != 4) {
    std::fprintf(stderr, "usage: compare_frames A.h5 B.h5 TOLERANCE\n");
    return 2;
  }
  try {
    const ipg::FrameRead a = ipg::read_frame(argv[1]), b = ipg::read_frame(argv[2]);
    const double tolerance = std::atof(argv[3]);
    if (a.x.size() != b.x.size() || a.material != b.material || a.mass != b.mass) {
      std::printf("different particles: %zu against %zu\n", a.x.size() / 3, b.x.size() / 3);
      return 1;
    }
    const double dx = relative_difference(a.x, b.x), dv = relative_difference(a.v, b.v),
                 dF = relative_difference(a.F, b.F);
    std::printf("max relative difference x %.3e v %.3e F %.3e (time %.9g against %.9g)\n", dx, dv, dF, a.time,
                b.time);
    return dx <= tolerance && dv <= tolerance && dF <= tolerance && a.time == b.time ? 0 : 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "compare_frames: %s\n", e.what());
    return 2;
  }
}

// compare_frames DIR_A DIR_B TOLERANCE: every frames/frame_*.h5 of DIR_A must exist in
// DIR_B with the same particle count and time, and positions and velocities within
// TOLERANCE relative (to the largest magnitude of the field). Prints the largest
// difference; exit 0 when all are within it, 1 otherwise.
#include "core/frame_writer.hpp"
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>

namespace {
double relative_difference(const std::vector<double>& a, const std::vector<double>& b) {
  double scale = 0, diff = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    scale = std::max(scale, std::abs(a[i]));
    diff = std::max(diff, std::abs(a[i] - b[i]));
  }
  return scale > 0 ? diff / scale : diff;
}
} // namespace

int main(int argc, char** argv) {
  if (argc != 4) {
    std::fprintf(stderr, "usage: %s DIR_A DIR_B TOLERANCE\n", argv[0]);
    return 2;
  }
  namespace fs = std::filesystem;
  const double tolerance = std::stod(argv[3]);
  double worst = 0;
  int frames = 0;
  try {
    for (const auto& entry : fs::directory_iterator(fs::path(argv[1]) / "frames")) {
      if (entry.path().extension() != ".h5") continue;
      const ipg::FrameRead a = ipg::read_frame(entry.path().string());
      const ipg::FrameRead b = ipg::read_frame((fs::path(argv[2]) / "frames" / entry.path().filename()).string());
      if (a.mass.size() != b.mass.size() || a.time != b.time) {
        std::printf("%s: particle count or time differs\n", entry.path().filename().c_str());
        return 1;
      }
      worst = std::max({worst, relative_difference(a.x, b.x), relative_difference(a.v, b.v)});
      ++frames;
    }
  } catch (const std::exception& e) {
    std::printf("%s\n", e.what());
    return 1;
  }
  std::printf("%d frames, largest relative difference of x and v: %.3g (tolerance %.3g)\n", frames, worst,
              tolerance);
  return frames > 0 && worst <= tolerance ? 0 : 1;
}

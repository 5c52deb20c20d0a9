// How fast the splat renderer draws a frame: a generated plant of N Gaussians (SH
// degree 3) seen by an orbit camera that fills most of a W x H view, rendered R times
// after one warm-up; prints one JSON line
//   {"gaussians":N,"width":W,"height":H,"threads":T,"sh_degree":3,"visible":...,
//    "tile_entries":...,"median_seconds":...,"frames_per_second":...,"seconds":[...]}
// and, with --png PATH, writes the picture (to look at).
#include "core/camera.hpp"
#include "core/model_generator.hpp"
#include "core/png_writer.hpp"
#include "kernels/splat_renderer.hpp"
#include <Kokkos_Core.hpp>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

namespace {

void usage() {
  std::fprintf(stderr, "usage: render_throughput [--count N] [--size W] [--repeats R] [--png PATH] "
                       "[--kokkos-threads=T]\n");
  std::exit(2);
}

} // namespace

int main(int argc, char** argv) {
  Kokkos::ScopeGuard kokkos(argc, argv);
  long count = 300000;
  int size = 800, repeats = 5;
  std::string png;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&] {
      if (i + 1 >= argc) usage();
      return std::string(argv[++i]);
    };
    if (a == "--count")
      count = std::atol(value().c_str());
    else if (a == "--size")
      size = std::atoi(value().c_str());
    else if (a == "--repeats")
      repeats = std::atoi(value().c_str());
    else if (a == "--png")
      png = value();
    else if (a.rfind("--kokkos", 0) != 0)
      usage();
  }
  if (count < 1 || size < 16 || size > 8192 || repeats < 1) usage();
  using namespace ipg;
  const GaussianModel model = generate_model(SyntheticShape::Plant, static_cast<std::size_t>(count), 3, 11u);
  const SyntheticBounds bounds = synthetic_bounds(SyntheticShape::Plant);
  Vec3d centre{};
  double extent = 0;
  for (int d = 0; d < 3; ++d) {
    centre[d] = 0.5 * (bounds.lower[d] + bounds.upper[d]);
    extent = std::max(extent, bounds.upper[d] - bounds.lower[d]);
  }
  // The plant's height spans about 80 % of the view.
  const double fov = 40.0;
  const double radius = 0.5 * extent / 0.8 / std::tan(0.5 * fov * 3.14159265358979 / 180.0);
  const Camera camera =
      orbit_camera(orbit_frame(centre, {0, 0, 1}), 30, 15, radius, pinhole_camera(size, size, fov));
  const SplatCloud cloud = splat_cloud_from_model(model);
  SplatRenderer renderer;
  std::vector<float> image = renderer.render(cloud, camera, {}); // warm-up: buffers allocated
  std::vector<double> seconds, phases[4];
  for (int r = 0; r < repeats; ++r) {
    const auto start = std::chrono::steady_clock::now();
    image = renderer.render(cloud, camera, {});
    seconds.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
    const RenderStats& s = renderer.stats();
    phases[0].push_back(s.project_seconds);
    phases[1].push_back(s.bin_seconds);
    phases[2].push_back(s.sort_seconds);
    phases[3].push_back(s.composite_seconds);
  }
  const auto median_of = [](std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v[v.size() / 2];
  };
  if (!png.empty()) write_png_rgb(png, size, size, to_rgb8(image));
  const double median = median_of(seconds);
  std::printf("{\"gaussians\":%ld,\"width\":%d,\"height\":%d,\"threads\":%d,\"sh_degree\":3,\"visible\":%d,"
              "\"tile_entries\":%lld,\"median_seconds\":%.6f,\"frames_per_second\":%.4f,\"project_seconds\":%.6f,"
              "\"bin_seconds\":%.6f,\"sort_seconds\":%.6f,\"composite_seconds\":%.6f,\"seconds\":[",
              count, size, size, Kokkos::DefaultExecutionSpace().concurrency(), renderer.stats().visible,
              renderer.stats().tile_entries, median, 1.0 / median, median_of(phases[0]), median_of(phases[1]),
              median_of(phases[2]), median_of(phases[3]));
  for (std::size_t r = 0; r < seconds.size(); ++r)
    std::printf("%s%.6f", r ? "," : "", seconds[r]);
  std::printf("]}\n");
  return 0;
}

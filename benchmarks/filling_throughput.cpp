// How fast particle_filling fills a closed object: a synthetic closed sphere of N
// surface Gaussians (default 1e6), PhysGaussian's preprocessing (normalised into the
// 2 m domain), then the filling at n_grid 128 with visualize (so the nearest-Gaussian
// lookup runs too). Prints one JSON line with the seconds per phase.
//   filling_throughput [--count N] [--n-grid G] [--kokkos-threads=T]
#include "benchmarks/bench_common.hpp"
#include "core/model_generator.hpp"
#include "core/model_preprocessing.hpp"
#include "core/types.hpp"
#include "kernels/particle_filling.hpp"
#include <chrono>
#include <cstdio>

namespace {

using namespace ipg;

int run(const bench::Flags& flags) {
  const auto count = static_cast<std::size_t>(flags.number("count", 1e6));
  ParticleFillingSettings settings;
  settings.n_grid = static_cast<int>(flags.number("n-grid", 128));
  settings.visualize = true;
  const auto start = std::chrono::steady_clock::now();
  const PreparedModel prepared =
      preprocess_model(generate_model(SyntheticShape::Sphere, count, 0, 1u), ModelPreprocessing{});
  const double prepare = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const FillingResult result =
      fill_particles(settings, 2.0, prepared.position, prepared.covariance, prepared.opacity, 0u);
  const FillingTimings& t = result.seconds;
  std::printf("{\"gaussians\":%zu,\"n_grid\":%d,\"threads\":%d,\"filled\":%zu,\"generate_and_preprocess_s\":%.3f,"
              "\"fill_s\":%.3f,\"splat_s\":%.3f,\"ray_cast_s\":%.3f,\"place_s\":%.3f,\"nearest_s\":%.3f}\n",
              prepared.position.size(), settings.n_grid, Kokkos::DefaultHostExecutionSpace().concurrency(),
              result.positions.size(), prepare, t.total, t.splat, t.ray_cast, t.place, t.nearest);
  return 0;
}

} // namespace

int main(int argc, char** argv) {
  return bench::tool_main(argc, argv, {"count", "n-grid"}, "[--count N] [--n-grid G]", run);
}

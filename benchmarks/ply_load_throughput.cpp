// How fast a 3DGS point_cloud.ply loads and saves: writes N synthetic SH-degree-3
// Gaussians (62 float properties with normals, the reference trainer's layout) to a temporary
// binary PLY, times the write and three reads, and prints one JSON line:
//   {"count":N,"read_gaussians_per_s":...,"write_gaussians_per_s":...,"threads":T,
//    "read_warm_memory_gaussians_per_s":...,"model_megabytes":...}
// read_gaussians_per_s is the median of three reads as a fresh process sees them: each
// allocates the model (62 doubles per Gaussian) from new pages. Where first touching a
// page is expensive (virtual machines), that allocation dominates; so three more reads
// run with glibc told to keep freed memory, and their median is the warm-memory rate
// (parsing and decoding alone). The file is in the page cache throughout, so neither
// measures the disk. The write includes the fsync.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <filesystem>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include <unistd.h>

#ifdef __GLIBC__
#include <malloc.h>
#endif

#ifdef _OPENMP
#include <omp.h>
#endif

#include "core/gaussian_ply.hpp"

namespace {

namespace fs = std::filesystem;

void print_usage() {
  std::printf("usage: ply_load_throughput [--count N] [--dir DIR] [--format le|be|ascii]\n"
              "  --count N   Gaussians to write and read (default 1000000)\n"
              "  --dir DIR   where the temporary PLY goes (default: the system temp directory)\n"
              "  --format F  body format (default le)\n");
}

// Float-representable values that vary per Gaussian, with the zero normals the
// reference trainer writes: 62 properties, as in its SH-degree-3 files.
ipg::GaussianModel synthetic_model(std::size_t count) {
  // Through a volatile: GCC 12.2's SLP vectorizer drops paired double -> float -> double roundings.
  const auto f = [](double v) {
    const volatile float rounded = static_cast<float>(v);
    return static_cast<double>(rounded);
  };
  ipg::GaussianModel model;
  model.sh_degree = 3;
  model.resize(count, true);
  for (std::size_t g = 0; g < count; ++g) {
    const double t = static_cast<double>(g);
    model.position[g] = {f(std::sin(t)), f(std::cos(t * 0.5)), f(t * 1e-6)};
    model.normal[g] = {0.0, 0.0, 0.0};
    model.f_dc[g] = {f(0.1 * std::sin(t * 0.3)), f(0.2), f(-0.3)};
    model.opacity_logit[g] = f(std::cos(t * 0.7));
    model.log_scale[g] = {f(-4.0 + 1e-7 * t), -3.5, -3.0};
    model.rotation[g] = {1.0, f(0.01 * std::sin(t)), 0.0, f(0.02)};
  }
  for (std::size_t i = 0; i < model.f_rest.size(); ++i)
    model.f_rest[i] = f(1e-3 * static_cast<double>(i % 977));
  return model;
}

double seconds_since(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

} // namespace

int main(int argc, char** argv) {
  std::size_t count = 1000000;
  std::string dir = fs::temp_directory_path().string();
  ipg::PlyFormat format = ipg::PlyFormat::BinaryLittleEndian;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    const bool has_value = i + 1 < argc;
    if (arg == "--help" || arg == "-h") {
      print_usage();
      return 0;
    } else if (arg == "--count" && has_value) {
      const double requested = std::atof(argv[++i]); // accepts 1e6
      if (!(requested >= 1 && requested <= 1e10)) {
        std::fprintf(stderr, "--count must be between 1 and 1e10\n");
        return 2;
      }
      count = static_cast<std::size_t>(requested);
    } else if (arg == "--dir" && has_value) {
      dir = argv[++i];
    } else if (arg == "--format" && has_value) {
      const std::string name = argv[++i];
      if (name == "le")
        format = ipg::PlyFormat::BinaryLittleEndian;
      else if (name == "be")
        format = ipg::PlyFormat::BinaryBigEndian;
      else if (name == "ascii")
        format = ipg::PlyFormat::Ascii;
      else {
        std::fprintf(stderr, "unknown --format '%s'\n", name.c_str());
        return 2;
      }
    } else {
      print_usage();
      return 2;
    }
  }

  const std::string path =
      (fs::path(dir) / ("ply_load_throughput_" + std::to_string(static_cast<long>(getpid())) + ".ply")).string();
  try {
    const ipg::GaussianModel model = synthetic_model(count);

    const auto write_start = std::chrono::steady_clock::now();
    ipg::write_gaussian_ply(path, model, format);
    const double write_seconds = seconds_since(write_start);

    // Median seconds of three reads, each checked against the written model.
    const auto median_read_seconds = [&]() {
      std::vector<double> seconds;
      for (int repeat = 0; repeat < 3; ++repeat) {
        const auto read_start = std::chrono::steady_clock::now();
        const ipg::GaussianModel loaded = ipg::read_gaussian_ply(path);
        seconds.push_back(seconds_since(read_start));
        if (loaded.count != count || loaded.sh_degree != 3 || loaded.f_rest != model.f_rest ||
            loaded.rotation != model.rotation)
          throw std::runtime_error("read back a different model");
      }
      std::sort(seconds.begin(), seconds.end());
      return seconds[1];
    };
    const double cold_read_seconds = median_read_seconds();

    double warm_read_seconds = cold_read_seconds;
#ifdef __GLIBC__
    // Freed blocks stay in the heap from now on, so later reads reuse touched pages.
    mallopt(M_MMAP_MAX, 0);
    mallopt(M_TRIM_THRESHOLD, std::numeric_limits<int>::max());
    (void)ipg::read_gaussian_ply(path); // warms the heap
    warm_read_seconds = median_read_seconds();
#endif
    fs::remove(path);

    int threads = 1;
#ifdef _OPENMP
    threads = omp_get_max_threads();
#endif
    const double doubles_per_gaussian = 3 + 3 + 3 + 45 + 1 + 3 + 4;
    std::printf("{\"count\":%zu,\"read_gaussians_per_s\":%.0f,\"write_gaussians_per_s\":%.0f,\"threads\":%d,"
                "\"read_warm_memory_gaussians_per_s\":%.0f,\"model_megabytes\":%.0f}\n",
                count, static_cast<double>(count) / cold_read_seconds, static_cast<double>(count) / write_seconds,
                threads, static_cast<double>(count) / warm_read_seconds,
                static_cast<double>(count) * doubles_per_gaussian * sizeof(double) / 1e6);
  } catch (const std::exception& error) {
    std::error_code ignored;
    fs::remove(path, ignored);
    std::fprintf(stderr, "ply_load_throughput: %s\n", error.what());
    return 1;
  }
  return 0;
}

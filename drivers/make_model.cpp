// ipg-make-model: writes a synthetic 3D Gaussian Splatting model (core/model_generator.hpp)
// as a 3DGS output directory, so tests, demos and benchmarks need no downloads:
//   DIR/point_cloud/iteration_30000/point_cloud.ply   the model
//   DIR/cameras.json                                   a ring of cameras looking at it (3DGS format)
//   DIR/model_info.json                                what was generated, and the count,
//                                                      first/last position and bounding box
//                                                      as written (float), for checks
// Plain C++: no MPI or Kokkos initialisation.
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/gaussian_ply.hpp"
#include "core/model_generator.hpp"

namespace fs = std::filesystem;
using namespace ipg;

namespace {

const char* const usage_text =
    "usage: ipg-make-model --shape plant|loaf|box|sphere --out DIR [--count N] [--sh-degree D]\n"
    "                      [--seed S] [--format binary|big_endian|ascii]\n"
    "  --shape      the object (plant: a potted ficus for scenes/ficus_physgaussian.json)\n"
    "  --out        output directory (created); writes point_cloud/iteration_30000/point_cloud.ply,\n"
    "               cameras.json and model_info.json\n"
    "  --count      number of Gaussians, >= 1 (default 100000)\n"
    "  --sh-degree  spherical-harmonics degree 0..3 (default 3)\n"
    "  --seed       random seed, an unsigned integer (default 1)\n"
    "  --format     PLY encoding (default binary = binary_little_endian)\n";

struct UsageError {
  std::string message;
};

struct Options {
  SyntheticShape shape = SyntheticShape::Plant;
  std::size_t count = 100000;
  int sh_degree = 3;
  unsigned seed = 1;
  PlyFormat format = PlyFormat::BinaryLittleEndian;
  std::string format_name = "binary";
  fs::path out;
};

// A whole-string unsigned integer no larger than `max`.
std::optional<unsigned long long> parse_unsigned(const std::string& text, unsigned long long max) {
  if (text.empty() || text.size() > 20) return std::nullopt;
  unsigned long long value = 0;
  for (char c : text) {
    if (c < '0' || c > '9') return std::nullopt;
    const unsigned long long digit = static_cast<unsigned long long>(c - '0');
    if (value > max / 10) return std::nullopt;
    value *= 10;
    if (digit > max - value) return std::nullopt;
    value += digit;
  }
  return value;
}

Options parse_options(int argc, char** argv) {
  Options options;
  bool have_shape = false, have_out = false;
  for (int i = 1; i < argc; ++i) {
    const std::string flag = argv[i];
    if (flag == "-h" || flag == "--help") {
      std::cout << usage_text;
      std::exit(0);
    }
    if (flag.rfind("--", 0) != 0) throw UsageError{"unexpected argument '" + flag + "'"};
    if (i + 1 >= argc) throw UsageError{"option '" + flag + "' needs a value"};
    const std::string value = argv[++i];
    if (flag == "--shape") {
      try {
        options.shape = parse_synthetic_shape(value);
      } catch (const std::invalid_argument& e) {
        throw UsageError{std::string("--shape: ") + e.what()};
      }
      have_shape = true;
    } else if (flag == "--count") {
      // Bounded so the arrays (up to ~60 doubles a Gaussian) stay allocatable.
      const auto n = parse_unsigned(value, 100000000ull);
      if (!n || *n == 0) throw UsageError{"--count: expected an integer from 1 to 100000000, got '" + value + "'"};
      options.count = static_cast<std::size_t>(*n);
    } else if (flag == "--sh-degree") {
      const auto d = parse_unsigned(value, 3);
      if (!d) throw UsageError{"--sh-degree: expected 0, 1, 2 or 3, got '" + value + "'"};
      options.sh_degree = static_cast<int>(*d);
    } else if (flag == "--seed") {
      const auto s = parse_unsigned(value, std::numeric_limits<unsigned>::max());
      if (!s) throw UsageError{"--seed: expected an unsigned integer, got '" + value + "'"};
      options.seed = static_cast<unsigned>(*s);
    } else if (flag == "--format") {
      if (value == "binary" || value == "binary_little_endian")
        options.format = PlyFormat::BinaryLittleEndian;
      else if (value == "big_endian" || value == "binary_big_endian")
        options.format = PlyFormat::BinaryBigEndian;
      else if (value == "ascii")
        options.format = PlyFormat::Ascii;
      else
        throw UsageError{"--format: expected binary, big_endian or ascii, got '" + value + "'"};
      options.format_name = value;
    } else if (flag == "--out") {
      if (value.empty()) throw UsageError{"--out: empty path"};
      options.out = value;
      have_out = true;
    } else {
      throw UsageError{"unknown option '" + flag + "'"};
    }
  }
  if (!have_shape) throw UsageError{"--shape is required"};
  if (!have_out) throw UsageError{"--out is required"};
  return options;
}

using V3 = std::array<double, 3>;
constexpr double pi = 3.14159265358979323846;

V3 sub(const V3& a, const V3& b) {
  return {a[0] - b[0], a[1] - b[1], a[2] - b[2]};
}
V3 cross(const V3& a, const V3& b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}
V3 unit(const V3& a) {
  const double n = std::sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
  return {a[0] / n, a[1] / n, a[2] / n};
}

// 3DGS's cameras.json: per camera the camera-to-world rotation (rows of the 3x3
// matrix whose columns are the camera's x right, y down, z forward axes in world
// coordinates, the COLMAP convention) and the camera centre. A ring of 8 cameras
// 20 degrees above the object's centre, looking at it, z up.
nlohmann::ordered_json camera_ring(const SyntheticBounds& bounds) {
  const V3 centre{0.5 * (bounds.lower[0] + bounds.upper[0]), 0.5 * (bounds.lower[1] + bounds.upper[1]),
                  0.5 * (bounds.lower[2] + bounds.upper[2])};
  double size = 0;
  for (int a = 0; a < 3; ++a)
    size = std::max(size, bounds.upper[static_cast<std::size_t>(a)] - bounds.lower[static_cast<std::size_t>(a)]);
  const int width = 800, height = 800;
  const double fov = 50.0 * pi / 180.0;
  const double focal = 0.5 * width / std::tan(0.5 * fov);
  const double radius = 1.1 * size / std::tan(0.5 * fov); // the object spans about half of the view
  const double elevation = 20.0 * pi / 180.0;
  nlohmann::ordered_json cameras = nlohmann::ordered_json::array();
  for (int k = 0; k < 8; ++k) {
    const double azimuth = 2.0 * pi * k / 8.0;
    const V3 position{centre[0] + radius * std::cos(elevation) * std::cos(azimuth),
                      centre[1] + radius * std::cos(elevation) * std::sin(azimuth),
                      centre[2] + radius * std::sin(elevation)};
    const V3 forward = unit(sub(centre, position));
    const V3 right = unit(cross(forward, V3{0, 0, 1}));
    const V3 down = cross(forward, right);
    nlohmann::ordered_json rotation = nlohmann::ordered_json::array();
    for (std::size_t r = 0; r < 3; ++r)
      rotation.push_back({right[r], down[r], forward[r]});
    cameras.push_back({{"id", k},
                       {"img_name", "r_" + std::to_string(k)},
                       {"width", width},
                       {"height", height},
                       {"position", {position[0], position[1], position[2]}},
                       {"rotation", rotation},
                       {"fy", focal},
                       {"fx", focal}});
  }
  return cameras;
}

void write_text(const fs::path& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << text;
  out.close();
  if (!out) throw std::runtime_error("cannot write " + path.string());
}

// As written to the PLY (float).
double as_float(double v) {
  return static_cast<double>(static_cast<float>(v));
}
nlohmann::ordered_json float_position(const V3& p) {
  return {as_float(p[0]), as_float(p[1]), as_float(p[2])};
}

} // namespace

int main(int argc, char** argv) {
  Options options;
  try {
    options = parse_options(argc, argv);
  } catch (const UsageError& e) {
    std::cerr << "ipg-make-model: " << e.message << "\n" << usage_text;
    return 2;
  }
  try {
    const auto start = std::chrono::steady_clock::now();
    const GaussianModel model = generate_model(options.shape, options.count, options.sh_degree, options.seed);
    const double generate_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();

    const fs::path ply_dir = options.out / "point_cloud" / "iteration_30000";
    fs::create_directories(ply_dir);
    const fs::path ply = ply_dir / "point_cloud.ply";
    const auto write_start = std::chrono::steady_clock::now();
    write_gaussian_ply(ply.string(), model, options.format);
    const double write_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - write_start).count();

    const SyntheticBounds bounds = synthetic_bounds(options.shape);
    write_text(options.out / "cameras.json", camera_ring(bounds).dump(1) + "\n");

    V3 lower = model.position[0], upper = model.position[0];
    for (const V3& p : model.position)
      for (std::size_t a = 0; a < 3; ++a) {
        lower[a] = std::min(lower[a], p[a]);
        upper[a] = std::max(upper[a], p[a]);
      }
    nlohmann::ordered_json info{{"generator", "ipg-make-model"},
                                {"shape", synthetic_shape_name(options.shape)},
                                {"count", model.count},
                                {"sh_degree", model.sh_degree},
                                {"seed", options.seed},
                                {"format", options.format_name},
                                {"ply", fs::relative(ply, options.out).generic_string()},
                                {"first", float_position(model.position.front())},
                                {"last", float_position(model.position.back())},
                                {"min", float_position(lower)},
                                {"max", float_position(upper)},
                                {"documented_bounds", {{"lower", bounds.lower}, {"upper", bounds.upper}}}};
    write_text(options.out / "model_info.json", info.dump(1) + "\n");

    std::printf("ok: %s, %zu Gaussians, SH degree %d, seed %u -> %s (generated in %.2f s, written in %.2f s)\n",
                synthetic_shape_name(options.shape).c_str(), model.count, model.sh_degree, options.seed,
                ply.string().c_str(), generate_s, write_s);
    return 0;
  } catch (const std::exception& e) {
    std::cerr << "ipg-make-model: " << e.what() << "\n";
    return 1;
  }
}

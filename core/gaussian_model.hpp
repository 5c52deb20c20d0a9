#pragma once
// A trained 3D Gaussian Splatting model as stored in its point_cloud.ply (plain C++,
// no Kokkos): the standard 3DGS properties, decoded into arrays, plus every other
// property carried through untouched so that a written file keeps them.
//
// Stored values are the file's own (raw) values: `opacity_logit` before the sigmoid,
// `log_scale` before exp, `rotation` as written (w, x, y, z; not normalised). Values
// are held as double; each property remembers its file type so that writing back
// reproduces the input bit for bit (float -> double -> float is exact).
#include <array>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace ipg {

enum class PlyScalarType : std::uint8_t { Int8, UInt8, Int16, UInt16, Int32, UInt32, Float32, Float64 };

// One vertex property of the file, in file order.
struct PlyProperty {
  std::string name;
  PlyScalarType type = PlyScalarType::Float32;
};

struct GaussianModel {
  std::size_t count = 0;
  int sh_degree = 0;                            // 0..3: f_rest has 3 * ((sh_degree + 1)^2 - 1) values per Gaussian
  std::vector<std::array<double, 3>> position;  // x y z
  std::vector<std::array<double, 3>> normal;    // nx ny nz; empty when the file has none
  std::vector<std::array<double, 3>> f_dc;      // f_dc_0..2 (SH degree-0 RGB coefficients)
  std::vector<double> f_rest;                   // count x rest_per_gaussian(), file order f_rest_0..
  std::vector<double> opacity_logit;            // opacity (sigmoid gives [0, 1])
  std::vector<std::array<double, 3>> log_scale; // scale_0..2 (exp gives the std. deviations)
  std::vector<std::array<double, 4>> rotation;  // rot_0..3 = w x y z

  // Properties that are none of the above, in file order, and their values
  // (count x extra_properties.size(), row-major).
  std::vector<PlyProperty> extra_properties;
  std::vector<double> extra_values;

  // The vertex properties in file order (standard and extra), so a writer can repeat
  // the input layout. Empty for a model built in code: the writer then uses the
  // standard 3DGS layout (x y z nx ny nz f_dc_* f_rest_* opacity scale_* rot_*) in float.
  std::vector<PlyProperty> layout;

  int coefficients_per_channel() const { return (sh_degree + 1) * (sh_degree + 1); }
  int rest_per_gaussian() const { return 3 * (coefficients_per_channel() - 1); }
  // f_rest of Gaussian g, channel c (0..2), coefficient j (1..coefficients_per_channel()-1):
  // 3DGS stores the rest coefficients channel-major.
  double& rest(std::size_t g, int c, int j) {
    return f_rest[g * rest_per_gaussian() + c * (coefficients_per_channel() - 1) + (j - 1)];
  }
  double rest(std::size_t g, int c, int j) const {
    return f_rest[g * rest_per_gaussian() + c * (coefficients_per_channel() - 1) + (j - 1)];
  }
  // Resizes every standard array for n Gaussians (normals only if with_normals), keeps
  // extra properties' width.
  void resize(std::size_t n, bool with_normals);
  // Copies Gaussian `from` of `source` (every property) into slot `to`; both models
  // have the same SH degree, normals and extra properties.
  void copy_gaussian(const GaussianModel& source, std::size_t from, std::size_t to);
};

} // namespace ipg

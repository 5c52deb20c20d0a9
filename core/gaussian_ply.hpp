#pragma once
// Reader and writer for 3D Gaussian Splatting point_cloud.ply files (the layout the
// reference 3DGS trainer writes), hardened against hostile input: every problem is a
// PlyError naming the file, the element, and where in the file it is, never a crash,
// an absurd allocation or a silently wrong Gaussian.
//
// Accepted: PLY 1.0 in binary_little_endian, binary_big_endian or ascii; properties in
// any order and of any scalar type; other elements (faces, ...) before or after
// "vertex", skipped. Required vertex properties: x y z f_dc_0..2 opacity scale_0..2
// rot_0..3; optional nx ny nz (all three) and f_rest_0..f_rest_{n-1} with n = 0, 9,
// 24 or 45 (SH degree 0..3); anything else is carried through as an extra property.
#include <cstddef>
#include <stdexcept>
#include <string>

#include "core/gaussian_model.hpp"

namespace ipg {

// Message form: "PLY file '<path>': <where>: <problem>", where <where> names the element
// and the header line, body line (ASCII) or byte offset (binary), plus the Gaussian
// index and property when the problem is in one value.
struct PlyError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

enum class PlyFormat { BinaryLittleEndian, BinaryBigEndian, Ascii };

// Reads a 3DGS model. `layout` of the result lists every vertex property in file order
// with its type, so write_gaussian_ply repeats the input bit for bit.
GaussianModel read_gaussian_ply(const std::string& path);

// Writes `model` to path + ".tmp", syncs it and renames it over `path`, so `path` is
// either the old file or the complete new one. Uses model.layout when non-empty, else
// the standard 3DGS layout in float (x y z [nx ny nz] f_dc_0..2 f_rest_* opacity
// scale_0..2 rot_0..3, then the extra properties with their own types). Refuses, with a
// PlyError and without touching `path`, a model that is inconsistent (array sizes vs
// count and sh_degree, layout vs fields, bad property names) or that could not be read
// back (no Gaussians, non-finite standard values, zero quaternions, values that do not
// fit their property type), and any I/O failure; the temporary is removed. The parent
// directory must exist.
void write_gaussian_ply(const std::string& path, const GaussianModel& model,
                        PlyFormat format = PlyFormat::BinaryLittleEndian);

// `path` itself when it is a .ply file; for a 3DGS output directory, the
// point_cloud/iteration_N/point_cloud.ply with the largest N (compared as a number) among
// those that hold one. Throws PlyError naming what is missing otherwise.
std::string find_model_ply(const std::string& path);

// Bytes of one value of `type` in a binary body (1, 2, 4 or 8).
std::size_t ply_scalar_size(PlyScalarType type);
// The name written in headers: char uchar short ushort int uint float double.
const char* ply_scalar_name(PlyScalarType type);

} // namespace ipg

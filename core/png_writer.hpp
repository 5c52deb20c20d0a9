#pragma once
// Minimal PNG encoder for rendered previews: 8-bit RGB, no interlace, zlib-deflated
// scanlines with filter type 0. Enough for any viewer; no libpng dependency.
#include <string>
#include <vector>

namespace ipg {

// Writes a width x height image; `rgb` holds rows top to bottom, 3 bytes per pixel
// (size must be exactly width * height * 3). Throws std::invalid_argument on bad sizes
// and std::runtime_error on compression or file errors. Atomic: tmp file + rename.
void write_png_rgb(const std::string& path, int width, int height, const std::vector<unsigned char>& rgb);

} // namespace ipg

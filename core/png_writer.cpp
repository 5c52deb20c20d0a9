#include "core/png_writer.hpp"

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <stdexcept>

#include <zlib.h>

#include "core/summary_writer.hpp"

namespace ipg {

namespace {

constexpr unsigned char kPngSignature[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
constexpr unsigned char kBitDepth = 8;
constexpr unsigned char kColorTypeRgb = 2;
constexpr unsigned char kFilterNone = 0;
// PNG caps a chunk's length at 2^31 - 1; large images are split over several IDATs.
// Keeping chunks well below that also keeps each crc32() length inside zlib's uInt.
constexpr std::size_t kMaxIdatChunkBytes = std::size_t{1} << 30;

void append_u32_big_endian(std::string& out, std::uint32_t value) {
  out.push_back(static_cast<char>((value >> 24) & 0xff));
  out.push_back(static_cast<char>((value >> 16) & 0xff));
  out.push_back(static_cast<char>((value >> 8) & 0xff));
  out.push_back(static_cast<char>(value & 0xff));
}

// Chunk layout: length, 4-byte type, data, CRC-32 over type + data.
void append_chunk(std::string& out, const char (&type)[5], const unsigned char* data, std::size_t size) {
  append_u32_big_endian(out, static_cast<std::uint32_t>(size));
  const std::size_t type_offset = out.size();
  out.append(type, 4);
  if (size > 0) out.append(reinterpret_cast<const char*>(data), size);
  const auto* crc_start = reinterpret_cast<const Bytef*>(out.data() + type_offset);
  const uLong crc = crc32(crc32(0L, Z_NULL, 0), crc_start, static_cast<uInt>(4 + size));
  append_u32_big_endian(out, static_cast<std::uint32_t>(crc));
}

} // namespace

void write_png_rgb(const std::string& path, int width, int height, const std::vector<unsigned char>& rgb) {
  if (width <= 0 || height <= 0)
    throw std::invalid_argument("write_png_rgb: image size must be positive, got " + std::to_string(width) + "x" +
                                std::to_string(height));
  const std::size_t row_bytes = static_cast<std::size_t>(width) * 3;
  const std::size_t pixel_bytes = row_bytes * static_cast<std::size_t>(height);
  if (rgb.size() != pixel_bytes)
    throw std::invalid_argument("write_png_rgb: " + std::to_string(width) + "x" + std::to_string(height) +
                                " RGB needs " + std::to_string(pixel_bytes) + " bytes, got " +
                                std::to_string(rgb.size()));

  // Each scanline is prefixed by its filter byte.
  std::vector<unsigned char> scanlines;
  scanlines.reserve(pixel_bytes + static_cast<std::size_t>(height));
  for (int row = 0; row < height; ++row) {
    scanlines.push_back(kFilterNone);
    const auto row_begin = rgb.begin() + static_cast<std::ptrdiff_t>(row * row_bytes);
    scanlines.insert(scanlines.end(), row_begin, row_begin + static_cast<std::ptrdiff_t>(row_bytes));
  }

  uLongf compressed_size = compressBound(static_cast<uLong>(scanlines.size()));
  std::vector<unsigned char> compressed(compressed_size);
  const int status = compress2(compressed.data(), &compressed_size, scanlines.data(),
                               static_cast<uLong>(scanlines.size()), Z_DEFAULT_COMPRESSION);
  if (status != Z_OK)
    throw std::runtime_error("write_png_rgb: zlib compress2 failed (" + std::to_string(status) + ") for '" + path +
                             "'");

  std::string header;
  append_u32_big_endian(header, static_cast<std::uint32_t>(width));
  append_u32_big_endian(header, static_cast<std::uint32_t>(height));
  header.push_back(static_cast<char>(kBitDepth));
  header.push_back(static_cast<char>(kColorTypeRgb));
  header.push_back(0); // compression method: deflate
  header.push_back(0); // filter method: adaptive (we only use type 0)
  header.push_back(0); // no interlace

  std::string png(reinterpret_cast<const char*>(kPngSignature), sizeof kPngSignature);
  append_chunk(png, "IHDR", reinterpret_cast<const unsigned char*>(header.data()), header.size());
  for (std::size_t offset = 0; offset < compressed_size; offset += kMaxIdatChunkBytes) {
    const std::size_t chunk = std::min<std::size_t>(kMaxIdatChunkBytes, compressed_size - offset);
    append_chunk(png, "IDAT", compressed.data() + offset, chunk);
  }
  append_chunk(png, "IEND", nullptr, 0);

  write_file_atomically(path, png);
}

} // namespace ipg

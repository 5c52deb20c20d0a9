// libFuzzer harness: any bytes as a 3DGS point_cloud.ply. The reader may refuse them
// (PlyError naming the file and the place) but must never crash or allocate without
// bound. The reader takes a path, so each input is written to a per-process file.
#include "core/gaussian_ply.hpp"
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <string>
#include <unistd.h>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const std::string path = "/tmp/ipg_fuzz_ply_" + std::to_string(getpid()) + ".ply";
  std::FILE* file = std::fopen(path.c_str(), "wb");
  if (!file) return 0;
  if (size) std::fwrite(data, 1, size, file);
  std::fclose(file);
  try {
    (void)ipg::read_gaussian_ply(path);
  } catch (const ipg::PlyError&) {
  }
  return 0;
}

// libFuzzer harness: any bytes as a scene file. The parser may refuse them (SceneError,
// naming the key) but must never crash, hang or read out of bounds.
#include "core/scene_json.hpp"
#include <cstddef>
#include <cstdint>
#include <string>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  for (bool allow_unknown : {false, true}) {
    try {
      std::vector<std::string> warnings;
      (void)ipg::parse_scene_json(text, allow_unknown, &warnings);
    } catch (const ipg::SceneError&) {
    }
  }
  return 0;
}

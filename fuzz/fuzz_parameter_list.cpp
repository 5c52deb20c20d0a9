// libFuzzer harness: any bytes as implicit.parameter_file, in XML and in YAML. The
// loader may refuse them (SceneError naming the file) but must never crash.
#include "core/scene.hpp"
#include "solvers/parameter_file.hpp"
#include <cstddef>
#include <cstdint>
#include <string>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  for (bool yaml : {false, true}) {
    try {
      (void)ipg::parse_parameter_text(text, yaml, "fuzz input");
    } catch (const ipg::SceneError&) {
    }
  }
  return 0;
}

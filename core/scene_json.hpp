#pragma once
// Reading a SceneDescription from JSON: PhysGaussian's scene files unchanged, plus our
// own keys (the full list is in the comment at the top of scene_json.cpp).
#include <string>
#include <vector>

#include "core/scene.hpp"

namespace ipg {

// Both functions parse, fill a SceneDescription and run validate_scene on it, so a
// returned scene is ready to run. Every problem throws SceneError naming the JSON key
// path ("E", "boundary_conditions[1].velocity", ...); syntax errors name the source
// ("(json)" for text, the file path for files) and give the byte position.
//
// Unknown keys (typos) are errors unless allow_unknown_keys is true; then each one
// becomes a warning appended to *warnings, or printed to stderr when warnings is null.
SceneDescription parse_scene_json(const std::string& text, bool allow_unknown_keys = false,
                                  std::vector<std::string>* warnings = nullptr);

SceneDescription load_scene_file(const std::string& path, bool allow_unknown_keys = false,
                                 std::vector<std::string>* warnings = nullptr);

} // namespace ipg

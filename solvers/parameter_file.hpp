#pragma once
// A user's Teuchos ParameterList file (implicit.parameter_file: XML, or YAML by its
// .yaml / .yml extension) with the solver overrides. Teuchos only, so that the fuzz
// harness can build it without the solver templates.
#include <Teuchos_ParameterList.hpp>
#include <string>

namespace ipg {

// An empty list for an empty path. Throws SceneError (key implicit.parameter_file)
// naming the file for anything unreadable or malformed.
Teuchos::ParameterList read_parameter_file(const std::string& path);
// The same for a file's contents (`yaml` picks the format).
Teuchos::ParameterList parse_parameter_text(const std::string& text, bool yaml, const std::string& source);

} // namespace ipg

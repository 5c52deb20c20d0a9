#include "solvers/parameter_file.hpp"
#include "core/scene.hpp"
#include <Teuchos_XMLParameterListHelpers.hpp>
#include <Teuchos_YamlParameterListHelpers.hpp>
#include <fstream>
#include <sstream>

namespace ipg {

Teuchos::ParameterList parse_parameter_text(const std::string& text, bool yaml, const std::string& source) {
  try {
    return yaml ? *Teuchos::getParametersFromYamlString(text) : *Teuchos::getParametersFromXmlString(text);
  } catch (const std::exception& e) {
    throw SceneError("implicit.parameter_file", "cannot read ParameterList file '" + source + "': " + e.what());
  }
}

Teuchos::ParameterList read_parameter_file(const std::string& path) {
  if (path.empty()) return Teuchos::ParameterList();
  const bool yaml =
      path.size() > 5 && (path.substr(path.size() - 5) == ".yaml" || path.substr(path.size() - 4) == ".yml");
  std::ifstream in(path, std::ios::binary);
  if (!in) throw SceneError("implicit.parameter_file", "cannot open ParameterList file '" + path + "'");
  std::stringstream text;
  text << in.rdbuf();
  return parse_parameter_text(text.str(), yaml, path);
}

} // namespace ipg

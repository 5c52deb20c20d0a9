#include "core/summary_writer.hpp"

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <stdexcept>
#include <system_error>

namespace ipg {

namespace fs = std::filesystem;

namespace {

// Removes a leftover temporary, but only a regular file: a directory or other object
// squatting on the name is not ours to delete.
void remove_temporary(const fs::path& tmp_path) {
  std::error_code ignored;
  if (fs::is_regular_file(tmp_path, ignored)) fs::remove(tmp_path, ignored);
}

} // namespace

void write_file_atomically(const std::string& path, const std::string& contents) {
  const fs::path target(path);
  fs::path tmp_path = target;
  tmp_path += ".tmp";

  if (target.has_parent_path()) {
    std::error_code ec;
    fs::create_directories(target.parent_path(), ec);
    if (ec)
      throw std::runtime_error("cannot create directory '" + target.parent_path().string() + "' for '" + path +
                               "': " + ec.message());
  }

  std::ofstream out(tmp_path, std::ios::binary | std::ios::trunc);
  if (!out)
    throw std::runtime_error("cannot open '" + tmp_path.string() + "' for writing: " + std::strerror(errno));
  out.write(contents.data(), static_cast<std::streamsize>(contents.size()));
  out.close(); // flushes; a full disk shows up here rather than in write()
  if (!out) {
    const std::string reason = std::strerror(errno);
    remove_temporary(tmp_path);
    throw std::runtime_error("failed writing '" + tmp_path.string() + "': " + reason);
  }

  std::error_code ec;
  fs::rename(tmp_path, target, ec);
  if (ec) {
    remove_temporary(tmp_path);
    throw std::runtime_error("cannot rename '" + tmp_path.string() + "' to '" + path + "': " + ec.message());
  }
}

void write_json_atomically(const std::string& path, const nlohmann::json& j) {
  // Serialise before touching the disk so an unserialisable value (e.g. invalid UTF-8)
  // throws without leaving a temporary behind.
  write_file_atomically(path, j.dump(2) + "\n");
}

} // namespace ipg

#include "core/summary_writer.hpp"

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <stdexcept>
#include <system_error>

#include <fcntl.h>
#include <unistd.h>

namespace ipg {

namespace fs = std::filesystem;

namespace {

// Removes a leftover temporary, but only a regular file: a directory or other object
// squatting on the name is not ours to delete.
void remove_temporary(const fs::path& tmp_path) {
  std::error_code ignored;
  if (fs::is_regular_file(tmp_path, ignored)) fs::remove(tmp_path, ignored);
}

// fsync of a file or directory by path; false (errno set) when it cannot be done.
bool sync_path(const fs::path& path, bool directory) {
  const int fd = ::open(path.c_str(), directory ? O_RDONLY | O_DIRECTORY : O_RDONLY);
  if (fd < 0) return false;
  const bool ok = ::fsync(fd) == 0;
  const int saved = errno;
  ::close(fd);
  errno = saved;
  return ok;
}

} // namespace

// Moves a fully written temporary into place durably: fsync, rename, fsync of the
// directory; on failure the temporary is removed.
void commit_file(const std::string& tmp_path, const std::string& final_path) {
  if (!sync_path(tmp_path, false)) {
    const std::string reason = std::strerror(errno);
    remove_temporary(tmp_path);
    throw std::runtime_error("cannot flush '" + tmp_path + "' to disk: " + reason);
  }
  std::error_code ec;
  fs::rename(tmp_path, final_path, ec);
  if (ec) {
    remove_temporary(tmp_path);
    throw std::runtime_error("cannot rename '" + tmp_path + "' to '" + final_path + "': " + ec.message());
  }
  // The rename itself is durable only once the directory is; a directory that cannot
  // be opened (some file systems) still holds the renamed file.
  const fs::path parent = fs::path(final_path).has_parent_path() ? fs::path(final_path).parent_path() : ".";
  sync_path(parent, true);
}

void remove_temporary_file(const std::string& tmp_path) {
  remove_temporary(tmp_path);
}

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

  commit_file(tmp_path.string(), path);
}

void write_json_atomically(const std::string& path, const nlohmann::json& j) {
  // Serialise before touching the disk so an unserialisable value (e.g. invalid UTF-8)
  // throws without leaving a temporary behind.
  write_file_atomically(path, j.dump(2) + "\n");
}

} // namespace ipg

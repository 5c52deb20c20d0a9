#pragma once
// Small whole-file outputs (run summaries, XDMF indexes, PNGs) written so that a crash
// mid-write never leaves a truncated file under the final name: contents go to
// `path + ".tmp"` first, flushed to disk (fsync) and renamed into place only once
// fully written; the directory is flushed after the rename, so the file survives a
// power loss.
#include <string>

#include <nlohmann/json.hpp>

namespace ipg {

// Writes `contents` (any bytes) to `path` via a temporary file and rename. Creates the
// parent directory if missing. Throws std::runtime_error naming the file on failure;
// an existing file at `path` is left untouched unless the rename succeeds.
void write_file_atomically(const std::string& path, const std::string& contents);

// Pretty-prints `j` (2-space indent, trailing newline) to `path`, atomically as above.
void write_json_atomically(const std::string& path, const nlohmann::json& j);

// For files written by others (several ranks through MPI-IO) under a temporary name:
// fsync, rename into place and fsync the directory (throws, removing the temporary,
// on failure); or remove the temporary (only a regular file) after a failed write.
void commit_file(const std::string& tmp_path, const std::string& final_path);
void remove_temporary_file(const std::string& tmp_path);

} // namespace ipg

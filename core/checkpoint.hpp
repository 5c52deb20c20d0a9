#pragma once
// Checkpoints: the complete state a run needs to continue from a frame, one HDF5 file
// per checkpointed frame (out_dir/checkpoints/checkpoint_NNNNNN.h5). Plain C++ and
// the serial HDF5 C API, like the frame files.
//
// A checkpoint is written under a ".tmp" name, flushed to disk and renamed into place
// only once complete, and carries a checksum over everything it holds: a torn or
// corrupted file is recognised on reading (an HDF5 error or a checksum mismatch) and
// never loaded.
#include <cstddef>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace ipg {

struct Checkpoint {
  int frame = 0;                                          // the frame whose end state this is
  std::string signature;                                  // what run it belongs to; a resume must match it exactly
  std::map<std::string, double> scalars;                  // time, step control, counters
  std::map<std::string, std::vector<double>> real_arrays; // particle state, step records
  std::map<std::string, std::vector<int>> integer_arrays; // particle ids
};

// Writes out_dir/checkpoints/checkpoint_NNNNNN.h5 (durably, see above) and returns its
// path. Throws std::runtime_error naming the file on failure; no file is left then.
std::string write_checkpoint(const std::string& out_dir, const Checkpoint& checkpoint);

// Reads one checkpoint file. Throws std::runtime_error naming the file when it is
// missing, unreadable, torn, or its checksum does not match its contents.
Checkpoint read_checkpoint(const std::string& path);

// The checkpoint files in out_dir/checkpoints, newest frame first.
std::vector<std::string> checkpoint_files(const std::string& out_dir);

// FNV-1a, 64 bit: the checkpoint checksum, and the run signature's particle hash.
class Fnv1a {
public:
  void add(const void* data, std::size_t bytes) {
    const auto* p = static_cast<const unsigned char*>(data);
    for (std::size_t i = 0; i < bytes; ++i) {
      hash_ ^= p[i];
      hash_ *= 0x100000001b3ull;
    }
  }
  void add(const std::string& text) {
    const std::uint64_t size = text.size();
    add(&size, sizeof size);
    add(text.data(), text.size());
  }
  template <class T> void add(const std::vector<T>& values) {
    const std::uint64_t size = values.size();
    add(&size, sizeof size);
    add(values.data(), values.size() * sizeof(T));
  }
  std::uint64_t value() const { return hash_; }

private:
  std::uint64_t hash_ = 0xcbf29ce484222325ull;
};

// The checksum stored with a checkpoint: FNV-1a (64 bit) over every name and value.
std::uint64_t checkpoint_checksum(const Checkpoint& checkpoint);

} // namespace ipg

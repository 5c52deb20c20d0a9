#pragma once
// The serial HDF5 C API wrapped for our writers and readers (frames, checkpoints):
// handles that always close, errors that name the file and what failed, datasets
// written without modification times (the same data is the same bytes).
#include <functional>
#include <hdf5.h>
#include <string>
#include <vector>

namespace ipg::hdf5 {

// Owns an HDF5 identifier so every exit path (including exceptions) closes it.
class Handle {
public:
  using Closer = herr_t (*)(hid_t);
  Handle(hid_t id, Closer closer) : id_(id), closer_(closer) {}
  Handle(const Handle&) = delete;
  Handle& operator=(const Handle&) = delete;
  ~Handle() {
    if (id_ >= 0) closer_(id_);
  }
  hid_t get() const { return id_; }
  // Explicit close for the success path, where a failed close must be reported
  // (for files it is the moment buffered data reaches the OS).
  herr_t close() {
    const herr_t status = closer_(id_);
    id_ = -1;
    return status;
  }

private:
  hid_t id_;
  Closer closer_;
};

// Turns off HDF5's automatic error-stack printing for the scope (we report errors
// ourselves) and restores whatever handler the process had before.
class SilenceErrorPrinting {
public:
  SilenceErrorPrinting();
  SilenceErrorPrinting(const SilenceErrorPrinting&) = delete;
  SilenceErrorPrinting& operator=(const SilenceErrorPrinting&) = delete;
  ~SilenceErrorPrinting();

private:
  H5E_auto2_t previous_handler_ = nullptr;
  void* previous_data_ = nullptr;
};

// Throws std::runtime_error "HDF5 error in 'file': cannot <action> (<innermost HDF5
// message>)". Call right after the failing call, before another resets the stack.
[[noreturn]] void throw_error(const std::string& action, const std::string& file_path);
hid_t check_id(hid_t id, const std::string& action, const std::string& file_path);
void check_status(herr_t status, const std::string& action, const std::string& file_path);

// Builds an HDF5 file in memory (`fill` creates its contents) and returns its bytes,
// for write_file_atomically: HDF5 itself never writes to disk, so a full disk fails
// our own write (cleanly) instead of leaving HDF5 with a half-closed file. `name`
// appears in error messages.
std::string file_image(const std::string& name, const std::function<void(hid_t file)>& fill);

// Creates dataset `name` of shape `dims`, without modification times (the caller
// closes the returned id).
hid_t create_dataset(hid_t file, const std::string& file_path, const char* name, hid_t file_type,
                     const std::vector<hsize_t>& dims);
// Creates and writes dataset `name` of shape `dims` (nothing transferred when dims[0]
// is 0, so `data` may then be null).
void write_dataset(hid_t file, const std::string& file_path, const char* name, hid_t file_type, hid_t memory_type,
                   const std::vector<hsize_t>& dims, const void* data);
std::vector<hsize_t> dataset_shape(hid_t dataset, const std::string& file_path, const char* name);
// Reads dataset `name` whole, after checking it has exactly `expected_dims`.
template <typename T>
std::vector<T> read_dataset(hid_t file, const std::string& file_path, const char* name, hid_t memory_type,
                            const std::vector<hsize_t>& expected_dims);

// A scalar attribute `name` on a file, group or dataset.
template <typename T>
void write_scalar_attribute(hid_t object, const std::string& file_path, const char* name, hid_t file_type,
                            hid_t memory_type, T value) {
  const std::string attribute = std::string("attribute '") + name + "'";
  Handle space(check_id(H5Screate(H5S_SCALAR), "create dataspace for " + attribute, file_path), H5Sclose);
  Handle handle(check_id(H5Acreate2(object, name, file_type, space.get(), H5P_DEFAULT, H5P_DEFAULT),
                         "create " + attribute, file_path),
                H5Aclose);
  check_status(H5Awrite(handle.get(), memory_type, &value), "write " + attribute, file_path);
  check_status(handle.close(), "close " + attribute, file_path);
}
template <typename T>
T read_scalar_attribute(hid_t object, const std::string& file_path, const char* name, hid_t memory_type) {
  const std::string attribute = std::string("attribute '") + name + "'";
  Handle handle(check_id(H5Aopen(object, name, H5P_DEFAULT), "open " + attribute, file_path), H5Aclose);
  T value{};
  check_status(H5Aread(handle.get(), memory_type, &value), "read " + attribute, file_path);
  return value;
}

std::string quoted(const std::string& name);
std::string shape_text(const std::vector<hsize_t>& dims);

} // namespace ipg::hdf5

#include "core/hdf5_util.hpp"

#include <stdexcept>

namespace ipg::hdf5 {

namespace {

herr_t keep_innermost_error(unsigned depth, const H5E_error2_t* error, void* client) {
  if (depth == 0) {
    auto& detail = *static_cast<std::string*>(client);
    detail = std::string(error->func_name ? error->func_name : "?") + ": " + (error->desc ? error->desc : "");
  }
  return 0;
}

// The innermost entry of HDF5's error stack (e.g. "unable to open file ... errno = 21,
// error message = 'Is a directory'") is the informative one.
std::string error_detail() {
  std::string detail;
  H5Ewalk2(H5E_DEFAULT, H5E_WALK_UPWARD, keep_innermost_error, &detail);
  H5Eclear2(H5E_DEFAULT);
  return detail;
}

} // namespace

SilenceErrorPrinting::SilenceErrorPrinting() {
  H5Eget_auto2(H5E_DEFAULT, &previous_handler_, &previous_data_);
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
}

SilenceErrorPrinting::~SilenceErrorPrinting() {
  H5Eset_auto2(H5E_DEFAULT, previous_handler_, previous_data_);
}

void throw_error(const std::string& action, const std::string& file_path) {
  const std::string detail = error_detail();
  throw std::runtime_error("HDF5 error in '" + file_path + "': cannot " + action +
                           (detail.empty() ? "" : " (" + detail + ")"));
}

hid_t check_id(hid_t id, const std::string& action, const std::string& file_path) {
  if (id < 0) throw_error(action, file_path);
  return id;
}

void check_status(herr_t status, const std::string& action, const std::string& file_path) {
  if (status < 0) throw_error(action, file_path);
}

std::string quoted(const std::string& name) {
  return "'" + name + "'";
}

std::string shape_text(const std::vector<hsize_t>& dims) {
  std::string text = "[";
  for (std::size_t i = 0; i < dims.size(); ++i)
    text += (i ? ", " : "") + std::to_string(dims[i]);
  return text + "]";
}

hid_t create_dataset(hid_t file, const std::string& file_path, const char* name, hid_t file_type,
                     const std::vector<hsize_t>& dims) {
  const std::string dataset = "dataset " + quoted(name);
  Handle space(check_id(H5Screate_simple(static_cast<int>(dims.size()), dims.data(), nullptr),
                        "create dataspace for " + dataset, file_path),
               H5Sclose);
  // No modification times in the file: the same frame is the same bytes (resumed runs
  // are compared with the uninterrupted one file by file).
  Handle properties(check_id(H5Pcreate(H5P_DATASET_CREATE), "create properties for " + dataset, file_path),
                    H5Pclose);
  check_status(H5Pset_obj_track_times(properties.get(), false), "set properties for " + dataset, file_path);
  return check_id(H5Dcreate2(file, name, file_type, space.get(), H5P_DEFAULT, properties.get(), H5P_DEFAULT),
                  "create " + dataset, file_path);
}

void write_dataset(hid_t file, const std::string& file_path, const char* name, hid_t file_type, hid_t memory_type,
                   const std::vector<hsize_t>& dims, const void* data) {
  const std::string dataset = "dataset " + quoted(name);
  Handle handle(create_dataset(file, file_path, name, file_type, dims), H5Dclose);
  if (!dims.empty() && dims[0] > 0)
    check_status(H5Dwrite(handle.get(), memory_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data), "write " + dataset,
                 file_path);
  check_status(handle.close(), "close " + dataset, file_path);
}

std::string file_image(const std::string& name, const std::function<void(hid_t file)>& fill) {
  Handle access(check_id(H5Pcreate(H5P_FILE_ACCESS), "create file access properties", name), H5Pclose);
  check_status(H5Pset_fapl_core(access.get(), 1 << 20, false), "select the in-memory driver", name);
  Handle file(check_id(H5Fcreate(name.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, access.get()), "create file", name),
              H5Fclose);
  fill(file.get());
  check_status(H5Fflush(file.get(), H5F_SCOPE_GLOBAL), "flush file", name);
  const ssize_t size = H5Fget_file_image(file.get(), nullptr, 0);
  if (size < 0) throw_error("get the file image", name);
  std::string image(static_cast<std::size_t>(size), '\0');
  if (H5Fget_file_image(file.get(), image.data(), image.size()) < 0) throw_error("get the file image", name);
  check_status(file.close(), "close file", name);
  return image;
}

std::vector<hsize_t> dataset_shape(hid_t dataset, const std::string& file_path, const char* name) {
  Handle space(check_id(H5Dget_space(dataset), "get dataspace of dataset " + quoted(name), file_path), H5Sclose);
  const int rank = H5Sget_simple_extent_ndims(space.get());
  if (rank < 0) throw_error("get rank of dataset " + quoted(name), file_path);
  std::vector<hsize_t> dims(static_cast<std::size_t>(rank));
  if (rank > 0 && H5Sget_simple_extent_dims(space.get(), dims.data(), nullptr) < 0)
    throw_error("get shape of dataset " + quoted(name), file_path);
  return dims;
}

template <typename T>
std::vector<T> read_dataset(hid_t file, const std::string& file_path, const char* name, hid_t memory_type,
                            const std::vector<hsize_t>& expected_dims) {
  Handle dataset(check_id(H5Dopen2(file, name, H5P_DEFAULT), "open dataset " + quoted(name), file_path), H5Dclose);
  const std::vector<hsize_t> dims = dataset_shape(dataset.get(), file_path, name);
  if (dims != expected_dims)
    throw std::runtime_error("dataset " + quoted(name) + " in '" + file_path + "' has shape " + shape_text(dims) +
                             ", expected " + shape_text(expected_dims));
  std::size_t size = 1;
  for (hsize_t d : dims)
    size *= static_cast<std::size_t>(d);
  std::vector<T> values(size);
  if (size > 0)
    check_status(H5Dread(dataset.get(), memory_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, values.data()),
                 "read dataset " + quoted(name), file_path);
  return values;
}

template std::vector<double> read_dataset<double>(hid_t, const std::string&, const char*, hid_t,
                                                  const std::vector<hsize_t>&);
template std::vector<int> read_dataset<int>(hid_t, const std::string&, const char*, hid_t,
                                            const std::vector<hsize_t>&);

} // namespace ipg::hdf5

#include "core/checkpoint.hpp"

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <stdexcept>
#include <system_error>

#include "core/hdf5_util.hpp"
#include "core/summary_writer.hpp"

namespace ipg {

namespace fs = std::filesystem;
using hdf5::check_id;
using hdf5::check_status;
using hdf5::Handle;

namespace {

// Groups of the file, one per map of Checkpoint.
constexpr const char* kScalars = "scalars";
constexpr const char* kReals = "real_arrays";
constexpr const char* kIntegers = "integer_arrays";

void write_string_attribute(hid_t object, const std::string& path, const char* name, const std::string& value) {
  Handle type(check_id(H5Tcopy(H5T_C_S1), "copy string type", path), H5Tclose);
  check_status(H5Tset_size(type.get(), std::max<std::size_t>(1, value.size())), "size string type", path);
  Handle space(check_id(H5Screate(H5S_SCALAR), "create dataspace", path), H5Sclose);
  Handle attribute(check_id(H5Acreate2(object, name, type.get(), space.get(), H5P_DEFAULT, H5P_DEFAULT),
                            std::string("create attribute '") + name + "'", path),
                   H5Aclose);
  std::string padded = value.empty() ? std::string(1, '\0') : value;
  check_status(H5Awrite(attribute.get(), type.get(), padded.data()), std::string("write attribute '") + name + "'",
               path);
}

std::string read_string_attribute(hid_t object, const std::string& path, const char* name) {
  Handle attribute(
      check_id(H5Aopen(object, name, H5P_DEFAULT), std::string("open attribute '") + name + "'", path), H5Aclose);
  Handle type(check_id(H5Aget_type(attribute.get()), "get attribute type", path), H5Tclose);
  if (H5Tget_class(type.get()) != H5T_STRING || H5Tis_variable_str(type.get()) != 0)
    throw std::runtime_error("attribute '" + std::string(name) + "' in '" + path + "' is not a fixed-size string");
  const std::size_t size = H5Tget_size(type.get());
  if (size == 0 || size > (1u << 20))
    throw std::runtime_error("attribute '" + std::string(name) + "' in '" + path + "' has an implausible size");
  std::string value(size, '\0');
  check_status(H5Aread(attribute.get(), type.get(), value.data()), std::string("read attribute '") + name + "'",
               path);
  value.resize(std::strlen(value.c_str()));
  return value;
}

Handle create_group(hid_t file, const std::string& path, const char* name) {
  return Handle(check_id(H5Gcreate2(file, name, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT),
                         std::string("create group '") + name + "'", path),
                H5Gclose);
}

// Names of the links in a group, in HDF5's (alphabetical) order.
std::vector<std::string> member_names(hid_t group, const std::string& path) {
  H5G_info_t info;
  check_status(H5Gget_info(group, &info), "get group info", path);
  std::vector<std::string> names;
  for (hsize_t i = 0; i < info.nlinks; ++i) {
    const ssize_t size = H5Lget_name_by_idx(group, ".", H5_INDEX_NAME, H5_ITER_INC, i, nullptr, 0, H5P_DEFAULT);
    if (size < 0) hdf5::throw_error("list group members", path);
    std::string name(static_cast<std::size_t>(size) + 1, '\0');
    H5Lget_name_by_idx(group, ".", H5_INDEX_NAME, H5_ITER_INC, i, name.data(), name.size(), H5P_DEFAULT);
    name.resize(static_cast<std::size_t>(size));
    names.push_back(name);
  }
  return names;
}

template <class T>
std::vector<T> read_vector(hid_t group, const std::string& path, const std::string& name, hid_t memory_type) {
  Handle dataset(check_id(H5Dopen2(group, name.c_str(), H5P_DEFAULT), "open dataset " + hdf5::quoted(name), path),
                 H5Dclose);
  const std::vector<hsize_t> dims = hdf5::dataset_shape(dataset.get(), path, name.c_str());
  if (dims.size() != 1)
    throw std::runtime_error("dataset '" + name + "' in '" + path + "' has shape " + hdf5::shape_text(dims) +
                             ", expected one dimension");
  return hdf5::read_dataset<T>(group, path, name.c_str(), memory_type, dims);
}

void fill_file(hid_t file, const std::string& path, const Checkpoint& c) {
  hdf5::write_scalar_attribute(file, path, "frame", H5T_STD_I32LE, H5T_NATIVE_INT, c.frame);
  write_string_attribute(file, path, "signature", c.signature);
  hdf5::write_scalar_attribute(file, path, "checksum", H5T_STD_U64LE, H5T_NATIVE_UINT64, checkpoint_checksum(c));
  {
    Handle group = create_group(file, path, kScalars);
    for (const auto& [name, value] : c.scalars)
      hdf5::write_scalar_attribute(group.get(), path, name.c_str(), H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, value);
    check_status(group.close(), "close group", path);
  }
  {
    Handle group = create_group(file, path, kReals);
    for (const auto& [name, values] : c.real_arrays)
      hdf5::write_dataset(group.get(), path, name.c_str(), H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {values.size()},
                          values.data());
    check_status(group.close(), "close group", path);
  }
  {
    Handle group = create_group(file, path, kIntegers);
    for (const auto& [name, values] : c.integer_arrays)
      hdf5::write_dataset(group.get(), path, name.c_str(), H5T_STD_I32LE, H5T_NATIVE_INT, {values.size()},
                          values.data());
    check_status(group.close(), "close group", path);
  }
}

herr_t collect_attribute_name(hid_t, const char* name, const H5A_info_t*, void* names) {
  static_cast<std::vector<std::string>*>(names)->push_back(name);
  return 0;
}

} // namespace

std::uint64_t checkpoint_checksum(const Checkpoint& c) {
  Fnv1a hash;
  hash.add(&c.frame, sizeof c.frame);
  hash.add(c.signature);
  for (const auto& [name, value] : c.scalars) {
    hash.add(name);
    hash.add(&value, sizeof value);
  }
  for (const auto& [name, values] : c.real_arrays) {
    hash.add(name);
    hash.add(values);
  }
  for (const auto& [name, values] : c.integer_arrays) {
    hash.add(name);
    hash.add(values);
  }
  return hash.value();
}

std::string write_checkpoint(const std::string& out_dir, const Checkpoint& checkpoint) {
  if (checkpoint.frame < 0) throw std::invalid_argument("checkpoint: frame must be >= 0");
  const fs::path dir = fs::path(out_dir) / "checkpoints"; // created by write_file_atomically
  char name[40];
  std::snprintf(name, sizeof name, "checkpoint_%06d.h5", checkpoint.frame);
  const std::string path = (dir / name).string();
  std::string image;
  {
    hdf5::SilenceErrorPrinting silence;
    image = hdf5::file_image(path, [&](hid_t file) { fill_file(file, path, checkpoint); });
  }
  write_file_atomically(path, image);
  return path;
}

Checkpoint read_checkpoint(const std::string& path) {
  hdf5::SilenceErrorPrinting silence;
  Handle file(check_id(H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), "open file", path), H5Fclose);
  Checkpoint c;
  c.frame = hdf5::read_scalar_attribute<int>(file.get(), path, "frame", H5T_NATIVE_INT);
  c.signature = read_string_attribute(file.get(), path, "signature");
  const auto stored = hdf5::read_scalar_attribute<std::uint64_t>(file.get(), path, "checksum", H5T_NATIVE_UINT64);
  {
    Handle group(check_id(H5Gopen2(file.get(), kScalars, H5P_DEFAULT), "open group 'scalars'", path), H5Gclose);
    std::vector<std::string> names;
    hsize_t index = 0;
    check_status(H5Aiterate2(group.get(), H5_INDEX_NAME, H5_ITER_INC, &index, collect_attribute_name, &names),
                 "list scalars", path);
    for (const std::string& name : names)
      c.scalars[name] = hdf5::read_scalar_attribute<double>(group.get(), path, name.c_str(), H5T_NATIVE_DOUBLE);
  }
  {
    Handle group(check_id(H5Gopen2(file.get(), kReals, H5P_DEFAULT), "open group 'real_arrays'", path), H5Gclose);
    for (const std::string& name : member_names(group.get(), path))
      c.real_arrays[name] = read_vector<double>(group.get(), path, name, H5T_NATIVE_DOUBLE);
  }
  {
    Handle group(check_id(H5Gopen2(file.get(), kIntegers, H5P_DEFAULT), "open group 'integer_arrays'", path),
                 H5Gclose);
    for (const std::string& name : member_names(group.get(), path))
      c.integer_arrays[name] = read_vector<int>(group.get(), path, name, H5T_NATIVE_INT);
  }
  if (checkpoint_checksum(c) != stored)
    throw std::runtime_error("checkpoint '" + path + "' is corrupt: its checksum does not match its contents");
  return c;
}

std::vector<std::string> checkpoint_files(const std::string& out_dir) {
  std::vector<std::pair<int, std::string>> found;
  const fs::path dir = fs::path(out_dir) / "checkpoints";
  std::error_code ec;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    const std::string prefix = "checkpoint_", suffix = ".h5";
    if (name.size() <= prefix.size() + suffix.size() || name.compare(0, prefix.size(), prefix) != 0 ||
        name.compare(name.size() - suffix.size(), suffix.size(), suffix) != 0)
      continue; // also skips a ".h5.tmp" left by a killed run
    const std::string digits = name.substr(prefix.size(), name.size() - prefix.size() - suffix.size());
    if (digits.size() > 9 ||
        !std::all_of(digits.begin(), digits.end(), [](char ch) { return ch >= '0' && ch <= '9'; }))
      continue;
    found.emplace_back(std::stoi(digits), it->path().string());
  }
  std::sort(found.begin(), found.end(), [](const auto& a, const auto& b) { return a.first > b.first; });
  std::vector<std::string> paths;
  for (const auto& entry : found)
    paths.push_back(entry.second);
  return paths;
}

} // namespace ipg

#include "core/frame_writer.hpp"

#include <charconv>
#include <cstdio>
#include <filesystem>
#include <sstream>
#include <stdexcept>
#include <system_error>
#include <utility>

#include <hdf5.h>

#include "core/summary_writer.hpp"

namespace ipg {

namespace fs = std::filesystem;

namespace {

static_assert(sizeof(int) == 4, "material ids are stored as 32-bit integers");

// Owns an HDF5 identifier so every exit path (including exceptions) closes it.
class Hdf5Handle {
public:
  using Closer = herr_t (*)(hid_t);
  Hdf5Handle(hid_t id, Closer closer) : id_(id), closer_(closer) {}
  Hdf5Handle(const Hdf5Handle&) = delete;
  Hdf5Handle& operator=(const Hdf5Handle&) = delete;
  ~Hdf5Handle() {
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
class SilenceHdf5ErrorPrinting {
public:
  SilenceHdf5ErrorPrinting() {
    H5Eget_auto2(H5E_DEFAULT, &previous_handler_, &previous_data_);
    H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  }
  SilenceHdf5ErrorPrinting(const SilenceHdf5ErrorPrinting&) = delete;
  SilenceHdf5ErrorPrinting& operator=(const SilenceHdf5ErrorPrinting&) = delete;
  ~SilenceHdf5ErrorPrinting() { H5Eset_auto2(H5E_DEFAULT, previous_handler_, previous_data_); }

private:
  H5E_auto2_t previous_handler_ = nullptr;
  void* previous_data_ = nullptr;
};

herr_t keep_innermost_error(unsigned depth, const H5E_error2_t* error, void* client) {
  if (depth == 0) {
    auto& detail = *static_cast<std::string*>(client);
    detail = std::string(error->func_name ? error->func_name : "?") + ": " + (error->desc ? error->desc : "");
  }
  return 0;
}

// The innermost entry of HDF5's error stack (e.g. "unable to open file ... errno = 21,
// error message = 'Is a directory'") is the informative one. Must be called right after
// the failing call, before another API call resets the stack.
std::string hdf5_error_detail() {
  std::string detail;
  H5Ewalk2(H5E_DEFAULT, H5E_WALK_UPWARD, keep_innermost_error, &detail);
  H5Eclear2(H5E_DEFAULT);
  return detail;
}

[[noreturn]] void throw_hdf5_error(const std::string& action, const std::string& file_path) {
  const std::string detail = hdf5_error_detail();
  throw std::runtime_error("HDF5 error in '" + file_path + "': cannot " + action +
                           (detail.empty() ? "" : " (" + detail + ")"));
}

hid_t check_id(hid_t id, const std::string& action, const std::string& file_path) {
  if (id < 0) throw_hdf5_error(action, file_path);
  return id;
}

void check_status(herr_t status, const std::string& action, const std::string& file_path) {
  if (status < 0) throw_hdf5_error(action, file_path);
}

std::string quoted(const char* name) {
  return std::string("'") + name + "'";
}

void write_dataset(hid_t file, const std::string& file_path, const char* name, hid_t file_type, hid_t memory_type,
                   const std::vector<hsize_t>& dims, const void* data) {
  const std::string dataset = "dataset " + quoted(name);
  Hdf5Handle space(check_id(H5Screate_simple(static_cast<int>(dims.size()), dims.data(), nullptr),
                            "create dataspace for " + dataset, file_path),
                   H5Sclose);
  Hdf5Handle handle(check_id(H5Dcreate2(file, name, file_type, space.get(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT),
                             "create " + dataset, file_path),
                    H5Dclose);
  if (dims[0] > 0) // an empty frame has nothing to transfer (and may have null pointers)
    check_status(H5Dwrite(handle.get(), memory_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data), "write " + dataset,
                 file_path);
  check_status(handle.close(), "close " + dataset, file_path);
}

void write_time_attribute(hid_t file, const std::string& file_path, double time) {
  const std::string attribute = "attribute 'time'";
  Hdf5Handle space(check_id(H5Screate(H5S_SCALAR), "create dataspace for " + attribute, file_path), H5Sclose);
  Hdf5Handle handle(check_id(H5Acreate2(file, "time", H5T_IEEE_F64LE, space.get(), H5P_DEFAULT, H5P_DEFAULT),
                             "create " + attribute, file_path),
                    H5Aclose);
  check_status(H5Awrite(handle.get(), H5T_NATIVE_DOUBLE, &time), "write " + attribute, file_path);
  check_status(handle.close(), "close " + attribute, file_path);
}

void write_frame_file(const std::string& file_path, const FrameData& frame) {
  Hdf5Handle file(
      check_id(H5Fcreate(file_path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT), "create file", file_path),
      H5Fclose);
  const hsize_t n = frame.count;
  write_time_attribute(file.get(), file_path, frame.time);
  // Explicit little-endian file types keep files identical across hosts.
  write_dataset(file.get(), file_path, "x", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {n, 3}, frame.x);
  write_dataset(file.get(), file_path, "v", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {n, 3}, frame.v);
  write_dataset(file.get(), file_path, "F", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {n, 3, 3}, frame.F);
  write_dataset(file.get(), file_path, "cov", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {n, 3, 3}, frame.cov);
  write_dataset(file.get(), file_path, "mass", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {n}, frame.mass);
  write_dataset(file.get(), file_path, "volume", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {n}, frame.volume);
  write_dataset(file.get(), file_path, "material", H5T_STD_I32LE, H5T_NATIVE_INT, {n}, frame.material);
  // Datasets are all closed above, so this really closes (and flushes) the file.
  check_status(file.close(), "close file", file_path);
}

void validate(const FrameData& frame) {
  if (frame.frame_index < 0)
    throw std::invalid_argument("FrameWriter: frame_index must be >= 0, got " + std::to_string(frame.frame_index));
  if (frame.count == 0) return;
  const std::pair<const char*, const void*> arrays[] = {{"x", frame.x},
                                                        {"v", frame.v},
                                                        {"F", frame.F},
                                                        {"cov", frame.cov},
                                                        {"mass", frame.mass},
                                                        {"volume", frame.volume},
                                                        {"material", frame.material}};
  for (const auto& [name, pointer] : arrays)
    if (pointer == nullptr)
      throw std::invalid_argument(std::string("FrameWriter: frame ") + std::to_string(frame.frame_index) +
                                  " has " + std::to_string(frame.count) + " particles but no '" + name +
                                  "' array");
}

std::string frame_file_name(int frame_index) {
  char name[32];
  std::snprintf(name, sizeof name, "frame_%06d.h5", frame_index);
  return name;
}

void create_directories_or_throw(const fs::path& dir) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) throw std::runtime_error("cannot create directory '" + dir.string() + "': " + ec.message());
}

// Shortest text that parses back to the same double, independent of the C locale.
std::string exact_decimal(double value) {
  char buffer[32];
  const auto result = std::to_chars(buffer, buffer + sizeof buffer, value);
  return std::string(buffer, result.ptr);
}

void append_hdf_item(std::ostringstream& xml, std::size_t count, const char* trailing_dims,
                     const char* number_type, int precision, const std::string& file_name, const char* dataset) {
  xml << "          <DataItem Format=\"HDF\" Dimensions=\"" << count << trailing_dims << "\" NumberType=\""
      << number_type << "\" Precision=\"" << precision << "\">frames/" << file_name << ":/" << dataset
      << "</DataItem>\n";
}

void append_scalar_attribute(std::ostringstream& xml, std::size_t count, const char* name, const char* number_type,
                             int precision, const std::string& file_name) {
  xml << "        <Attribute Name=\"" << name << "\" AttributeType=\"Scalar\" Center=\"Node\">\n";
  append_hdf_item(xml, count, "", number_type, precision, file_name, name);
  xml << "        </Attribute>\n";
}

} // namespace

FrameWriter::FrameWriter(std::string out_dir, bool write_xdmf)
    : out_dir_(std::move(out_dir)), write_xdmf_(write_xdmf) {}

void FrameWriter::write(const FrameData& frame) {
  validate(frame);
  const fs::path frames_dir = fs::path(out_dir_) / "frames";
  create_directories_or_throw(frames_dir);

  const std::string file_name = frame_file_name(frame.frame_index);
  const fs::path final_path = frames_dir / file_name;
  fs::path tmp_path = final_path;
  tmp_path += ".tmp";

  {
    SilenceHdf5ErrorPrinting silence;
    try {
      write_frame_file(tmp_path.string(), frame);
    } catch (...) {
      std::error_code ignored; // a partial temporary is garbage; a directory is not ours
      if (fs::is_regular_file(tmp_path, ignored)) fs::remove(tmp_path, ignored);
      throw;
    }
  }
  std::error_code ec;
  fs::rename(tmp_path, final_path, ec);
  if (ec) {
    std::error_code ignored;
    fs::remove(tmp_path, ignored);
    throw std::runtime_error("cannot rename '" + tmp_path.string() + "' to '" + final_path.string() +
                             "': " + ec.message());
  }

  frames_[frame.frame_index] = FrameRecord{file_name, frame.time, frame.count};
  files_.clear();
  for (const auto& [index, record] : frames_)
    files_.push_back((frames_dir / record.file_name).string());

  if (write_xdmf_) rewrite_xdmf();
}

// XDMF 3 temporal collection of Polyvertex grids, one per frame, pointing into the
// frame files by path relative to the XDMF (so the output directory can be moved).
void FrameWriter::rewrite_xdmf() const {
  std::ostringstream xml;
  xml << "<?xml version=\"1.0\" ?>\n"
         "<!DOCTYPE Xdmf SYSTEM \"Xdmf.dtd\" []>\n"
         "<Xdmf Version=\"3.0\">\n"
         "  <Domain>\n"
         "    <Grid Name=\"particles\" GridType=\"Collection\" CollectionType=\"Temporal\">\n";
  for (const auto& [index, frame] : frames_) {
    const std::string& file = frame.file_name;
    xml << "      <Grid Name=\"" << fs::path(file).stem().string() << "\" GridType=\"Uniform\">\n"
        << "        <Time Value=\"" << exact_decimal(frame.time) << "\"/>\n"
        << "        <Topology TopologyType=\"Polyvertex\" NumberOfElements=\"" << frame.count
        << "\" NodesPerElement=\"1\"/>\n"
        << "        <Geometry GeometryType=\"XYZ\">\n";
    append_hdf_item(xml, frame.count, " 3", "Float", 8, file, "x");
    xml << "        </Geometry>\n"
        << "        <Attribute Name=\"v\" AttributeType=\"Vector\" Center=\"Node\">\n";
    append_hdf_item(xml, frame.count, " 3", "Float", 8, file, "v");
    xml << "        </Attribute>\n";
    append_scalar_attribute(xml, frame.count, "mass", "Float", 8, file);
    append_scalar_attribute(xml, frame.count, "volume", "Float", 8, file);
    append_scalar_attribute(xml, frame.count, "material", "Int", 4, file);
    xml << "      </Grid>\n";
  }
  xml << "    </Grid>\n"
         "  </Domain>\n"
         "</Xdmf>\n";
  write_file_atomically((fs::path(out_dir_) / "frames.xdmf").string(), xml.str());
}

namespace {

double read_time_attribute(hid_t file, const std::string& file_path) {
  Hdf5Handle attribute(check_id(H5Aopen(file, "time", H5P_DEFAULT), "open attribute 'time'", file_path), H5Aclose);
  double time = 0.0;
  check_status(H5Aread(attribute.get(), H5T_NATIVE_DOUBLE, &time), "read attribute 'time'", file_path);
  return time;
}

std::string shape_text(const std::vector<hsize_t>& dims) {
  std::string text = "[";
  for (std::size_t i = 0; i < dims.size(); ++i)
    text += (i ? ", " : "") + std::to_string(dims[i]);
  return text + "]";
}

std::vector<hsize_t> dataset_shape(hid_t dataset, const std::string& file_path, const char* name) {
  Hdf5Handle space(check_id(H5Dget_space(dataset), "get dataspace of dataset " + quoted(name), file_path),
                   H5Sclose);
  const int rank = H5Sget_simple_extent_ndims(space.get());
  if (rank < 0) throw_hdf5_error("get rank of dataset " + quoted(name), file_path);
  std::vector<hsize_t> dims(static_cast<std::size_t>(rank));
  if (rank > 0 && H5Sget_simple_extent_dims(space.get(), dims.data(), nullptr) < 0)
    throw_hdf5_error("get shape of dataset " + quoted(name), file_path);
  return dims;
}

// Reads a whole dataset after checking it has exactly `expected_dims`.
template <typename T>
std::vector<T> read_dataset(hid_t file, const std::string& file_path, const char* name, hid_t memory_type,
                            const std::vector<hsize_t>& expected_dims) {
  Hdf5Handle dataset(check_id(H5Dopen2(file, name, H5P_DEFAULT), "open dataset " + quoted(name), file_path),
                     H5Dclose);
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

// Particle count, taken from x's leading dimension; every other dataset must agree.
hsize_t particle_count(hid_t file, const std::string& file_path) {
  Hdf5Handle dataset(check_id(H5Dopen2(file, "x", H5P_DEFAULT), "open dataset 'x'", file_path), H5Dclose);
  const std::vector<hsize_t> dims = dataset_shape(dataset.get(), file_path, "x");
  if (dims.empty()) throw std::runtime_error("dataset 'x' in '" + file_path + "' is a scalar, expected [N, 3]");
  return dims[0];
}

} // namespace

FrameRead read_frame(const std::string& path) {
  SilenceHdf5ErrorPrinting silence;
  Hdf5Handle file(check_id(H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), "open file", path), H5Fclose);
  FrameRead frame;
  frame.time = read_time_attribute(file.get(), path);
  const hsize_t n = particle_count(file.get(), path);
  frame.x = read_dataset<double>(file.get(), path, "x", H5T_NATIVE_DOUBLE, {n, 3});
  frame.v = read_dataset<double>(file.get(), path, "v", H5T_NATIVE_DOUBLE, {n, 3});
  frame.F = read_dataset<double>(file.get(), path, "F", H5T_NATIVE_DOUBLE, {n, 3, 3});
  frame.cov = read_dataset<double>(file.get(), path, "cov", H5T_NATIVE_DOUBLE, {n, 3, 3});
  frame.mass = read_dataset<double>(file.get(), path, "mass", H5T_NATIVE_DOUBLE, {n});
  frame.volume = read_dataset<double>(file.get(), path, "volume", H5T_NATIVE_DOUBLE, {n});
  frame.material = read_dataset<int>(file.get(), path, "material", H5T_NATIVE_INT, {n});
  return frame;
}

} // namespace ipg

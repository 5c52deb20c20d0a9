#include "core/frame_writer.hpp"

#include <charconv>
#include <cstdio>
#include <filesystem>
#include <sstream>
#include <stdexcept>
#include <system_error>
#include <utility>

#include "core/hdf5_util.hpp"

#include "core/summary_writer.hpp"

namespace ipg {

namespace fs = std::filesystem;

namespace {

static_assert(sizeof(int) == 4, "material ids are stored as 32-bit integers");

using hdf5::check_id;
using hdf5::check_status;
using hdf5::Handle;
using hdf5::quoted;
using hdf5::write_dataset;

std::string frame_image(const std::string& file_path, const FrameData& frame) {
  return hdf5::file_image(file_path, [&](hid_t file) {
    const hsize_t n = frame.count;
    hdf5::write_scalar_attribute(file, file_path, "time", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, frame.time);
    // Explicit little-endian file types keep files identical across hosts.
    write_dataset(file, file_path, "x", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {n, 3}, frame.x);
    write_dataset(file, file_path, "v", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {n, 3}, frame.v);
    write_dataset(file, file_path, "F", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {n, 3, 3}, frame.F);
    write_dataset(file, file_path, "cov", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {n, 3, 3}, frame.cov);
    write_dataset(file, file_path, "mass", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {n}, frame.mass);
    write_dataset(file, file_path, "volume", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {n}, frame.volume);
    write_dataset(file, file_path, "material", H5T_STD_I32LE, H5T_NATIVE_INT, {n}, frame.material);
  });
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
  std::string image;
  {
    hdf5::SilenceErrorPrinting silence;
    image = frame_image(final_path.string(), frame);
  }
  write_file_atomically(final_path.string(), image);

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

// Particle count, taken from x's leading dimension; every other dataset must agree.
hsize_t particle_count(hid_t file, const std::string& file_path) {
  Handle dataset(check_id(H5Dopen2(file, "x", H5P_DEFAULT), "open dataset 'x'", file_path), H5Dclose);
  const std::vector<hsize_t> dims = hdf5::dataset_shape(dataset.get(), file_path, "x");
  if (dims.empty()) throw std::runtime_error("dataset 'x' in '" + file_path + "' is a scalar, expected [N, 3]");
  return dims[0];
}

} // namespace

void FrameWriter::adopt_existing(int last_index) {
  const fs::path frames_dir = fs::path(out_dir_) / "frames";
  hdf5::SilenceErrorPrinting silence;
  for (int index = 0; index <= last_index; ++index) {
    const std::string file_name = frame_file_name(index);
    const std::string path = (frames_dir / file_name).string();
    std::error_code ec;
    if (!fs::exists(path, ec)) continue;
    Handle file(check_id(H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), "open file", path), H5Fclose);
    frames_[index] =
        FrameRecord{file_name, hdf5::read_scalar_attribute<double>(file.get(), path, "time", H5T_NATIVE_DOUBLE),
                    static_cast<std::size_t>(particle_count(file.get(), path))};
  }
  files_.clear();
  for (const auto& [index, record] : frames_)
    files_.push_back((frames_dir / record.file_name).string());
}

FrameRead read_frame(const std::string& path) {
  hdf5::SilenceErrorPrinting silence;
  Handle file(check_id(H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), "open file", path), H5Fclose);
  FrameRead frame;
  frame.time = hdf5::read_scalar_attribute<double>(file.get(), path, "time", H5T_NATIVE_DOUBLE);
  const hsize_t n = particle_count(file.get(), path);
  frame.x = hdf5::read_dataset<double>(file.get(), path, "x", H5T_NATIVE_DOUBLE, {n, 3});
  frame.v = hdf5::read_dataset<double>(file.get(), path, "v", H5T_NATIVE_DOUBLE, {n, 3});
  frame.F = hdf5::read_dataset<double>(file.get(), path, "F", H5T_NATIVE_DOUBLE, {n, 3, 3});
  frame.cov = hdf5::read_dataset<double>(file.get(), path, "cov", H5T_NATIVE_DOUBLE, {n, 3, 3});
  frame.mass = hdf5::read_dataset<double>(file.get(), path, "mass", H5T_NATIVE_DOUBLE, {n});
  frame.volume = hdf5::read_dataset<double>(file.get(), path, "volume", H5T_NATIVE_DOUBLE, {n});
  frame.material = hdf5::read_dataset<int>(file.get(), path, "material", H5T_NATIVE_INT, {n});
  return frame;
}

} // namespace ipg

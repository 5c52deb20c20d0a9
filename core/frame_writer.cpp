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
#include <H5FDmpio.h>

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
  record(frame, frame.count);
}

void FrameWriter::record(const FrameData& frame, std::size_t count) {
  const fs::path frames_dir = fs::path(out_dir_) / "frames";
  frames_[frame.frame_index] = FrameRecord{frame_file_name(frame.frame_index), frame.time, count};
  files_.clear();
  for (const auto& [index, record] : frames_)
    files_.push_back((frames_dir / record.file_name).string());
  if (write_xdmf_) rewrite_xdmf();
}

namespace {

// One dataset of the parallel frame: rows `ids` of a [total, width...] dataset from
// this rank's count x width values. Creating and closing it are collective (they throw
// alike on every rank); this rank's own write is independent: its failure goes to
// `failure`, so that the rank stays in step with the others' collective calls.
void write_rows(hid_t file, const std::string& path, const char* name, hid_t file_type, hid_t memory_type,
                const std::vector<hsize_t>& dims, const void* data, const int* ids, std::size_t count,
                std::string& failure) {
  const std::string dataset = "dataset " + quoted(name);
  Handle handle(hdf5::create_dataset(file, path, name, file_type, dims), H5Dclose);
  if (count > 0 && failure.empty()) try {
      // Every element of row ids[i], in the memory order of the rank's row i.
      const std::size_t rank = dims.size(), width = rank == 1 ? 1 : rank == 2 ? dims[1] : dims[1] * dims[2];
      std::vector<hsize_t> points;
      points.reserve(count * width * rank);
      for (std::size_t i = 0; i < count; ++i)
        for (std::size_t e = 0; e < width; ++e) {
          points.push_back(static_cast<hsize_t>(ids[i]));
          if (rank >= 2) points.push_back(rank == 2 ? e : e / 3);
          if (rank == 3) points.push_back(e % 3);
        }
      const hsize_t elements = count * width;
      Handle file_space(check_id(H5Dget_space(handle.get()), "select rows of " + dataset, path), H5Sclose);
      check_status(H5Sselect_elements(file_space.get(), H5S_SELECT_SET, elements, points.data()),
                   "select rows of " + dataset, path);
      Handle memory(check_id(H5Screate_simple(1, &elements, nullptr), "create memory space for " + dataset, path),
                    H5Sclose);
      check_status(H5Dwrite(handle.get(), memory_type, memory.get(), file_space.get(), H5P_DEFAULT, data),
                   "write " + dataset, path);
    } catch (const std::exception& e) {
      failure = e.what();
    }
  check_status(handle.close(), "close " + dataset, path);
}

} // namespace

void FrameWriter::write_parallel(MPI_Comm comm, const FrameData& local, const int* ids, std::size_t total) {
  validate(local);
  int rank = 0;
  MPI_Comm_rank(comm, &rank);
  const fs::path frames_dir = fs::path(out_dir_) / "frames";
  const std::string final_path = (frames_dir / frame_file_name(local.frame_index)).string();
  const std::string tmp_path = final_path + ".tmp";
  // Every rank takes the same path through the collective calls; a failure is kept
  // and shared after the file is closed.
  std::string failure;
  const auto all_succeeded = [&] {
    int ok = failure.empty() ? 1 : 0;
    MPI_Allreduce(MPI_IN_PLACE, &ok, 1, MPI_INT, MPI_MIN, comm);
    return ok == 1;
  };
  const auto fail_everywhere = [&] {
    remove_temporary_file(tmp_path);
    throw std::runtime_error(failure.empty() ? "another rank could not write '" + final_path + "'" : failure);
  };
  if (rank == 0) try {
      create_directories_or_throw(frames_dir);
    } catch (const std::exception& e) {
      failure = e.what();
    }
  if (!all_succeeded()) fail_everywhere();
  {
    hdf5::SilenceErrorPrinting silence;
    Handle access(H5Pcreate(H5P_FILE_ACCESS), H5Pclose);
    if (access.get() < 0 || H5Pset_fapl_mpio(access.get(), comm, MPI_INFO_NULL) < 0)
      failure = "HDF5 error in '" + tmp_path + "': cannot select the MPI-IO driver";
    if (!all_succeeded()) fail_everywhere();
    Handle file(H5Fcreate(tmp_path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, access.get()), H5Fclose);
    if (file.get() < 0) failure = "HDF5 error in '" + tmp_path + "': cannot create the file (MPI-IO)";
    if (!all_succeeded()) fail_everywhere();
    try {
      const hsize_t n = total;
      const std::size_t count = local.count;
      const hid_t f = file.get();
      hdf5::write_scalar_attribute(f, tmp_path, "time", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, local.time);
      write_rows(f, tmp_path, "x", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {n, 3}, local.x, ids, count, failure);
      write_rows(f, tmp_path, "v", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {n, 3}, local.v, ids, count, failure);
      write_rows(f, tmp_path, "F", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {n, 3, 3}, local.F, ids, count, failure);
      write_rows(f, tmp_path, "cov", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {n, 3, 3}, local.cov, ids, count, failure);
      write_rows(f, tmp_path, "mass", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {n}, local.mass, ids, count, failure);
      write_rows(f, tmp_path, "volume", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, {n}, local.volume, ids, count, failure);
      write_rows(f, tmp_path, "material", H5T_STD_I32LE, H5T_NATIVE_INT, {n}, local.material, ids, count, failure);
    } catch (const std::exception& e) {
      failure = e.what();
    }
    if (file.close() < 0 && failure.empty()) failure = "HDF5 error in '" + tmp_path + "': cannot close the file";
  }
  if (!all_succeeded()) fail_everywhere();
  if (rank == 0) try {
      commit_file(tmp_path, final_path);
    } catch (const std::exception& e) {
      failure = e.what();
    }
  if (!all_succeeded()) fail_everywhere();
  record(local, total);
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

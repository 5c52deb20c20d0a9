// Output writers: HDF5 frames + XDMF index, atomic JSON summaries, PNG previews.
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <stdexcept>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <hdf5.h>
#include <nlohmann/json.hpp>
#include <unistd.h>
#include <zlib.h>

#include "core/checkpoint.hpp"
#include "core/frame_writer.hpp"
#include "core/png_writer.hpp"
#include "core/splat_preview.hpp"
#include "core/summary_writer.hpp"

namespace fs = std::filesystem;
using namespace ipg;

namespace {

// Owns one FrameData's arrays, filled with values that are not round in binary so an
// exact comparison catches any lossy conversion.
struct FrameArrays {
  std::size_t count;
  std::vector<double> x, v, F, cov, mass, volume;
  std::vector<int> material;

  FrameArrays(std::size_t n, double seed)
      : count(n), x(3 * n), v(3 * n), F(9 * n), cov(9 * n), mass(n), volume(n), material(n) {
    for (std::size_t i = 0; i < 3 * n; ++i) {
      x[i] = seed + 0.1 * static_cast<double>(i);
      v[i] = -seed / 3.0 + 1e-7 * static_cast<double>(i);
    }
    for (std::size_t i = 0; i < 9 * n; ++i) {
      F[i] = (i % 4 == 0 ? 1.0 : 0.0) + seed * 1e-3 * static_cast<double>(i);
      cov[i] = 1e-6 / (1.0 + static_cast<double>(i) + seed);
    }
    for (std::size_t i = 0; i < n; ++i) {
      mass[i] = (1.0 + seed) / 7.0 * static_cast<double>(i + 1);
      volume[i] = 1.0 / 3.0 + static_cast<double>(i);
      material[i] = static_cast<int>(i % 3) - 1; // includes a negative id
    }
  }

  FrameData view(double time, int frame_index) const {
    return FrameData{count,    time,       frame_index, x.data(),      v.data(),
                     F.data(), cov.data(), mass.data(), volume.data(), material.data()};
  }
};

void expect_frame_equals(const FrameRead& read, const FrameArrays& expected, double time) {
  EXPECT_EQ(read.time, time);
  EXPECT_EQ(read.x, expected.x);
  EXPECT_EQ(read.v, expected.v);
  EXPECT_EQ(read.F, expected.F);
  EXPECT_EQ(read.cov, expected.cov);
  EXPECT_EQ(read.mass, expected.mass);
  EXPECT_EQ(read.volume, expected.volume);
  EXPECT_EQ(read.material, expected.material);
}

std::string read_file(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

std::size_t count_occurrences(const std::string& text, const std::string& needle) {
  std::size_t count = 0;
  for (auto pos = text.find(needle); pos != std::string::npos; pos = text.find(needle, pos + 1))
    ++count;
  return count;
}

bool any_tmp_file_under(const fs::path& dir) {
  for (const auto& entry : fs::recursive_directory_iterator(dir))
    if (entry.path().extension() == ".tmp") return true;
  return false;
}

std::uint32_t read_u32_big_endian(const std::string& bytes, std::size_t offset) {
  std::uint32_t value = 0;
  for (std::size_t i = 0; i < 4; ++i)
    value = (value << 8) | static_cast<unsigned char>(bytes.at(offset + i));
  return value;
}

// A fresh directory per test, removed afterwards.
class IoTest : public ::testing::Test {
protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    root_ = fs::temp_directory_path() / ("ipg_test_io_" + std::to_string(::getpid()) + "_" + info->name());
    fs::remove_all(root_);
    fs::create_directories(root_);
  }
  void TearDown() override {
    std::error_code ignored;
    fs::remove_all(root_, ignored);
  }
  fs::path root_;
};

} // namespace

TEST_F(IoTest, FramesReadBackExactlyUnderTheirNumberedNames) {
  const fs::path out = root_ / "run";
  const FrameArrays first(5, 0.25), second(5, 1.75);
  FrameWriter writer(out.string());
  writer.write(first.view(0.0, 0));
  writer.write(second.view(0.0125, 12));

  const std::vector<std::string> expected_files = {(out / "frames" / "frame_000000.h5").string(),
                                                   (out / "frames" / "frame_000012.h5").string()};
  EXPECT_EQ(writer.files(), expected_files);
  for (const auto& file : expected_files)
    EXPECT_TRUE(fs::is_regular_file(file)) << file;
  EXPECT_FALSE(any_tmp_file_under(out));

  expect_frame_equals(read_frame(expected_files[0]), first, 0.0);
  expect_frame_equals(read_frame(expected_files[1]), second, 0.0125);
}

TEST_F(IoTest, XdmfIndexListsEveryFrameWithItsPointCount) {
  const fs::path out = root_ / "run";
  const FrameArrays first(5, 0.25), second(5, 1.75);
  FrameWriter writer(out.string());
  writer.write(first.view(0.0, 0));
  writer.write(second.view(0.0125, 1));

  const fs::path xdmf_path = out / "frames.xdmf";
  ASSERT_TRUE(fs::is_regular_file(xdmf_path));
  const std::string xdmf = read_file(xdmf_path);
  EXPECT_NE(xdmf.find("CollectionType=\"Temporal\""), std::string::npos);
  EXPECT_NE(xdmf.find("frames/frame_000000.h5:/x"), std::string::npos);
  EXPECT_NE(xdmf.find("frames/frame_000001.h5:/x"), std::string::npos);
  EXPECT_NE(xdmf.find("frames/frame_000001.h5:/v"), std::string::npos);
  EXPECT_NE(xdmf.find("frames/frame_000001.h5:/mass"), std::string::npos);
  EXPECT_NE(xdmf.find("frames/frame_000001.h5:/material"), std::string::npos);
  EXPECT_EQ(count_occurrences(xdmf, "TopologyType=\"Polyvertex\" NumberOfElements=\"5\""), 2u);
  EXPECT_EQ(count_occurrences(xdmf, "Dimensions=\"5 3\""), 4u); // x and v, per frame
  EXPECT_NE(xdmf.find("<Time Value=\"0.0125\"/>"), std::string::npos);
  EXPECT_EQ(xdmf.rfind("</Xdmf>\n"), xdmf.size() - 8); // complete, not truncated
}

TEST_F(IoTest, XdmfCanBeTurnedOff) {
  const FrameArrays frame(2, 0.5);
  FrameWriter writer((root_ / "run").string(), /*write_xdmf=*/false);
  writer.write(frame.view(0.0, 0));
  EXPECT_TRUE(fs::is_regular_file(root_ / "run" / "frames" / "frame_000000.h5"));
  EXPECT_FALSE(fs::exists(root_ / "run" / "frames.xdmf"));
}

TEST_F(IoTest, OutDirThatIsARegularFileThrowsNamingIt) {
  const fs::path not_a_dir = root_ / "occupied";
  std::ofstream(not_a_dir) << "not a directory";
  const FrameArrays frame(3, 0.5);
  FrameWriter writer(not_a_dir.string());
  try {
    writer.write(frame.view(0.0, 0));
    FAIL() << "expected std::runtime_error";
  } catch (const std::runtime_error& error) {
    EXPECT_NE(std::string(error.what()).find(not_a_dir.string()), std::string::npos) << error.what();
  }
  EXPECT_TRUE(writer.files().empty());
  EXPECT_EQ(read_file(not_a_dir), "not a directory");
}

TEST_F(IoTest, FailedWriteLeavesEarlierFramesAndIndexIntact) {
  const fs::path out = root_ / "run";
  const FrameArrays good(4, 0.25), replacement(4, 9.0);
  FrameWriter writer(out.string());
  writer.write(good.view(0.5, 0));
  const std::string xdmf_before = read_file(out / "frames.xdmf");

  // A directory squatting on a temporary name makes H5Fcreate fail for that frame.
  const fs::path frames = out / "frames";
  fs::create_directory(frames / "frame_000001.h5.tmp");
  try {
    writer.write(replacement.view(1.0, 1));
    FAIL() << "expected std::runtime_error";
  } catch (const std::runtime_error& error) {
    EXPECT_NE(std::string(error.what()).find("frame_000001.h5.tmp"), std::string::npos) << error.what();
  }

  // Overwriting frame 0 fails the same way and must not touch the existing file.
  fs::create_directory(frames / "frame_000000.h5.tmp");
  EXPECT_THROW(writer.write(replacement.view(1.0, 0)), std::runtime_error);

  EXPECT_FALSE(fs::exists(frames / "frame_000001.h5"));
  EXPECT_EQ(writer.files(), std::vector<std::string>{(frames / "frame_000000.h5").string()});
  EXPECT_EQ(read_file(out / "frames.xdmf"), xdmf_before);
  expect_frame_equals(read_frame((frames / "frame_000000.h5").string()), good, 0.5);
}

TEST_F(IoTest, BadFrameInputIsRejectedBeforeAnyFileIsWritten) {
  FrameArrays frame(3, 0.5);
  FrameWriter writer((root_ / "run").string());
  FrameData missing_cov = frame.view(0.0, 0);
  missing_cov.cov = nullptr;
  EXPECT_THROW(writer.write(missing_cov), std::invalid_argument);
  EXPECT_THROW(writer.write(frame.view(0.0, -1)), std::invalid_argument);
  EXPECT_FALSE(fs::exists(root_ / "run"));
}

TEST_F(IoTest, EmptyFrameRoundTrips) {
  FrameWriter writer((root_ / "run").string());
  writer.write(FrameData{0, 2.0, 3, nullptr, nullptr, nullptr, nullptr, nullptr, nullptr, nullptr});
  const FrameRead read = read_frame(writer.files().at(0));
  EXPECT_EQ(read.time, 2.0);
  EXPECT_TRUE(read.x.empty());
  EXPECT_TRUE(read.material.empty());
}

TEST_F(IoTest, ReadingAMissingFrameThrowsNamingTheFile) {
  const std::string missing = (root_ / "frame_000042.h5").string();
  try {
    read_frame(missing);
    FAIL() << "expected std::runtime_error";
  } catch (const std::runtime_error& error) {
    EXPECT_NE(std::string(error.what()).find(missing), std::string::npos) << error.what();
  }
}

TEST_F(IoTest, MisshapenDatasetThrowsNamingFileAndDataset) {
  // Hand-made file whose x has 4 columns instead of 3.
  const std::string path = (root_ / "bad_frame.h5").string();
  const hid_t file = H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
  ASSERT_GE(file, 0);
  const double time = 1.0;
  const hid_t scalar = H5Screate(H5S_SCALAR);
  const hid_t attribute = H5Acreate2(file, "time", H5T_IEEE_F64LE, scalar, H5P_DEFAULT, H5P_DEFAULT);
  H5Awrite(attribute, H5T_NATIVE_DOUBLE, &time);
  const hsize_t dims[2] = {2, 4};
  const std::vector<double> values(8, 0.5);
  const hid_t space = H5Screate_simple(2, dims, nullptr);
  const hid_t dataset = H5Dcreate2(file, "x", H5T_IEEE_F64LE, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
  H5Dwrite(dataset, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, values.data());
  H5Dclose(dataset);
  H5Sclose(space);
  H5Aclose(attribute);
  H5Sclose(scalar);
  ASSERT_GE(H5Fclose(file), 0);

  try {
    read_frame(path);
    FAIL() << "expected std::runtime_error";
  } catch (const std::runtime_error& error) {
    const std::string message = error.what();
    EXPECT_NE(message.find(path), std::string::npos) << message;
    EXPECT_NE(message.find("'x'"), std::string::npos) << message;
  }
}

TEST_F(IoTest, PngHasSignatureHeaderAndPixelsThatRoundTrip) {
  const int width = 5, height = 3; // non-square, so a swapped width/height is caught
  std::vector<unsigned char> rgb(static_cast<std::size_t>(width * height * 3));
  for (std::size_t i = 0; i < rgb.size(); ++i)
    rgb[i] = static_cast<unsigned char>(i * 37 + 11);
  const fs::path path = root_ / "preview" / "image.png";
  write_png_rgb(path.string(), width, height, rgb);
  EXPECT_FALSE(fs::exists(path.string() + ".tmp"));

  const std::string png = read_file(path);
  const std::string signature = {'\x89', 'P', 'N', 'G', '\r', '\n', '\x1a', '\n'};
  ASSERT_GE(png.size(), 8u + 25u);
  ASSERT_EQ(png.substr(0, 8), signature);
  EXPECT_EQ(read_u32_big_endian(png, 8), 13u);
  EXPECT_EQ(png.substr(12, 4), "IHDR");
  EXPECT_EQ(read_u32_big_endian(png, 16), static_cast<std::uint32_t>(width));
  EXPECT_EQ(read_u32_big_endian(png, 20), static_cast<std::uint32_t>(height));
  EXPECT_EQ(png[24], 8); // bit depth
  EXPECT_EQ(png[25], 2); // truecolour RGB

  // Walk every chunk, checking CRCs and gathering the IDAT stream.
  std::string idat;
  std::vector<std::string> chunk_types;
  for (std::size_t offset = 8; offset < png.size();) {
    const std::uint32_t length = read_u32_big_endian(png, offset);
    const std::string type = png.substr(offset + 4, 4);
    ASSERT_LE(offset + 12 + length, png.size()) << "chunk " << type << " overruns the file";
    const auto* type_and_data = reinterpret_cast<const Bytef*>(png.data() + offset + 4);
    EXPECT_EQ(crc32(0L, type_and_data, 4 + length), read_u32_big_endian(png, offset + 8 + length))
        << "bad CRC in " << type;
    if (type == "IDAT") idat += png.substr(offset + 8, length);
    chunk_types.push_back(type);
    offset += 12 + length;
  }
  ASSERT_FALSE(chunk_types.empty());
  EXPECT_EQ(chunk_types.front(), "IHDR");
  EXPECT_EQ(chunk_types.back(), "IEND");

  const std::size_t row_bytes = static_cast<std::size_t>(width) * 3;
  std::vector<unsigned char> scanlines(static_cast<std::size_t>(height) * (1 + row_bytes));
  uLongf scanline_size = scanlines.size();
  ASSERT_EQ(uncompress(scanlines.data(), &scanline_size, reinterpret_cast<const Bytef*>(idat.data()), idat.size()),
            Z_OK);
  ASSERT_EQ(scanline_size, scanlines.size());
  std::vector<unsigned char> decoded;
  for (int row = 0; row < height; ++row) {
    const auto row_begin = scanlines.begin() + static_cast<std::ptrdiff_t>(row * (1 + row_bytes));
    EXPECT_EQ(*row_begin, 0) << "filter type of row " << row;
    decoded.insert(decoded.end(), row_begin + 1, row_begin + 1 + static_cast<std::ptrdiff_t>(row_bytes));
  }
  EXPECT_EQ(decoded, rgb);
}

TEST_F(IoTest, PngRejectsBadSizes) {
  const std::string path = (root_ / "bad.png").string();
  EXPECT_THROW(write_png_rgb(path, 0, 2, {}), std::invalid_argument);
  EXPECT_THROW(write_png_rgb(path, 2, -1, {}), std::invalid_argument);
  EXPECT_THROW(write_png_rgb(path, 2, 2, std::vector<unsigned char>(11)), std::invalid_argument);
  EXPECT_FALSE(fs::exists(path));
}

TEST_F(IoTest, SummaryJsonRoundTripsPrettyPrinted) {
  const nlohmann::json summary = {
      {"scene", "jelly_drop"},
      {"frames", 120},
      {"dt", 1.0 / 3.0},
      {"converged", true},
      {"residuals", {1e-3, 2.5e-7, 0.1}},
      {"timing", {{"total_s", 12.5}, {"solve_s", 9.75}}},
  };
  const fs::path path = root_ / "out" / "summary.json";
  write_json_atomically(path.string(), summary);
  EXPECT_FALSE(fs::exists(path.string() + ".tmp"));

  const std::string text = read_file(path);
  EXPECT_EQ(nlohmann::json::parse(text), summary);
  EXPECT_EQ(text, summary.dump(2) + "\n");

  // Rewriting replaces the file whole.
  write_json_atomically(path.string(), nlohmann::json{{"frames", 1}});
  EXPECT_EQ(nlohmann::json::parse(read_file(path)), (nlohmann::json{{"frames", 1}}));
}

// The splat preview draws a particle where it is, in its colour, over white.
TEST(SplatPreview, DrawsParticleAtItsProjectedPosition) {
  const double x[6] = {0.5, 1.0, 1.5, 1.5, 1.9, 0.5}; // two particles (x, y, z)
  double cov[18] = {};
  for (int p = 0; p < 2; ++p)
    for (int d = 0; d < 3; ++d)
      cov[9 * p + 4 * d] = 0.08 * 0.08;
  const float colour[6] = {1.0f, 0.0f, 0.0f, 0.0f, 0.0f, 1.0f};
  ipg::SplatInput in;
  in.count = 2;
  in.x = x;
  in.cov = cov;
  in.colour = colour;
  in.domain = 2.0;
  const int w = 64;
  const std::vector<unsigned char> img = ipg::render_splat_preview(in, w);
  ASSERT_EQ(img.size(), static_cast<std::size_t>(3 * w * w));
  auto pixel = [&](double px, double pz, int k) {
    const int col = static_cast<int>(px / 2.0 * w), row = static_cast<int>((2.0 - pz) / 2.0 * w);
    return img[3 * (row * w + col) + k];
  };
  EXPECT_GT(pixel(0.5, 1.5, 0), 200); // red particle: red stays,
  EXPECT_LT(pixel(0.5, 1.5, 1), 60);  // green and blue go
  EXPECT_GT(pixel(1.5, 0.5, 2), 200); // blue particle
  EXPECT_LT(pixel(1.5, 0.5, 0), 60);
  EXPECT_EQ(pixel(1.0, 1.0, 0), 255); // empty space is white
  EXPECT_EQ(pixel(1.0, 1.0, 2), 255);
}

namespace {
ipg::Checkpoint sample_checkpoint(int frame) {
  ipg::Checkpoint c;
  c.frame = frame;
  c.signature = "scene|explicit|dt 0.001";
  c.scalars = {{"time", 0.1 * frame}, {"dt", 1e-3}, {"steps", 100.0 * frame}};
  c.real_arrays["x"] = {0.5, -1.25, 3.0e-300, 7.0};
  c.real_arrays["empty"] = {};
  c.integer_arrays["id"] = {3, 0, 2, 1};
  return c;
}

void expect_equal(const ipg::Checkpoint& a, const ipg::Checkpoint& b) {
  EXPECT_EQ(a.frame, b.frame);
  EXPECT_EQ(a.signature, b.signature);
  EXPECT_EQ(a.scalars, b.scalars);
  EXPECT_EQ(a.real_arrays, b.real_arrays);
  EXPECT_EQ(a.integer_arrays, b.integer_arrays);
}
} // namespace

TEST_F(IoTest, CheckpointReadsBackBitForBit) {
  const ipg::Checkpoint written = sample_checkpoint(3);
  const std::string path = ipg::write_checkpoint(root_.string(), written);
  EXPECT_EQ(fs::path(path).filename(), "checkpoint_000003.h5");
  expect_equal(ipg::read_checkpoint(path), written);
  EXPECT_FALSE(fs::exists(path + ".tmp"));
}

TEST_F(IoTest, CheckpointFilesAreListedNewestFirstAndTemporariesIgnored) {
  for (int frame : {1, 12, 4})
    ipg::write_checkpoint(root_.string(), sample_checkpoint(frame));
  std::ofstream(root_ / "checkpoints" / "checkpoint_000020.h5.tmp") << "torn";
  std::ofstream(root_ / "checkpoints" / "notes.txt") << "x";
  const std::vector<std::string> files = ipg::checkpoint_files(root_.string());
  ASSERT_EQ(files.size(), 3u);
  EXPECT_EQ(fs::path(files[0]).filename(), "checkpoint_000012.h5");
  EXPECT_EQ(fs::path(files[2]).filename(), "checkpoint_000001.h5");
}

TEST_F(IoTest, TruncatedCheckpointIsRefusedNamingTheFile) {
  const std::string path = ipg::write_checkpoint(root_.string(), sample_checkpoint(2));
  fs::resize_file(path, fs::file_size(path) / 2);
  try {
    ipg::read_checkpoint(path);
    FAIL() << "a truncated checkpoint was read";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
  }
}

TEST_F(IoTest, CheckpointWithAFlippedValueFailsItsChecksum) {
  const ipg::Checkpoint written = sample_checkpoint(5);
  const std::string path = ipg::write_checkpoint(root_.string(), written);
  // Find the stored 7.0 (little-endian IEEE) and flip one bit of its mantissa: HDF5
  // still reads the file, only the checksum can tell.
  std::string bytes;
  {
    std::ifstream in(path, std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(in), {});
  }
  const double seven = 7.0;
  const std::string pattern(reinterpret_cast<const char*>(&seven), sizeof seven);
  const std::size_t at = bytes.find(pattern);
  ASSERT_NE(at, std::string::npos);
  bytes[at] ^= 1;
  std::ofstream(path, std::ios::binary | std::ios::trunc) << bytes;
  try {
    ipg::read_checkpoint(path);
    FAIL() << "a corrupted checkpoint was read";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("checksum"), std::string::npos) << e.what();
  }
  // The checksum covers every name and value: any single change moves it.
  ipg::Checkpoint changed = written;
  changed.real_arrays["x"][0] = std::nextafter(0.5, 1.0);
  EXPECT_NE(ipg::checkpoint_checksum(changed), ipg::checkpoint_checksum(written));
  changed = written;
  changed.scalars["dt"] = 2e-3;
  EXPECT_NE(ipg::checkpoint_checksum(changed), ipg::checkpoint_checksum(written));
}

TEST_F(IoTest, SameFrameIsTheSameBytes) {
  const std::vector<double> x = {1, 2, 3}, v = {0, 0, 0}, f = {1, 0, 0, 0, 1, 0, 0, 0, 1}, one = {1};
  const std::vector<int> material = {0};
  ipg::FrameData frame;
  frame.count = 1;
  frame.x = x.data();
  frame.v = v.data();
  frame.F = frame.cov = f.data();
  frame.mass = frame.volume = one.data();
  frame.material = material.data();
  auto bytes_of = [&](const fs::path& dir) {
    ipg::FrameWriter(dir.string(), false).write(frame);
    std::ifstream in(dir / "frames" / "frame_000000.h5", std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(in), {});
  };
  const std::string first = bytes_of(root_ / "a");
  sleep(1); // modification times, were they stored, would now differ
  EXPECT_EQ(first, bytes_of(root_ / "b"));
}

// 3DGS PLY reader and writer: bit-exact round trips in every format, layouts the
// reference trainer and other tools write, and a clear PlyError for every malformed or
// hostile file. Every file is made here, in a temporary directory.
#include <algorithm>
#include <cfloat>
#include <cmath>
#include <csignal>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <initializer_list>
#include <iterator>
#include <limits>
#include <random>
#include <string>
#include <tuple>
#include <vector>

#include <gtest/gtest.h>
#include <sys/resource.h>
#include <unistd.h>

#include "core/gaussian_ply.hpp"

namespace fs = std::filesystem;
using namespace ipg;

namespace {

// ---------------------------------------------------------------------------------
// Files and directories

class TempDir {
public:
  TempDir() {
    static int counter = 0;
    std::random_device entropy;
    path_ = fs::temp_directory_path() / ("ipg_ply_test_" + std::to_string(getpid()) + "_" +
                                         std::to_string(counter++) + "_" + std::to_string(entropy()));
    fs::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ignored;
    fs::remove_all(path_, ignored);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  std::string file(const std::string& name) const { return (path_ / name).string(); }
  const fs::path& path() const { return path_; }

private:
  fs::path path_;
};

void write_file(const std::string& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  ASSERT_TRUE(out.good()) << path;
}

std::string read_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

// The PlyError message of reading `path`; a test failure if there is none.
std::string read_error(const std::string& path) {
  try {
    (void)read_gaussian_ply(path);
  } catch (const PlyError& error) {
    return error.what();
  } catch (const std::exception& error) {
    ADD_FAILURE() << "not a PlyError: " << error.what();
    return "";
  }
  ADD_FAILURE() << "no error reading " << path;
  return "";
}

// Reading `path` fails with a message naming the file and containing every part.
void expect_read_error(const std::string& path, std::initializer_list<std::string> parts) {
  const std::string message = read_error(path);
  EXPECT_NE(message.find(path), std::string::npos) << "message does not name the file: " << message;
  for (const std::string& part : parts)
    EXPECT_NE(message.find(part), std::string::npos) << "'" << part << "' not in: " << message;
}

std::string write_error(const std::string& path, const GaussianModel& model, PlyFormat format) {
  try {
    write_gaussian_ply(path, model, format);
  } catch (const PlyError& error) {
    return error.what();
  } catch (const std::exception& error) {
    ADD_FAILURE() << "not a PlyError: " << error.what();
    return "";
  }
  ADD_FAILURE() << "no error writing " << path;
  return "";
}

// ---------------------------------------------------------------------------------
// Models

// The volatile works around GCC 12.2's SLP vectorizer, which at -O2 drops the rounding
// when two such conversions land in adjacent array elements.
double as_float(double v) {
  const volatile float rounded = static_cast<float>(v);
  return rounded;
}

// Float-representable values (the standard layout is float), with the awkward ones
// (signed zero, subnormal, extremes) in the first Gaussians.
GaussianModel make_model(std::size_t count, int sh_degree, bool normals, unsigned seed = 7) {
  GaussianModel model;
  model.sh_degree = sh_degree;
  model.resize(count, normals);
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> uniform(-3.0, 3.0);
  const auto value = [&]() { return as_float(uniform(rng)); };
  for (std::size_t g = 0; g < count; ++g) {
    model.position[g] = {value(), value(), value()};
    if (normals) model.normal[g] = {value(), value(), value()};
    model.f_dc[g] = {value(), value(), value()};
    model.opacity_logit[g] = value();
    model.log_scale[g] = {value(), value(), value()};
    model.rotation[g] = {as_float(0.5 + std::fabs(uniform(rng))), value(), value(), value()};
  }
  for (double& rest : model.f_rest)
    rest = value();
  if (count > 1) {
    model.position[0] = {-0.0, static_cast<double>(FLT_MIN),
                         static_cast<double>(std::numeric_limits<float>::denorm_min())};
    model.position[1] = {static_cast<double>(FLT_MAX), -static_cast<double>(FLT_MAX), as_float(1.0 / 3.0)};
    model.opacity_logit[0] = -0.0;
    model.rotation[1] = {0.0, 0.0, 0.0, as_float(1e-30)}; // tiny but usable
  }
  return model;
}

// A uchar "red" and a float "custom", as other tools add them.
void add_extras(GaussianModel& model) {
  model.extra_properties = {{"red", PlyScalarType::UInt8}, {"custom", PlyScalarType::Float32}};
  model.extra_values.resize(model.count * 2);
  for (std::size_t g = 0; g < model.count; ++g) {
    model.extra_values[2 * g] = static_cast<double>((g * 37) % 256);
    model.extra_values[2 * g + 1] = as_float(0.001 * static_cast<double>(g) - 1.7);
  }
}

std::uint64_t bits(double v) {
  std::uint64_t b;
  std::memcpy(&b, &v, sizeof(b));
  return b;
}

template <std::size_t N> std::vector<double> flat(const std::vector<std::array<double, N>>& values) {
  std::vector<double> out;
  for (const auto& a : values)
    out.insert(out.end(), a.begin(), a.end());
  return out;
}

void expect_bits_equal(const std::vector<double>& a, const std::vector<double>& b, const char* what) {
  ASSERT_EQ(a.size(), b.size()) << what;
  for (std::size_t i = 0; i < a.size(); ++i)
    if (bits(a[i]) != bits(b[i])) {
      ADD_FAILURE() << what << "[" << i << "]: " << a[i] << " vs " << b[i];
      return;
    }
}

// Every value bit for bit, the SH degree, and the extra properties (not the layout).
void expect_same_values(const GaussianModel& a, const GaussianModel& b) {
  ASSERT_EQ(a.count, b.count);
  EXPECT_EQ(a.sh_degree, b.sh_degree);
  expect_bits_equal(flat(a.position), flat(b.position), "position");
  expect_bits_equal(flat(a.normal), flat(b.normal), "normal");
  expect_bits_equal(flat(a.f_dc), flat(b.f_dc), "f_dc");
  expect_bits_equal(a.f_rest, b.f_rest, "f_rest");
  expect_bits_equal(a.opacity_logit, b.opacity_logit, "opacity_logit");
  expect_bits_equal(flat(a.log_scale), flat(b.log_scale), "log_scale");
  expect_bits_equal(flat(a.rotation), flat(b.rotation), "rotation");
  ASSERT_EQ(a.extra_properties.size(), b.extra_properties.size());
  for (std::size_t i = 0; i < a.extra_properties.size(); ++i) {
    EXPECT_EQ(a.extra_properties[i].name, b.extra_properties[i].name);
    EXPECT_EQ(a.extra_properties[i].type, b.extra_properties[i].type);
  }
  expect_bits_equal(a.extra_values, b.extra_values, "extra_values");
}

void expect_same_layout(const std::vector<PlyProperty>& a, const std::vector<PlyProperty>& b) {
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].name, b[i].name) << i;
    EXPECT_EQ(a[i].type, b[i].type) << a[i].name;
  }
}

std::vector<std::string> layout_names(const GaussianModel& model) {
  std::vector<std::string> names;
  for (const PlyProperty& p : model.layout)
    names.push_back(p.name);
  return names;
}

std::vector<std::string> standard_names(int sh_degree, bool normals) {
  std::vector<std::string> names = {"x", "y", "z"};
  if (normals) names.insert(names.end(), {"nx", "ny", "nz"});
  names.insert(names.end(), {"f_dc_0", "f_dc_1", "f_dc_2"});
  const int rest = 3 * ((sh_degree + 1) * (sh_degree + 1) - 1);
  for (int i = 0; i < rest; ++i)
    names.push_back("f_rest_" + std::to_string(i));
  names.insert(names.end(), {"opacity", "scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3"});
  return names;
}

// ---------------------------------------------------------------------------------
// Hand-built files, encoded independently of the writer

const char* format_name(PlyFormat format) {
  switch (format) {
  case PlyFormat::BinaryLittleEndian:
    return "binary_little_endian";
  case PlyFormat::BinaryBigEndian:
    return "binary_big_endian";
  case PlyFormat::Ascii:
    return "ascii";
  }
  return "?";
}

struct Prop {
  std::string type;
  std::string name;
};

// The minimal 3DGS vertex: 14 floats, 56 bytes a row.
const std::vector<Prop> kMinimalProps = {
    {"float", "x"},      {"float", "y"},       {"float", "z"},       {"float", "f_dc_0"},  {"float", "f_dc_1"},
    {"float", "f_dc_2"}, {"float", "opacity"}, {"float", "scale_0"}, {"float", "scale_1"}, {"float", "scale_2"},
    {"float", "rot_0"},  {"float", "rot_1"},   {"float", "rot_2"},   {"float", "rot_3"}};
constexpr std::size_t kMinimalRowBytes = 56;

std::vector<Prop> without(const std::vector<Prop>& props, const std::string& name) {
  std::vector<Prop> out;
  for (const Prop& p : props)
    if (p.name != name) out.push_back(p);
  return out;
}

std::vector<Prop> with(std::vector<Prop> props, std::initializer_list<Prop> more) {
  props.insert(props.end(), more);
  return props;
}

// Header in the writer's own spelling (so a rewrite can be compared byte for byte);
// `before` and `after` hold whole element blocks for other elements.
std::string make_header(PlyFormat format, std::size_t count, const std::vector<Prop>& props,
                        const std::string& before = "", const std::string& after = "") {
  std::string header = std::string("ply\nformat ") + format_name(format) + " 1.0\n" + before + "element vertex " +
                       std::to_string(count) + "\n";
  for (const Prop& p : props)
    header += "property " + p.type + " " + p.name + "\n";
  return header + after + "end_header\n";
}

class Body {
public:
  explicit Body(PlyFormat format) : format_(format) {}

  void value(const std::string& type, double v) {
    if (format_ == PlyFormat::Ascii) {
      char text[64];
      if (type == "float" || type == "float32")
        std::snprintf(text, sizeof(text), "%.9g", static_cast<double>(static_cast<float>(v)));
      else if (type == "double" || type == "float64")
        std::snprintf(text, sizeof(text), "%.17g", v);
      else
        std::snprintf(text, sizeof(text), "%lld", static_cast<long long>(v));
      token(text);
      return;
    }
    if (type == "char" || type == "int8") return put(static_cast<std::int8_t>(v));
    if (type == "uchar" || type == "uint8") return put(static_cast<std::uint8_t>(v));
    if (type == "short" || type == "int16") return put(static_cast<std::int16_t>(v));
    if (type == "ushort" || type == "uint16") return put(static_cast<std::uint16_t>(v));
    if (type == "int" || type == "int32") return put(static_cast<std::int32_t>(v));
    if (type == "uint" || type == "uint32") return put(static_cast<std::uint32_t>(v));
    if (type == "float" || type == "float32") return put(static_cast<float>(v));
    if (type == "double" || type == "float64") return put(v);
    ADD_FAILURE() << "test builder: unknown type " << type;
  }
  // An ASCII token as is.
  void token(const std::string& text) {
    if (!at_row_start_) bytes_ += ' ';
    bytes_ += text;
    at_row_start_ = false;
  }
  void end_row() {
    if (format_ == PlyFormat::Ascii) bytes_ += '\n';
    at_row_start_ = true;
  }
  const std::string& bytes() const { return bytes_; }

private:
  template <class T> void put(T v) {
    unsigned char raw[sizeof(T)];
    std::memcpy(raw, &v, sizeof(T));
    const bool host_big = __BYTE_ORDER__ == __ORDER_BIG_ENDIAN__;
    if ((format_ == PlyFormat::BinaryBigEndian) != host_big) std::reverse(raw, raw + sizeof(T));
    bytes_.append(reinterpret_cast<const char*>(raw), sizeof(T));
  }

  PlyFormat format_;
  std::string bytes_;
  bool at_row_start_ = true;
};

// The value hand-built files give property `name` of Gaussian g: distinct, exact in
// float, and a usable quaternion.
double sample_value(const std::string& name, std::size_t g) {
  if (name == "rot_0") return 1.0 + static_cast<double>(g);
  double hash = 0;
  for (char c : name)
    hash = hash * 1.25 + static_cast<double>(static_cast<unsigned char>(c) % 17);
  return as_float(std::fmod(hash * 0.37 + static_cast<double>(g) * 0.5, 7.0) - 3.0);
}

// sample_value made a small integer for integer types (non-negative for unsigned ones).
double sample_for(const Prop& p, std::size_t g) {
  const double v = sample_value(p.name, g);
  if (p.type == "float" || p.type == "float32" || p.type == "double" || p.type == "float64") return v;
  return p.type[0] == 'u' ? std::floor(std::fabs(v) * 10) : std::floor(v * 10);
}

void append_rows(Body& body, const std::vector<Prop>& props, std::size_t first, std::size_t count) {
  for (std::size_t g = first; g < first + count; ++g) {
    for (const Prop& p : props)
      body.value(p.type, sample_for(p, g));
    body.end_row();
  }
}

std::string minimal_file(PlyFormat format, std::size_t declared, std::size_t rows) {
  Body body(format);
  append_rows(body, kMinimalProps, 0, rows);
  return make_header(format, declared, kMinimalProps) + body.bytes();
}

constexpr PlyFormat kAllFormats[] = {PlyFormat::BinaryLittleEndian, PlyFormat::BinaryBigEndian, PlyFormat::Ascii};

// ---------------------------------------------------------------------------------
// Round trips

class RoundTrip : public ::testing::TestWithParam<std::tuple<PlyFormat, int, bool>> {};

TEST_P(RoundTrip, WriteReadWriteReadIsBitIdentical) {
  const auto [format, sh_degree, normals] = GetParam();
  TempDir dir;
  const GaussianModel original = make_model(57, sh_degree, normals);
  const std::string first = dir.file("first.ply");
  write_gaussian_ply(first, original, format);

  const GaussianModel loaded = read_gaussian_ply(first);
  expect_same_values(original, loaded);
  EXPECT_EQ(loaded.normal.empty(), !normals);
  EXPECT_EQ(layout_names(loaded), standard_names(sh_degree, normals));
  for (const PlyProperty& p : loaded.layout)
    EXPECT_EQ(p.type, PlyScalarType::Float32) << p.name;

  // The read model carries its layout; writing it repeats the file byte for byte.
  const std::string second = dir.file("second.ply");
  write_gaussian_ply(second, loaded, format);
  EXPECT_EQ(read_bytes(first), read_bytes(second));
  const GaussianModel reloaded = read_gaussian_ply(second);
  expect_same_values(loaded, reloaded);
  expect_same_layout(loaded.layout, reloaded.layout);
}

INSTANTIATE_TEST_SUITE_P(AllFormatsDegreesNormals, RoundTrip,
                         ::testing::Combine(::testing::ValuesIn(kAllFormats), ::testing::Values(0, 1, 2, 3),
                                            ::testing::Bool()),
                         [](const ::testing::TestParamInfo<RoundTrip::ParamType>& param_info) {
                           const PlyFormat format = std::get<0>(param_info.param);
                           const std::string name = format == PlyFormat::Ascii             ? "Ascii"
                                                    : format == PlyFormat::BinaryBigEndian ? "BigEndian"
                                                                                           : "LittleEndian";
                           return name + "_SH" + std::to_string(std::get<1>(param_info.param)) +
                                  (std::get<2>(param_info.param) ? "_Normals" : "_NoNormals");
                         });

TEST(RoundTripExtras, ExtraPropertiesAreCarriedThroughInEveryFormat) {
  TempDir dir;
  GaussianModel original = make_model(40, 1, true);
  add_extras(original);
  for (PlyFormat format : kAllFormats) {
    SCOPED_TRACE(format_name(format));
    const std::string path = dir.file(std::string("extras_") + format_name(format) + ".ply");
    write_gaussian_ply(path, original, format);
    const GaussianModel loaded = read_gaussian_ply(path);
    expect_same_values(original, loaded);
    ASSERT_EQ(loaded.extra_properties.size(), 2u);
    EXPECT_EQ(loaded.extra_properties[0].name, "red");
    EXPECT_EQ(loaded.extra_properties[0].type, PlyScalarType::UInt8);
    EXPECT_EQ(loaded.extra_properties[1].name, "custom");
    EXPECT_EQ(loaded.extra_properties[1].type, PlyScalarType::Float32);
    EXPECT_EQ(loaded.extra_values[2 * 13], 13.0 * 37.0 - 256.0); // (13 * 37) % 256
    // Extras follow the standard properties in the standard layout.
    std::vector<std::string> expected = standard_names(1, true);
    expected.insert(expected.end(), {"red", "custom"});
    EXPECT_EQ(layout_names(loaded), expected);

    const std::string again = path + ".again.ply";
    write_gaussian_ply(again, loaded, format);
    EXPECT_EQ(read_bytes(path), read_bytes(again));
  }
}

TEST(RoundTripExtras, NonFiniteExtraFloatsAreCarried) {
  TempDir dir;
  GaussianModel model = make_model(4, 0, false);
  model.extra_properties = {{"weird", PlyScalarType::Float32}, {"wide", PlyScalarType::Float64}};
  model.extra_values = {std::numeric_limits<double>::infinity(),
                        1e300,
                        -std::numeric_limits<double>::infinity(),
                        -1e-310,
                        std::numeric_limits<double>::quiet_NaN(),
                        0.1,
                        2.5,
                        -0.0};
  for (PlyFormat format : kAllFormats) {
    SCOPED_TRACE(format_name(format));
    const std::string path = dir.file(std::string("nonfinite_") + format_name(format) + ".ply");
    write_gaussian_ply(path, model, format);
    const GaussianModel loaded = read_gaussian_ply(path);
    ASSERT_EQ(loaded.extra_values.size(), 8u);
    EXPECT_EQ(loaded.extra_values[0], std::numeric_limits<double>::infinity());
    EXPECT_EQ(loaded.extra_values[1], 1e300);
    EXPECT_EQ(loaded.extra_values[2], -std::numeric_limits<double>::infinity());
    EXPECT_EQ(bits(loaded.extra_values[3]), bits(-1e-310));
    EXPECT_TRUE(std::isnan(loaded.extra_values[4]));
    EXPECT_EQ(loaded.extra_values[5], 0.1);
    EXPECT_EQ(bits(loaded.extra_values[7]), bits(-0.0));
  }
}

// Chunked, multi-threaded decoding over several chunks gives the same model.
TEST(RoundTripLarge, ManyChunksInEveryFormat) {
  TempDir dir;
  GaussianModel original = make_model(120000, 3, false, 11); // 236 bytes a row: about 28 MB, 4 chunks
  for (PlyFormat format : {PlyFormat::BinaryLittleEndian, PlyFormat::BinaryBigEndian}) {
    const std::string path = dir.file(std::string("large_") + format_name(format) + ".ply");
    write_gaussian_ply(path, original, format);
    EXPECT_EQ(fs::file_size(path), read_bytes(path).find("end_header\n") + 11 + 120000u * 236u);
    expect_same_values(original, read_gaussian_ply(path));
  }
  original = make_model(20000, 3, true, 12);
  const std::string path = dir.file("large_ascii.ply");
  write_gaussian_ply(path, original, PlyFormat::Ascii);
  expect_same_values(original, read_gaussian_ply(path));
}

// ---------------------------------------------------------------------------------
// Layouts other tools write

// Standard properties in a shuffled order with double, short and uchar types; values
// land in the right fields, and rewriting reproduces the file byte for byte.
TEST(ReadLayout, ShuffledOrderAndMixedTypes) {
  TempDir dir;
  const std::vector<Prop> props = {
      {"double", "rot_2"}, {"float", "f_dc_1"},   {"double", "opacity"}, {"double", "x"},
      {"float", "custom"}, {"float", "scale_0"},  {"float", "y"},        {"uchar", "red"},
      {"float", "rot_0"},  {"short", "z"},        {"float", "scale_2"},  {"float", "f_dc_0"},
      {"float", "rot_3"},  {"double", "scale_1"}, {"float", "f_dc_2"},   {"float", "rot_1"}};
  const std::size_t count = 9;
  for (PlyFormat format : kAllFormats) {
    SCOPED_TRACE(format_name(format));
    Body body(format);
    for (std::size_t g = 0; g < count; ++g) {
      for (const Prop& p : props) {
        double v = sample_value(p.name, g);
        if (p.type == "double") v += 1e-12; // not float-representable: must stay double
        if (p.name == "z") v = -1000.0 + static_cast<double>(g);
        if (p.name == "red") v = static_cast<double>(200 + g);
        body.value(p.type, v);
      }
      body.end_row();
    }
    const std::string path = dir.file(std::string("shuffled_") + format_name(format) + ".ply");
    write_file(path, make_header(format, count, props) + body.bytes());

    const GaussianModel model = read_gaussian_ply(path);
    ASSERT_EQ(model.count, count);
    EXPECT_EQ(model.sh_degree, 0);
    EXPECT_TRUE(model.normal.empty());
    for (std::size_t g = 0; g < count; ++g) {
      EXPECT_EQ(model.position[g][0], sample_value("x", g) + 1e-12);
      EXPECT_EQ(model.position[g][1], sample_value("y", g));
      EXPECT_EQ(model.position[g][2], -1000.0 + static_cast<double>(g));
      EXPECT_EQ(model.f_dc[g][0], sample_value("f_dc_0", g));
      EXPECT_EQ(model.f_dc[g][1], sample_value("f_dc_1", g));
      EXPECT_EQ(model.f_dc[g][2], sample_value("f_dc_2", g));
      EXPECT_EQ(model.opacity_logit[g], sample_value("opacity", g) + 1e-12);
      EXPECT_EQ(model.log_scale[g][0], sample_value("scale_0", g));
      EXPECT_EQ(model.log_scale[g][1], sample_value("scale_1", g) + 1e-12);
      EXPECT_EQ(model.log_scale[g][2], sample_value("scale_2", g));
      EXPECT_EQ(model.rotation[g][0], sample_value("rot_0", g));
      EXPECT_EQ(model.rotation[g][1], sample_value("rot_1", g));
      EXPECT_EQ(model.rotation[g][2], sample_value("rot_2", g) + 1e-12);
      EXPECT_EQ(model.rotation[g][3], sample_value("rot_3", g));
      EXPECT_EQ(model.extra_values[2 * g], sample_value("custom", g));
      EXPECT_EQ(model.extra_values[2 * g + 1], static_cast<double>(200 + g));
    }
    ASSERT_EQ(model.extra_properties.size(), 2u);
    EXPECT_EQ(model.extra_properties[0].name, "custom");
    EXPECT_EQ(model.extra_properties[1].name, "red");
    EXPECT_EQ(model.extra_properties[1].type, PlyScalarType::UInt8);
    ASSERT_EQ(model.layout.size(), props.size());
    EXPECT_EQ(model.layout[0].name, "rot_2");
    EXPECT_EQ(model.layout[0].type, PlyScalarType::Float64);
    EXPECT_EQ(model.layout[9].type, PlyScalarType::Int16);

    const std::string rewritten = path + ".rewritten.ply";
    write_gaussian_ply(rewritten, model, format);
    if (format != PlyFormat::Ascii) { // ASCII number spelling may differ; the values may not
      EXPECT_EQ(read_bytes(path), read_bytes(rewritten));
    }
    const GaussianModel reread = read_gaussian_ply(rewritten);
    expect_same_values(model, reread);
    expect_same_layout(model.layout, reread.layout);
  }
}

// The same content as little-endian, big-endian and ASCII reads identically.
TEST(ReadLayout, EndiannessVariantsReadIdentically) {
  TempDir dir;
  std::vector<Prop> props = kMinimalProps;
  for (int i = 0; i < 9; ++i)
    props.push_back({"float", "f_rest_" + std::to_string(i)});
  props.insert(props.end(), {{"double", "wide"}, {"int", "label"}, {"ushort", "id"}});
  std::vector<GaussianModel> models;
  std::vector<std::string> files;
  for (PlyFormat format : kAllFormats) {
    Body body(format);
    append_rows(body, props, 0, 33);
    const std::string path = dir.file(std::string("variant_") + format_name(format) + ".ply");
    files.push_back(make_header(format, 33, props) + body.bytes());
    write_file(path, files.back());
    models.push_back(read_gaussian_ply(path));
  }
  // The binary bodies really differ in byte order.
  EXPECT_NE(files[0], files[1]);
  EXPECT_EQ(files[0].size() - std::strlen("binary_little_endian"),
            files[1].size() - std::strlen("binary_big_endian"));
  for (std::size_t i = 1; i < models.size(); ++i) {
    expect_same_values(models[0], models[i]);
    expect_same_layout(models[0].layout, models[i].layout);
  }
  EXPECT_EQ(models[0].sh_degree, 1);
  EXPECT_EQ(models[0].rest(5, 0, 1), sample_value("f_rest_0", 5));
  EXPECT_EQ(models[0].rest(5, 2, 3), sample_value("f_rest_8", 5));
  EXPECT_EQ(models[0].position[32][0], sample_value("x", 32));
}

// Every type spelling, with its extreme values, as extra properties.
TEST(ReadLayout, AllScalarTypeSpellingsAndRanges) {
  TempDir dir;
  struct Case {
    std::string type;
    PlyScalarType expected;
    double low, high;
  };
  const std::vector<Case> cases = {
      {"char", PlyScalarType::Int8, -128, 127},
      {"int8", PlyScalarType::Int8, -128, 127},
      {"uchar", PlyScalarType::UInt8, 0, 255},
      {"uint8", PlyScalarType::UInt8, 0, 255},
      {"short", PlyScalarType::Int16, -32768, 32767},
      {"int16", PlyScalarType::Int16, -32768, 32767},
      {"ushort", PlyScalarType::UInt16, 0, 65535},
      {"uint16", PlyScalarType::UInt16, 0, 65535},
      {"int", PlyScalarType::Int32, -2147483648.0, 2147483647.0},
      {"int32", PlyScalarType::Int32, -2147483648.0, 2147483647.0},
      {"uint", PlyScalarType::UInt32, 0, 4294967295.0},
      {"uint32", PlyScalarType::UInt32, 0, 4294967295.0},
      {"float", PlyScalarType::Float32, -static_cast<double>(FLT_MAX), static_cast<double>(FLT_MAX)},
      {"float32", PlyScalarType::Float32, -static_cast<double>(FLT_MIN), static_cast<double>(FLT_MAX)},
      {"double", PlyScalarType::Float64, -DBL_MAX, DBL_MAX},
      {"float64", PlyScalarType::Float64, -DBL_MIN, 4.9e-324}};
  std::vector<Prop> props = kMinimalProps;
  for (std::size_t i = 0; i < cases.size(); ++i)
    props.push_back({cases[i].type, "e" + std::to_string(i)});
  for (PlyFormat format : kAllFormats) {
    SCOPED_TRACE(format_name(format));
    Body body(format);
    for (std::size_t g = 0; g < 2; ++g) {
      for (const Prop& p : kMinimalProps)
        body.value(p.type, sample_value(p.name, g));
      for (const Case& c : cases)
        body.value(c.type, g == 0 ? c.low : c.high);
      body.end_row();
    }
    const std::string path = dir.file(std::string("types_") + format_name(format) + ".ply");
    write_file(path, make_header(format, 2, props) + body.bytes());
    const GaussianModel model = read_gaussian_ply(path);
    ASSERT_EQ(model.extra_properties.size(), cases.size());
    for (std::size_t i = 0; i < cases.size(); ++i) {
      EXPECT_EQ(model.extra_properties[i].type, cases[i].expected) << cases[i].type;
      EXPECT_EQ(model.extra_values[i], cases[i].low) << cases[i].type;
      EXPECT_EQ(model.extra_values[cases.size() + i], cases[i].high) << cases[i].type;
    }
    // And they are written back in their own types.
    const std::string again = path + ".again.ply";
    write_gaussian_ply(again, model, format);
    expect_same_values(model, read_gaussian_ply(again));
  }
}

// Other elements, with scalar and list properties, before and after "vertex".
TEST(ReadLayout, SkipsOtherElementsBeforeAndAfterVertex) {
  TempDir dir;
  const std::string before = "element face 3\nproperty list uchar int vertex_indices\nproperty float quality\n";
  const std::string after = "element edge 2\nproperty int vertex1\nproperty double weight\nelement material 2\n"
                            "property list ushort float coefficients\nproperty list int char tags\n";
  for (PlyFormat format : kAllFormats) {
    SCOPED_TRACE(format_name(format));
    Body body(format);
    const std::vector<std::vector<double>> faces = {{0, 1, 2}, {}, {4, 5, 6, 7, 8}};
    for (const auto& face : faces) {
      body.value("uchar", static_cast<double>(face.size()));
      for (double index : face)
        body.value("int", index);
      body.value("float", 0.5);
      body.end_row();
    }
    append_rows(body, kMinimalProps, 0, 5);
    for (int edge = 0; edge < 2; ++edge) {
      body.value("int", edge);
      body.value("double", 1.5 * edge);
      body.end_row();
    }
    for (int material = 0; material < 2; ++material) {
      body.value("ushort", material == 0 ? 0 : 300);
      for (int i = 0; i < (material == 0 ? 0 : 300); ++i)
        body.value("float", 0.25 * i);
      body.value("int", 2);
      body.value("char", -1);
      body.value("char", 1);
      body.end_row();
    }
    const std::string path = dir.file(std::string("elements_") + format_name(format) + ".ply");
    write_file(path, make_header(format, 5, kMinimalProps, before, after) + body.bytes());
    const GaussianModel model = read_gaussian_ply(path);
    ASSERT_EQ(model.count, 5u);
    EXPECT_TRUE(model.extra_properties.empty());
    for (std::size_t g = 0; g < 5; ++g) {
      EXPECT_EQ(model.position[g][2], sample_value("z", g));
      EXPECT_EQ(model.rotation[g][3], sample_value("rot_3", g));
    }
  }
}

// Headers with very many elements and properties are handled (in linear time).
TEST(ReadLayout, ManyElementsAndExtraProperties) {
  TempDir dir;
  std::string before;
  for (int e = 0; e < 50000; ++e)
    before += "element empty" + std::to_string(e) + " 0\nproperty uchar v\n";
  std::vector<Prop> props = kMinimalProps;
  for (int i = 0; i < 20000; ++i)
    props.push_back({"uchar", "extra" + std::to_string(i)});
  Body body(PlyFormat::BinaryLittleEndian);
  append_rows(body, props, 0, 2);
  const std::string path = dir.file("many.ply");
  write_file(path, make_header(PlyFormat::BinaryLittleEndian, 2, props, before) + body.bytes());
  const GaussianModel model = read_gaussian_ply(path);
  ASSERT_EQ(model.extra_properties.size(), 20000u);
  EXPECT_EQ(model.extra_properties[19999].name, "extra19999");
  EXPECT_EQ(model.extra_values[20000 + 19999], sample_for({"uchar", "extra19999"}, 1));
  const std::string again = dir.file("many_again.ply");
  write_gaussian_ply(again, model);
  expect_same_values(model, read_gaussian_ply(again));
}

TEST(ReadLayout, CrLfLineEndingsCommentsAndObjInfo) {
  TempDir dir;
  for (PlyFormat format : kAllFormats) {
    SCOPED_TRACE(format_name(format));
    std::string header = std::string("ply\r\nformat ") + format_name(format) +
                         " 1.0\r\ncomment made by a Windows tool\r\nobj_info scanner 3\r\n"
                         "element vertex 3\r\n";
    for (const Prop& p : kMinimalProps)
      header += "property " + p.type + " " + p.name + "\r\n";
    header += "comment between properties and end\r\nend_header\r\n";
    Body body(format);
    append_rows(body, kMinimalProps, 0, 3);
    std::string data = body.bytes();
    if (format == PlyFormat::Ascii) {
      std::string crlf;
      for (char c : data)
        crlf += c == '\n' ? std::string("\r\n") : std::string(1, c);
      data = crlf + "\r\n\r\n"; // trailing blank lines are fine
    }
    const std::string path = dir.file(std::string("crlf_") + format_name(format) + ".ply");
    write_file(path, header + data);
    const GaussianModel model = read_gaussian_ply(path);
    ASSERT_EQ(model.count, 3u);
    EXPECT_EQ(model.position[2][0], sample_value("x", 2));
    EXPECT_EQ(model.rotation[2][0], sample_value("rot_0", 2));
  }
}

TEST(ReadLayout, AsciiLastLineWithoutNewlineAndPlusSigns) {
  TempDir dir;
  std::string file = make_header(PlyFormat::Ascii, 1, kMinimalProps) + "+1.5 -2 3e0 0 0 0 +0.5 -1 -1 -1 1 0 0 0";
  const std::string path = dir.file("no_newline.ply");
  write_file(path, file);
  const GaussianModel model = read_gaussian_ply(path);
  EXPECT_EQ(model.position[0][0], 1.5);
  EXPECT_EQ(model.position[0][2], 3.0);
  EXPECT_EQ(model.opacity_logit[0], 0.5);
}

// ---------------------------------------------------------------------------------
// Malformed and hostile files

class Reject : public ::testing::Test {
protected:
  std::string file_with(const std::string& name, const std::string& bytes) {
    const std::string path = dir.file(name);
    write_file(path, bytes);
    return path;
  }
  TempDir dir;
};

TEST_F(Reject, JpegIsNotAPlyFile) {
  const std::string jpeg("\xff\xd8\xff\xe0\x00\x10JFIF\x00\x01\x01\x00\x00\x01", 16);
  expect_read_error(file_with("photo.ply", jpeg), {"not a PLY file", "byte offset 0", "\\xff\\xd8"});
}

TEST_F(Reject, JsonIsNotAPlyFile) {
  expect_read_error(file_with("scene.ply", "{\"name\": \"scene\"}\n"), {"not a PLY file", "'{\"name\""});
}

TEST_F(Reject, EmptyAndTinyFiles) {
  expect_read_error(file_with("empty.ply", ""), {"not a PLY file", "empty"});
  expect_read_error(file_with("ply_only.ply", "ply"), {"not a PLY file"});
  expect_read_error(file_with("plyx.ply", "plyx\n"), {"not a PLY file"});
}

TEST_F(Reject, UnknownFormat) {
  const std::string file = "ply\nformat binary_middle_endian 1.0\nelement vertex 1\nend_header\n";
  expect_read_error(file_with("format.ply", file), {"header line 2", "unknown format 'binary_middle_endian'"});
}

TEST_F(Reject, UnsupportedVersionAndMalformedFormatLine) {
  expect_read_error(file_with("version.ply", "ply\nformat ascii 2.0\nend_header\n"),
                    {"header line 2", "unsupported PLY version '2.0'"});
  expect_read_error(file_with("short_format.ply", "ply\nformat ascii\nend_header\n"),
                    {"header line 2", "malformed format line"});
  expect_read_error(file_with("two_formats.ply", "ply\nformat ascii 1.0\nformat ascii 1.0\nend_header\n"),
                    {"header line 3", "second 'format' line"});
}

TEST_F(Reject, MissingFormatLine) {
  expect_read_error(file_with("no_format.ply", "ply\nelement vertex 1\nproperty float x\nend_header\n"),
                    {"header line 2", "'element' before the 'format' line"});
  expect_read_error(file_with("no_format_at_all.ply", "ply\ncomment nothing\nend_header\n"), {"no 'format' line"});
}

TEST_F(Reject, MalformedHeaderLines) {
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"element vertex", "malformed element line"},
      {"element vertex 3 extra", "malformed element line"},
      {"property float", "malformed property line"},
      {"property float x y", "malformed property line"},
      {"property half x", "unknown property type 'half'"},
      {"property list uchar", "malformed list property"},
      {"property list float int indices", "list count type 'float' is not an integer type"},
      {"property list uchar quad indices", "unknown list item type 'quad'"},
      {"bogus line here", "unknown keyword 'bogus'"},
      {"end_header please", "malformed end_header line"},
  };
  for (std::size_t i = 0; i < cases.size(); ++i) {
    SCOPED_TRACE(cases[i].first);
    // Line 5, inside a "face" element.
    const std::string file = "ply\nformat binary_little_endian 1.0\nelement face 0\nproperty uchar flags\n" +
                             cases[i].first + "\n" +
                             make_header(PlyFormat::BinaryLittleEndian, 1, kMinimalProps).substr(36);
    expect_read_error(file_with("header_" + std::to_string(i) + ".ply", file), {"header line 5", cases[i].second});
  }
}

TEST_F(Reject, PropertyBeforeElement) {
  expect_read_error(file_with("orphan.ply", "ply\nformat ascii 1.0\nproperty float x\nend_header\n"),
                    {"header line 3", "'property' before any 'element'"});
}

TEST_F(Reject, MissingEndHeader) {
  std::string file = make_header(PlyFormat::BinaryLittleEndian, 1, kMinimalProps);
  file.resize(file.size() - std::string("end_header\n").size());
  expect_read_error(file_with("no_end.ply", file), {"missing 'end_header'", "after header line 17"});
  // Binary garbage without newlines after the magic.
  expect_read_error(file_with("garbage.ply", "ply\n" + std::string(3u << 20, '\x01')),
                    {"header line 2", "longer than"});
}

TEST_F(Reject, NoVertexElement) {
  expect_read_error(
      file_with("faces_only.ply", "ply\nformat ascii 1.0\nelement face 0\nproperty uchar x\nend_header\n"),
      {"no 'vertex' element"});
}

TEST_F(Reject, MissingRequiredProperty) {
  for (const Prop& removed : kMinimalProps) {
    SCOPED_TRACE(removed.name);
    const std::vector<Prop> props = without(kMinimalProps, removed.name);
    Body body(PlyFormat::BinaryLittleEndian);
    append_rows(body, props, 0, 2);
    const std::string path = file_with("missing_" + removed.name + ".ply",
                                       make_header(PlyFormat::BinaryLittleEndian, 2, props) + body.bytes());
    expect_read_error(path,
                      {"element 'vertex'", "header line 3", "missing required property '" + removed.name + "'"});
  }
  const std::vector<Prop> positions_only = {{"float", "x"}, {"float", "y"}, {"float", "z"}};
  expect_read_error(file_with("positions_only.ply", make_header(PlyFormat::Ascii, 1, positions_only) + "1 2 3\n"),
                    {"missing required properties 'f_dc_0', 'f_dc_1', 'f_dc_2', 'opacity'", "'rot_3'"});
}

TEST_F(Reject, DuplicatePropertyAndElement) {
  const std::string file = make_header(PlyFormat::BinaryLittleEndian, 1, with(kMinimalProps, {{"double", "x"}}));
  expect_read_error(file_with("dup_x.ply", file),
                    {"header line 18", "element 'vertex'", "duplicate property 'x'"});
  const std::string two_vertex =
      make_header(PlyFormat::BinaryLittleEndian, 1, kMinimalProps, "element vertex 1\nproperty float x\n");
  expect_read_error(file_with("dup_vertex.ply", two_vertex), {"header line 5", "duplicate element 'vertex'"});
}

TEST_F(Reject, ZeroGaussians) {
  expect_read_error(file_with("zero.ply", make_header(PlyFormat::BinaryLittleEndian, 0, kMinimalProps)),
                    {"0 Gaussians", "element 'vertex'", "header line 3"});
  expect_read_error(file_with("zero_ascii.ply", make_header(PlyFormat::Ascii, 0, kMinimalProps)), {"0 Gaussians"});
}

TEST_F(Reject, NegativeAndNonIntegerCounts) {
  std::string file = make_header(PlyFormat::BinaryLittleEndian, 1, kMinimalProps);
  file.replace(file.find("vertex 1"), 8, "vertex -5");
  expect_read_error(file_with("negative.ply", file), {"header line 3", "negative count '-5'"});
  file.replace(file.find("vertex -5"), 9, "vertex 1e6");
  expect_read_error(file_with("exponent.ply", file),
                    {"header line 3", "count '1e6' is not a non-negative integer"});
  file.replace(file.find("vertex 1e6"), 10, "vertex 99999999999999999999999");
  expect_read_error(file_with("huge.ply", file), {"header line 3", "absurd count '99999999999999999999999'"});
}

// A header claiming 1e15 Gaussians is refused from the file size, before any allocation.
TEST_F(Reject, AbsurdCountIsRefusedBeforeAllocating) {
  for (PlyFormat format : kAllFormats) {
    SCOPED_TRACE(format_name(format));
    std::string file = minimal_file(format, 1, 1);
    file.replace(file.find("vertex 1\n"), 9, "vertex 1000000000000000\n");
    const std::string path = file_with(std::string("absurd_") + format_name(format) + ".ply", file);
    expect_read_error(
        path, {"element 'vertex'", "header line 3", "truncated body or absurd count", "1000000000000000 rows"});
  }
  // count * row size overflows 64 bits.
  std::string file = minimal_file(PlyFormat::BinaryLittleEndian, 1, 1);
  file.replace(file.find("vertex 1\n"), 9, "vertex 18446744073709551615\n");
  expect_read_error(file_with("overflow.ply", file), {"absurd count", "overflow"});
  // A face element before the vertex that claims more rows than the file can hold.
  const std::string faces = make_header(PlyFormat::BinaryLittleEndian, 1, kMinimalProps,
                                        "element face 4000000000000\nproperty list uchar int vertex_indices\n");
  expect_read_error(file_with("faces.ply", faces),
                    {"element 'face'", "header line 3", "truncated body or absurd count"});
}

TEST_F(Reject, TruncatedBinaryBody) {
  for (PlyFormat format : {PlyFormat::BinaryLittleEndian, PlyFormat::BinaryBigEndian}) {
    SCOPED_TRACE(format_name(format));
    std::string file = minimal_file(format, 10, 10);
    const std::size_t header_bytes = file.size() - 10 * kMinimalRowBytes;
    file.resize(file.size() - kMinimalRowBytes / 2);
    expect_read_error(file_with(std::string("truncated_") + format_name(format) + ".ply", file),
                      {"element 'vertex'", "truncated body", "from byte offset " + std::to_string(header_bytes),
                       "need 560 bytes", "only 532 bytes after the header"});
  }
}

TEST_F(Reject, TruncatedListElementAfterVertex) {
  const std::string after = "element face 2\nproperty list uchar int vertex_indices\n";
  Body body(PlyFormat::BinaryLittleEndian);
  append_rows(body, kMinimalProps, 0, 1);
  body.value("uchar", 3);
  for (int i = 0; i < 3; ++i)
    body.value("int", i);
  body.value("uchar", 200); // 800 bytes of indices that are not there
  body.value("int", 1);
  const std::string header = make_header(PlyFormat::BinaryLittleEndian, 1, kMinimalProps, "", after);
  const std::size_t list_offset = header.size() + kMinimalRowBytes + 13 + 1;
  expect_read_error(
      file_with("face_truncated.ply", header + body.bytes()),
      {"element 'face', row 1, property 'vertex_indices', byte offset " + std::to_string(list_offset),
       "truncated body"});
}

TEST_F(Reject, NegativeListCountInSkippedElement) {
  for (PlyFormat format : kAllFormats) {
    SCOPED_TRACE(format_name(format));
    Body body(format);
    body.value("int", -1);
    body.end_row();
    append_rows(body, kMinimalProps, 0, 1);
    const std::string header =
        make_header(format, 1, kMinimalProps, "element face 1\nproperty list int int vertex_indices\n");
    expect_read_error(
        file_with(std::string("negative_list_") + format_name(format) + ".ply", header + body.bytes()),
        {"element 'face', ", "row 0, property 'vertex_indices'", "negative list count -1"});
  }
}

TEST_F(Reject, ListPropertyInVertex) {
  std::string file = make_header(PlyFormat::BinaryLittleEndian, 1, kMinimalProps);
  file.insert(file.find("property"), "property list uchar float sh\n");
  expect_read_error(file_with("vertex_list.ply", file), {"header line 4", "element 'vertex'", "'sh' is a list",
                                                         "not supported in the vertex element"});
}

TEST_F(Reject, TrailingBytesMeanACountMismatch) {
  for (PlyFormat format : {PlyFormat::BinaryLittleEndian, PlyFormat::BinaryBigEndian}) {
    SCOPED_TRACE(format_name(format));
    std::string file = minimal_file(format, 2, 2);
    const std::size_t end_of_data = file.size();
    expect_read_error(
        file_with("trailing7.ply", file + "1234567"),
        {"byte offset " + std::to_string(end_of_data), "7 trailing bytes", "'vertex', 2 rows declared"});
    // One Gaussian more than declared.
    expect_read_error(file_with("one_more.ply", minimal_file(format, 2, 3)), {"56 trailing bytes"});
  }
}

TEST_F(Reject, TruncatedAsciiBody) {
  const std::string path = file_with("ascii_short.ply", minimal_file(PlyFormat::Ascii, 3, 2));
  expect_read_error(path, {"element 'vertex', end of file after line 20", "truncated body",
                           "after 2 of the declared 3 Gaussians"});
}

// Header lines 1-18; Gaussian 1 is on line 20.
TEST_F(Reject, AsciiWrongNumberOfValues) {
  for (int surplus : {-1, 1}) {
    SCOPED_TRACE(surplus);
    Body body(PlyFormat::Ascii);
    append_rows(body, kMinimalProps, 0, 1);
    for (const Prop& p : kMinimalProps)
      if (surplus > 0 || p.name != "rot_3") body.value(p.type, sample_value(p.name, 1));
    if (surplus > 0) body.token("42");
    body.end_row();
    append_rows(body, kMinimalProps, 2, 1);
    const std::string path =
        file_with("count.ply", make_header(PlyFormat::Ascii, 3, kMinimalProps) + body.bytes());
    if (surplus < 0)
      expect_read_error(path,
                        {"element 'vertex', line 20, Gaussian 1", "expected 14 values, found 13", "'rot_3'"});
    else
      expect_read_error(path, {"element 'vertex', line 20, Gaussian 1", "expected 14 values, found 15"});
  }
}

TEST_F(Reject, AsciiExtraLinesMeanACountMismatch) {
  const std::string path = file_with("ascii_extra.ply", minimal_file(PlyFormat::Ascii, 2, 3) + "\n\n");
  expect_read_error(path, {"line 21", "unexpected data after the last element", "2 rows declared"});
  // Blank trailing lines alone are fine.
  EXPECT_EQ(
      read_gaussian_ply(file_with("ascii_blank.ply", minimal_file(PlyFormat::Ascii, 2, 2) + "\n  \n\n")).count,
      2u);
}

TEST_F(Reject, AsciiNonNumericTokens) {
  const std::vector<std::string> bad = {"abc", "1.5x", "0x10", "--1", "1,5", "+"};
  for (std::size_t i = 0; i < bad.size(); ++i) {
    SCOPED_TRACE(bad[i]);
    Body body(PlyFormat::Ascii);
    append_rows(body, kMinimalProps, 0, 1);
    for (const Prop& p : kMinimalProps)
      p.name == "opacity" ? body.token(bad[i]) : body.value(p.type, sample_value(p.name, 1));
    body.end_row();
    const std::string path = file_with("token_" + std::to_string(i) + ".ply",
                                       make_header(PlyFormat::Ascii, 2, kMinimalProps) + body.bytes());
    expect_read_error(path, {"line 20, Gaussian 1, property 'opacity'", "'" + bad[i] + "' is not a number"});
  }
}

TEST_F(Reject, AsciiValuesOutOfRangeForTheirType) {
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"300", "'300' is out of range for uchar"},
      {"-1", "'-1' is out of range for uchar"},
      {"1.5", "'1.5' is not an integer in the range of uchar"}};
  const std::vector<Prop> props = with(kMinimalProps, {{"uchar", "red"}});
  for (std::size_t i = 0; i < cases.size(); ++i) {
    SCOPED_TRACE(cases[i].first);
    Body body(PlyFormat::Ascii);
    for (const Prop& p : kMinimalProps)
      body.value(p.type, sample_value(p.name, 0));
    body.token(cases[i].first);
    body.end_row();
    expect_read_error(
        file_with("range_" + std::to_string(i) + ".ply", make_header(PlyFormat::Ascii, 1, props) + body.bytes()),
        {"line 20, Gaussian 0, property 'red'", cases[i].second});
  }
  Body body(PlyFormat::Ascii);
  for (const Prop& p : kMinimalProps)
    p.name == "x" ? body.token("1e39") : body.value(p.type, sample_value(p.name, 0));
  body.end_row();
  expect_read_error(
      file_with("float_overflow.ply", make_header(PlyFormat::Ascii, 1, kMinimalProps) + body.bytes()),
      {"property 'x'", "'1e39' is out of range for float"});
}

// A float underflow rounds to zero like any rounding; it is not an error.
TEST_F(Reject, AsciiFloatUnderflowIsNotAnError) {
  Body body(PlyFormat::Ascii);
  for (const Prop& p : kMinimalProps)
    p.name == "x"   ? body.token("1e-60")
    : p.name == "y" ? body.token("-1e-400")
                    : body.value(p.type, sample_value(p.name, 0));
  body.end_row();
  const GaussianModel model = read_gaussian_ply(
      file_with("underflow.ply", make_header(PlyFormat::Ascii, 1, kMinimalProps) + body.bytes()));
  EXPECT_EQ(bits(model.position[0][0]), bits(0.0));
  EXPECT_EQ(bits(model.position[0][1]), bits(-0.0));
}

TEST_F(Reject, NonFiniteStandardValuesBinary) {
  const std::vector<std::pair<std::string, std::size_t>> properties = {
      {"x", 0}, {"f_dc_2", 20}, {"opacity", 24}, {"scale_1", 32}, {"rot_3", 52}};
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  for (PlyFormat format : {PlyFormat::BinaryLittleEndian, PlyFormat::BinaryBigEndian}) {
    for (const auto& [name, offset] : properties) {
      for (double bad : {nan, inf, -inf}) {
        SCOPED_TRACE(std::string(format_name(format)) + " " + name + " " + std::to_string(bad));
        Body body(format);
        for (std::size_t g = 0; g < 4; ++g) {
          for (const Prop& p : kMinimalProps)
            body.value(p.type, g == 2 && p.name == name ? bad : sample_value(p.name, g));
          body.end_row();
        }
        const std::string header = make_header(format, 4, kMinimalProps);
        const std::string path = file_with("nonfinite_" + name + ".ply", header + body.bytes());
        const std::size_t byte = header.size() + 2 * kMinimalRowBytes + offset;
        expect_read_error(
            path, {"element 'vertex', Gaussian 2, property '" + name + "', byte offset " + std::to_string(byte),
                   "not finite"});
      }
    }
  }
}

TEST_F(Reject, NonFiniteStandardValuesAscii) {
  for (const std::string token : {"nan", "inf", "-inf", "NaN", "infinity"}) {
    SCOPED_TRACE(token);
    Body body(PlyFormat::Ascii);
    append_rows(body, kMinimalProps, 0, 2);
    for (const Prop& p : kMinimalProps)
      p.name == "scale_2" ? body.token(token) : body.value(p.type, sample_value(p.name, 2));
    body.end_row();
    expect_read_error(file_with("nonfinite.ply", make_header(PlyFormat::Ascii, 3, kMinimalProps) + body.bytes()),
                      {"line 21, Gaussian 2, property 'scale_2'", "not finite"});
  }
}

TEST_F(Reject, NonFiniteInFRest) {
  std::vector<Prop> props = kMinimalProps;
  for (int i = 0; i < 24; ++i)
    props.push_back({"float", "f_rest_" + std::to_string(i)});
  Body body(PlyFormat::BinaryLittleEndian);
  for (const Prop& p : props)
    body.value(p.type, p.name == "f_rest_17" ? std::nan("") : sample_value(p.name, 0));
  expect_read_error(file_with("rest_nan.ply", make_header(PlyFormat::BinaryLittleEndian, 1, props) + body.bytes()),
                    {"Gaussian 0, property 'f_rest_17'", "not finite"});
}

TEST_F(Reject, ZeroOrUnnormalisableQuaternion) {
  const std::vector<Prop> double_rotation = {
      {"float", "x"},      {"float", "y"},       {"float", "z"},       {"float", "f_dc_0"},  {"float", "f_dc_1"},
      {"float", "f_dc_2"}, {"float", "opacity"}, {"float", "scale_0"}, {"float", "scale_1"}, {"float", "scale_2"},
      {"double", "rot_0"}, {"double", "rot_1"},  {"double", "rot_2"},  {"double", "rot_3"}};
  struct Case {
    double component;
    const char* label;
  };
  for (const Case& c : {Case{0.0, "zero"}, Case{1e-200, "underflowing norm"}, Case{1e200, "overflowing norm"}}) {
    for (PlyFormat format : kAllFormats) {
      SCOPED_TRACE(std::string(c.label) + " " + format_name(format));
      Body body(format);
      for (std::size_t g = 0; g < 3; ++g) {
        for (const Prop& p : double_rotation)
          body.value(p.type, g == 1 && p.name.rfind("rot_", 0) == 0 ? c.component : sample_value(p.name, g));
        body.end_row();
      }
      const std::string header = make_header(format, 3, double_rotation);
      const std::string where = format == PlyFormat::Ascii ? std::string("element 'vertex', line 20, Gaussian 1")
                                                           : "element 'vertex', Gaussian 1, byte offset " +
                                                                 std::to_string(header.size() + (40 + 32));
      expect_read_error(file_with("quaternion.ply", header + body.bytes()),
                        {where, "rotation quaternion", "cannot be normalised"});
    }
  }
}

TEST_F(Reject, WrongShCoefficientCounts) {
  std::vector<Prop> props = kMinimalProps;
  for (int i = 0; i < 10; ++i)
    props.push_back({"float", "f_rest_" + std::to_string(i)});
  expect_read_error(file_with("rest10.ply", make_header(PlyFormat::BinaryLittleEndian, 1, props)),
                    {"element 'vertex'", "10 f_rest_* properties", "0, 9, 24 or 45"});
  props = kMinimalProps;
  for (int i = 0; i < 9; ++i)
    props.push_back({"float", "f_rest_" + std::to_string(i == 8 ? 9 : i)});
  expect_read_error(file_with("rest_gap.ply", make_header(PlyFormat::BinaryLittleEndian, 1, props)),
                    {"f_rest_8 is missing", "f_rest_0..f_rest_8"});
  for (const std::string name : {"f_rest_01", "f_rest_x", "f_rest_", "f_rest_-1"}) {
    SCOPED_TRACE(name);
    expect_read_error(file_with("rest_name.ply", make_header(PlyFormat::BinaryLittleEndian, 1,
                                                             with(kMinimalProps, {{"float", name}}))),
                      {"property '" + name + "' is not of the form f_rest_<index>"});
  }
}

TEST_F(Reject, IncompleteNormals) {
  const std::string file =
      make_header(PlyFormat::BinaryLittleEndian, 1, with(kMinimalProps, {{"float", "nx"}, {"float", "ny"}}));
  expect_read_error(file_with("normals.ply", file), {"incomplete normals", "has 'nx' 'ny' but not 'nz'"});
}

TEST_F(Reject, ElementWithRowsButNoProperties) {
  const std::string file = make_header(PlyFormat::Ascii, 1, kMinimalProps, "element nothing 3\n");
  expect_read_error(file_with("nothing.ply", file), {"element 'nothing'", "3 rows but no properties"});
}

TEST_F(Reject, NotARegularFileOrMissing) {
  expect_read_error(dir.path().string(), {"not a regular file"});
  expect_read_error(dir.file("absent.ply"), {"no such file"});
}

// With several chunks decoded in parallel, the first bad Gaussian is the one named.
TEST_F(Reject, FirstBadGaussianIsNamedAcrossChunks) {
  const std::size_t count = 400000; // 56-byte rows: 22 MB, three chunks
  Body body(PlyFormat::BinaryLittleEndian);
  for (std::size_t g = 0; g < count; ++g) {
    const bool bad_opacity = g == 310001 || g == 399999;
    const bool bad_rotation = g == 350000;
    for (const Prop& p : kMinimalProps) {
      double v = p.name == "rot_0" ? 1.0 : 0.5;
      if (bad_opacity && p.name == "opacity") v = std::nan("");
      if (bad_rotation && p.name == "rot_0") v = 0.0;
      body.value(p.type, v);
    }
  }
  const std::string header = make_header(PlyFormat::BinaryLittleEndian, count, kMinimalProps);
  expect_read_error(file_with("chunks.ply", header + body.bytes()),
                    {"Gaussian 310001, property 'opacity', byte offset " +
                     std::to_string(header.size() + 310001 * kMinimalRowBytes + 24)});
}

// ---------------------------------------------------------------------------------
// find_model_ply

class FindModel : public ::testing::Test {
protected:
  void make_iteration(const std::string& name, bool with_ply = true) {
    const fs::path iteration = dir.path() / "out" / "point_cloud" / name;
    fs::create_directories(iteration);
    if (with_ply) write_file((iteration / "point_cloud.ply").string(), "ply\n");
  }
  std::string out() const { return dir.file("out"); }
  std::string expected(const std::string& name) const {
    return (dir.path() / "out" / "point_cloud" / name / "point_cloud.ply").string();
  }
  std::string lookup_error(const std::string& path) {
    try {
      (void)find_model_ply(path);
    } catch (const PlyError& error) {
      return error.what();
    }
    ADD_FAILURE() << "no error for " << path;
    return "";
  }
  TempDir dir;
};

TEST_F(FindModel, PlyFileIsReturnedAsIs) {
  const std::string path = dir.file("model.ply");
  write_file(path, "ply\n");
  EXPECT_EQ(find_model_ply(path), path);
  const std::string upper = dir.file("MODEL.PLY");
  write_file(upper, "ply\n");
  EXPECT_EQ(find_model_ply(upper), upper);
}

TEST_F(FindModel, NonPlyFileIsRefused) {
  const std::string path = dir.file("model.json");
  write_file(path, "{}");
  const std::string message = lookup_error(path);
  EXPECT_NE(message.find(path), std::string::npos) << message;
  EXPECT_NE(message.find("not a .ply file"), std::string::npos) << message;
}

TEST_F(FindModel, PicksTheLargestIterationNumerically) {
  make_iteration("iteration_7000");
  make_iteration("iteration_30000");
  make_iteration("iteration_9999"); // lexicographically largest
  EXPECT_EQ(find_model_ply(out()), expected("iteration_30000"));
}

TEST_F(FindModel, SkipsIterationsWithoutAPly) {
  make_iteration("iteration_9999");
  make_iteration("iteration_10000", false);
  make_iteration("iteration_7000");
  EXPECT_EQ(find_model_ply(out()), expected("iteration_9999"));
}

TEST_F(FindModel, IgnoresOtherEntriesAndHandlesHugeNumbers) {
  make_iteration("iteration_99999999999999999999999");
  make_iteration("iteration_100000000000000000000000");
  make_iteration("iteration_abc");
  make_iteration("iteration_");
  make_iteration("iter_500000000000000000000000000");
  write_file((dir.path() / "out" / "point_cloud" / "iteration_900000000000000000000000000").string(), "a file");
  EXPECT_EQ(find_model_ply(out()), expected("iteration_100000000000000000000000"));
}

TEST_F(FindModel, SaysWhatIsMissing) {
  const std::string missing = lookup_error(dir.file("absent"));
  EXPECT_NE(missing.find("no such file or directory"), std::string::npos) << missing;

  fs::create_directories(dir.path() / "out");
  const std::string no_point_cloud = lookup_error(out());
  EXPECT_NE(no_point_cloud.find(out()), std::string::npos) << no_point_cloud;
  EXPECT_NE(no_point_cloud.find("no 'point_cloud' directory"), std::string::npos) << no_point_cloud;

  fs::create_directories(dir.path() / "out" / "point_cloud");
  const std::string no_iteration = lookup_error(out());
  EXPECT_NE(no_iteration.find("no iteration_<N> directory"), std::string::npos) << no_iteration;

  make_iteration("iteration_7000", false);
  make_iteration("iteration_30000", false);
  const std::string no_ply = lookup_error(out());
  EXPECT_NE(no_ply.find("no point_cloud.ply in any of"), std::string::npos) << no_ply;
  EXPECT_NE(no_ply.find("iteration_30000, iteration_7000"), std::string::npos) << no_ply;
}

// ---------------------------------------------------------------------------------
// Writing

class Write : public ::testing::Test {
protected:
  void expect_no_files(const std::string& path) {
    EXPECT_FALSE(fs::exists(path)) << path;
    EXPECT_FALSE(fs::exists(path + ".tmp")) << path << ".tmp";
  }
  TempDir dir;
};

TEST_F(Write, BinaryFileHasExactlyHeaderAndRows) {
  GaussianModel model = make_model(10, 2, true);
  add_extras(model);
  const std::string path = dir.file("exact.ply");
  write_gaussian_ply(path, model);
  const std::string bytes = read_bytes(path);
  std::string expected_header = "ply\nformat binary_little_endian 1.0\nelement vertex 10\n";
  for (const std::string& name : standard_names(2, true))
    expected_header += "property float " + name + "\n";
  expected_header += "property uchar red\nproperty float custom\nend_header\n";
  ASSERT_EQ(bytes.substr(0, expected_header.size()), expected_header);
  EXPECT_EQ(bytes.size(), expected_header.size() + 10 * ((6 + 3 + 24 + 1 + 7) * 4 + 1 + 4));
  EXPECT_FALSE(fs::exists(path + ".tmp"));
}

TEST_F(Write, OverwritesAnExistingFileCompletely) {
  const std::string path = dir.file("model.ply");
  write_gaussian_ply(path, make_model(500, 3, false));
  const GaussianModel smaller = make_model(3, 0, false, 99);
  write_gaussian_ply(path, smaller);
  expect_same_values(smaller, read_gaussian_ply(path));
}

TEST_F(Write, UnwritableDirectoryThrowsAndLeavesNoFile) {
  const GaussianModel model = make_model(5, 0, false);
  const std::string in_missing_dir = dir.file("no_such_dir/model.ply");
  const std::string message = write_error(in_missing_dir, model, PlyFormat::BinaryLittleEndian);
  EXPECT_NE(message.find(in_missing_dir), std::string::npos) << message;
  EXPECT_NE(message.find("cannot open for writing"), std::string::npos) << message;
  expect_no_files(in_missing_dir);

  // A parent that is a regular file fails even for root, who ignores permissions.
  write_file(dir.file("plain_file"), "x");
  const std::string under_file = dir.file("plain_file/model.ply");
  EXPECT_NE(write_error(under_file, model, PlyFormat::Ascii).find("Not a directory"), std::string::npos);
  expect_no_files(under_file);

  if (geteuid() != 0) { // root may write into a read-only directory
    const fs::path locked = dir.path() / "locked";
    fs::create_directories(locked);
    fs::permissions(locked, fs::perms::owner_read | fs::perms::owner_exec);
    const std::string in_locked = (locked / "model.ply").string();
    EXPECT_NE(write_error(in_locked, model, PlyFormat::BinaryLittleEndian).find("Permission denied"),
              std::string::npos);
    expect_no_files(in_locked);
    fs::permissions(locked, fs::perms::owner_all);
  }
}

TEST_F(Write, FailedRenameRemovesTheTemporary) {
  const std::string target = dir.file("a_directory");
  fs::create_directories(fs::path(target) / "keep");
  const std::string message = write_error(target, make_model(5, 0, false), PlyFormat::BinaryLittleEndian);
  EXPECT_NE(message.find("cannot rename"), std::string::npos) << message;
  EXPECT_FALSE(fs::exists(target + ".tmp"));
  EXPECT_TRUE(fs::is_directory(fs::path(target) / "keep"));
}

// A full disk, simulated with a file size limit: the write fails, the temporary goes,
// and the previous file at the path is untouched.
TEST_F(Write, DiskFullThrowsAndKeepsThePreviousFile) {
  const std::string path = dir.file("model.ply");
  write_gaussian_ply(path, make_model(3, 0, false));
  const std::string previous = read_bytes(path);

  struct LimitGuard {
    rlimit saved{};
    void (*saved_handler)(int) = nullptr;
    LimitGuard() {
      getrlimit(RLIMIT_FSIZE, &saved);
      saved_handler = std::signal(SIGXFSZ, SIG_IGN); // so write() fails with EFBIG instead
      rlimit limited = saved;
      limited.rlim_cur = 64 * 1024;
      setrlimit(RLIMIT_FSIZE, &limited);
    }
    ~LimitGuard() {
      setrlimit(RLIMIT_FSIZE, &saved);
      std::signal(SIGXFSZ, saved_handler);
    }
  };
  const GaussianModel big = make_model(5000, 3, false); // about 1.2 MB
  for (PlyFormat format : kAllFormats) {
    SCOPED_TRACE(format_name(format));
    std::string message;
    {
      LimitGuard limit;
      message = write_error(path, big, format);
    }
    EXPECT_NE(message.find(path + ".tmp"), std::string::npos) << message;
    EXPECT_NE(message.find("failed"), std::string::npos) << message;
    EXPECT_FALSE(fs::exists(path + ".tmp"));
    EXPECT_EQ(read_bytes(path), previous);
  }
}

struct Mutation {
  const char* label;
  void (*apply)(GaussianModel&);
  const char* expected;
};

const Mutation kInvalidModels[] = {
    {"position size", [](GaussianModel& m) { m.position.pop_back(); },
     "position has 11 entries but count 12 needs 12"},
    {"f_rest size", [](GaussianModel& m) { m.f_rest.resize(5); }, "f_rest (sh_degree 1) has 5 entries"},
    {"sh_degree", [](GaussianModel& m) { m.sh_degree = 4; }, "sh_degree 4 is outside 0..3"},
    {"normal size", [](GaussianModel& m) { m.normal.resize(3); }, "normal has 3 entries"},
    {"rotation size", [](GaussianModel& m) { m.rotation.resize(13); }, "rotation has 13 entries"},
    {"extra size", [](GaussianModel& m) { m.extra_values.pop_back(); }, "extra_values has 23 entries"},
    {"count 0", [](GaussianModel& m) { m.resize(0, false); }, "0 Gaussians"},
    {"extra name", [](GaussianModel& m) { m.extra_properties[0].name = "my red"; },
     "extra property name 'my red'"},
    {"extra standard", [](GaussianModel& m) { m.extra_properties[1].name = "opacity"; },
     "'opacity' has a standard"},
    {"extra rest", [](GaussianModel& m) { m.extra_properties[1].name = "f_rest_x"; }, "'f_rest_x' has a standard"},
    {"extra duplicate", [](GaussianModel& m) { m.extra_properties[1].name = "red"; },
     "duplicate extra property 'red'"},
    {"layout short", [](GaussianModel& m) { m.layout.pop_back(); },
     "layout has 24 properties but the model's fields need 25"},
    {"layout duplicate", [](GaussianModel& m) { m.layout[1].name = "x"; }, "layout property 'x' appears twice"},
    {"layout unknown", [](GaussianModel& m) { m.layout[0].name = "w"; }, "'w' is neither standard nor an extra"},
    {"layout normals",
     [](GaussianModel& m) {
       m.layout.push_back({"nx", PlyScalarType::Float32});
     },
     "no normals"},
    {"layout rest", [](GaussianModel& m) { m.layout[3].name = "f_rest_30"; }, "'f_rest_30' is beyond sh_degree 1"},
    {"layout extra type", [](GaussianModel& m) { m.layout.back().type = PlyScalarType::Float64; },
     "has type double but extra_properties says float"},
    {"NaN opacity", [](GaussianModel& m) { m.opacity_logit[3] = std::nan(""); },
     "Gaussian 3, property 'opacity': value nan cannot be written as float"},
    {"infinite position", [](GaussianModel& m) { m.position[11][2] = HUGE_VAL; }, "Gaussian 11, property 'z'"},
    {"float overflow", [](GaussianModel& m) { m.log_scale[2][1] = 1e300; }, "Gaussian 2, property 'scale_1'"},
    {"zero quaternion",
     [](GaussianModel& m) {
       m.rotation[4] = {0, 0, 0, 0};
     },
     "Gaussian 4: rotation quaternion"},
    {"quaternion zero in float",
     [](GaussianModel& m) {
       m.rotation[5] = {1e-50, 0, 0, 0};
     },
     "Gaussian 5: rotation"},
    {"uchar too big", [](GaussianModel& m) { m.extra_values[2 * 7] = 300; },
     "Gaussian 7, property 'red': value 300 cannot be written as uchar"},
    {"uchar fraction", [](GaussianModel& m) { m.extra_values[2 * 8] = 1.5; }, "property 'red': value 1.5"},
};

// Layout tests run on a model as read (with layout); the rest on one built in code.
TEST_F(Write, RefusesInconsistentOrUnreadableModels) {
  GaussianModel base = make_model(12, 1, false);
  add_extras(base);
  const std::string with_layout_path = dir.file("with_layout.ply");
  write_gaussian_ply(with_layout_path, base);
  const GaussianModel read_back = read_gaussian_ply(with_layout_path);
  for (const Mutation& mutation : kInvalidModels) {
    for (PlyFormat format : kAllFormats) {
      SCOPED_TRACE(std::string(mutation.label) + " " + format_name(format));
      GaussianModel model = std::string(mutation.label).rfind("layout", 0) == 0 ? read_back : base;
      mutation.apply(model);
      const std::string path = dir.file("invalid.ply");
      const std::string message = write_error(path, model, format);
      EXPECT_NE(message.find(path), std::string::npos) << message;
      EXPECT_NE(message.find(mutation.expected), std::string::npos) << message;
      expect_no_files(path);
    }
  }
}

TEST_F(Write, ExtraValuesMayUseTheirTypesFullRange) {
  GaussianModel model = make_model(2, 0, false);
  model.extra_properties = {{"a", PlyScalarType::Int8}, {"b", PlyScalarType::UInt32}, {"c", PlyScalarType::Int32}};
  model.extra_values = {-128, 4294967295.0, -2147483648.0, 127, 0, 2147483647.0};
  for (PlyFormat format : kAllFormats) {
    const std::string path = dir.file("ranges.ply");
    write_gaussian_ply(path, model, format);
    expect_same_values(model, read_gaussian_ply(path));
  }
}

} // namespace

#include "core/gaussian_ply.hpp"

#include <algorithm>
#include <array>
#include <atomic>
#include <cctype>
#include <cerrno>
#include <cfloat>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <limits>
#include <memory>
#include <new>
#include <optional>
#include <string_view>
#include <system_error>
#include <unordered_map>
#include <unordered_set>
#include <utility>
#include <vector>

#include <sys/mman.h> // madvise
#include <unistd.h>   // fsync

namespace ipg {

namespace {

// Asks for transparent huge pages under a large new array (a hint; failure is
// harmless). First touching 4 KiB pages dominates loading a big model, in virtual
// machines most of all: measured about 2x faster here.
void advise_huge_pages(const void* data, std::size_t bytes) {
#ifdef MADV_HUGEPAGE
  constexpr std::uintptr_t huge_page = std::uintptr_t(2) << 20;
  const auto address = reinterpret_cast<std::uintptr_t>(data);
  const std::uintptr_t begin = (address + huge_page - 1) & ~(huge_page - 1);
  const std::uintptr_t end = (address + bytes) & ~(huge_page - 1);
  if (end > begin) (void)madvise(reinterpret_cast<void*>(begin), end - begin, MADV_HUGEPAGE);
#else
  (void)data;
  (void)bytes;
#endif
}

template <class T> void resize_array(std::vector<T>& values, std::size_t n) {
  constexpr std::size_t worthwhile_bytes = std::size_t(8) << 20;
  if (n > values.capacity() && n <= values.max_size() && n * sizeof(T) >= worthwhile_bytes) {
    values.reserve(n); // allocates without touching the pages
    advise_huge_pages(values.data(), n * sizeof(T));
  }
  values.resize(n);
}

} // namespace

void GaussianModel::copy_gaussian(const GaussianModel& source, std::size_t from, std::size_t to) {
  const std::size_t rest = source.rest_per_gaussian(), extra = source.extra_properties.size();
  position[to] = source.position[from];
  if (!source.normal.empty()) normal[to] = source.normal[from];
  f_dc[to] = source.f_dc[from];
  std::copy_n(source.f_rest.begin() + from * rest, rest, f_rest.begin() + to * rest);
  opacity_logit[to] = source.opacity_logit[from];
  log_scale[to] = source.log_scale[from];
  rotation[to] = source.rotation[from];
  std::copy_n(source.extra_values.begin() + from * extra, extra, extra_values.begin() + to * extra);
}

void GaussianModel::resize(std::size_t n, bool with_normals) {
  count = n;
  resize_array(position, n);
  resize_array(normal, with_normals ? n : 0);
  resize_array(f_dc, n);
  resize_array(f_rest, n * static_cast<std::size_t>(rest_per_gaussian()));
  resize_array(opacity_logit, n);
  resize_array(log_scale, n);
  resize_array(rotation, n);
  resize_array(extra_values, n * extra_properties.size());
}

std::size_t ply_scalar_size(PlyScalarType type) {
  switch (type) {
  case PlyScalarType::Int8:
  case PlyScalarType::UInt8:
    return 1;
  case PlyScalarType::Int16:
  case PlyScalarType::UInt16:
    return 2;
  case PlyScalarType::Int32:
  case PlyScalarType::UInt32:
  case PlyScalarType::Float32:
    return 4;
  case PlyScalarType::Float64:
    return 8;
  }
  return 0;
}

const char* ply_scalar_name(PlyScalarType type) {
  switch (type) {
  case PlyScalarType::Int8:
    return "char";
  case PlyScalarType::UInt8:
    return "uchar";
  case PlyScalarType::Int16:
    return "short";
  case PlyScalarType::UInt16:
    return "ushort";
  case PlyScalarType::Int32:
    return "int";
  case PlyScalarType::UInt32:
    return "uint";
  case PlyScalarType::Float32:
    return "float";
  case PlyScalarType::Float64:
    return "double";
  }
  return "?";
}

namespace {

namespace fs = std::filesystem;

// Arrays of std::array<double, N> are addressed as flat doubles (base + g * N + c).
static_assert(sizeof(std::array<double, 3>) == 3 * sizeof(double));
static_assert(sizeof(std::array<double, 4>) == 4 * sizeof(double));

constexpr bool kHostBigEndian = __BYTE_ORDER__ == __ORDER_BIG_ENDIAN__;
// Body bytes decoded or encoded per step: large enough to amortise fread/fwrite and the
// OpenMP fork, small enough to stay cache- and memory-friendly.
constexpr std::size_t kChunkBytes = std::size_t(8) << 20;
constexpr std::size_t kMaxHeaderLineBytes = std::size_t(1) << 20;
constexpr std::size_t kMaxAsciiLineBytes = std::size_t(4) << 20;
constexpr std::size_t kNoRow = std::numeric_limits<std::size_t>::max();

// ---------------------------------------------------------------------------------
// Errors

[[noreturn]] void fail(const std::string& path, const std::string& where, const std::string& problem) {
  throw PlyError("PLY file '" + path + "': " + where + ": " + problem);
}

// A token from the file, shortened and with unprintable bytes escaped, for a message.
std::string shown(std::string_view text, std::size_t max_chars = 40) {
  std::string out = "'";
  for (std::size_t i = 0; i < text.size() && i < max_chars; ++i) {
    const auto c = static_cast<unsigned char>(text[i]);
    if (c >= 0x20 && c < 0x7f) {
      out += static_cast<char>(c);
    } else {
      static const char* hex = "0123456789abcdef";
      out += "\\x";
      out += hex[c >> 4];
      out += hex[c & 15];
    }
  }
  if (text.size() > max_chars) out += "...";
  return out + "'";
}

std::string number_text(double value) {
  char buffer[64];
  const auto result = std::to_chars(buffer, buffer + sizeof(buffer), value);
  return std::string(buffer, result.ptr);
}

// ---------------------------------------------------------------------------------
// Scalar types and binary conversion

struct TypeSpelling {
  std::string_view name;
  PlyScalarType type;
};
constexpr TypeSpelling kTypeSpellings[] = {
    {"char", PlyScalarType::Int8},      {"int8", PlyScalarType::Int8},       {"uchar", PlyScalarType::UInt8},
    {"uint8", PlyScalarType::UInt8},    {"short", PlyScalarType::Int16},     {"int16", PlyScalarType::Int16},
    {"ushort", PlyScalarType::UInt16},  {"uint16", PlyScalarType::UInt16},   {"int", PlyScalarType::Int32},
    {"int32", PlyScalarType::Int32},    {"uint", PlyScalarType::UInt32},     {"uint32", PlyScalarType::UInt32},
    {"float", PlyScalarType::Float32},  {"float32", PlyScalarType::Float32}, {"double", PlyScalarType::Float64},
    {"float64", PlyScalarType::Float64}};

std::optional<PlyScalarType> parse_scalar_type(std::string_view name) {
  for (const TypeSpelling& spelling : kTypeSpellings)
    if (spelling.name == name) return spelling.type;
  return std::nullopt;
}

bool is_integer_type(PlyScalarType type) {
  return type != PlyScalarType::Float32 && type != PlyScalarType::Float64;
}

template <std::size_t Bytes> struct UnsignedOfSize;
template <> struct UnsignedOfSize<1> { using type = std::uint8_t; };
template <> struct UnsignedOfSize<2> { using type = std::uint16_t; };
template <> struct UnsignedOfSize<4> { using type = std::uint32_t; };
template <> struct UnsignedOfSize<8> { using type = std::uint64_t; };

inline std::uint8_t byte_swap(std::uint8_t v) {
  return v;
}
inline std::uint16_t byte_swap(std::uint16_t v) {
  return __builtin_bswap16(v);
}
inline std::uint32_t byte_swap(std::uint32_t v) {
  return __builtin_bswap32(v);
}
inline std::uint64_t byte_swap(std::uint64_t v) {
  return __builtin_bswap64(v);
}

template <bool Swap, class T> inline T load_scalar(const unsigned char* bytes) {
  typename UnsignedOfSize<sizeof(T)>::type bits;
  std::memcpy(&bits, bytes, sizeof(T));
  if constexpr (Swap) bits = byte_swap(bits);
  T value;
  std::memcpy(&value, &bits, sizeof(T));
  return value;
}

template <bool Swap, class T> inline void store_scalar(T value, unsigned char* bytes) {
  typename UnsignedOfSize<sizeof(T)>::type bits;
  std::memcpy(&bits, &value, sizeof(T));
  if constexpr (Swap) bits = byte_swap(bits);
  std::memcpy(bytes, &bits, sizeof(T));
}

template <bool Swap> inline double load_value(PlyScalarType type, const unsigned char* bytes) {
  switch (type) {
  case PlyScalarType::Int8:
    return load_scalar<Swap, std::int8_t>(bytes);
  case PlyScalarType::UInt8:
    return load_scalar<Swap, std::uint8_t>(bytes);
  case PlyScalarType::Int16:
    return load_scalar<Swap, std::int16_t>(bytes);
  case PlyScalarType::UInt16:
    return load_scalar<Swap, std::uint16_t>(bytes);
  case PlyScalarType::Int32:
    return load_scalar<Swap, std::int32_t>(bytes);
  case PlyScalarType::UInt32:
    return load_scalar<Swap, std::uint32_t>(bytes);
  case PlyScalarType::Float32:
    return load_scalar<Swap, float>(bytes);
  case PlyScalarType::Float64:
    return load_scalar<Swap, double>(bytes);
  }
  return 0.0;
}

double load_value(PlyScalarType type, const unsigned char* bytes, bool swap) {
  return swap ? load_value<true>(type, bytes) : load_value<false>(type, bytes);
}

// `value` must be representable in `type` (see representable()).
template <bool Swap> inline void store_value(PlyScalarType type, double value, unsigned char* bytes) {
  switch (type) {
  case PlyScalarType::Int8:
    return store_scalar<Swap>(static_cast<std::int8_t>(value), bytes);
  case PlyScalarType::UInt8:
    return store_scalar<Swap>(static_cast<std::uint8_t>(value), bytes);
  case PlyScalarType::Int16:
    return store_scalar<Swap>(static_cast<std::int16_t>(value), bytes);
  case PlyScalarType::UInt16:
    return store_scalar<Swap>(static_cast<std::uint16_t>(value), bytes);
  case PlyScalarType::Int32:
    return store_scalar<Swap>(static_cast<std::int32_t>(value), bytes);
  case PlyScalarType::UInt32:
    return store_scalar<Swap>(static_cast<std::uint32_t>(value), bytes);
  case PlyScalarType::Float32:
    return store_scalar<Swap>(static_cast<float>(value), bytes);
  case PlyScalarType::Float64:
    return store_scalar<Swap>(value, bytes);
  }
}

std::pair<double, double> integer_range(PlyScalarType type) {
  switch (type) {
  case PlyScalarType::Int8:
    return {-128.0, 127.0};
  case PlyScalarType::UInt8:
    return {0.0, 255.0};
  case PlyScalarType::Int16:
    return {-32768.0, 32767.0};
  case PlyScalarType::UInt16:
    return {0.0, 65535.0};
  case PlyScalarType::Int32:
    return {-2147483648.0, 2147483647.0};
  case PlyScalarType::UInt32:
    return {0.0, 4294967295.0};
  default:
    return {0.0, 0.0};
  }
}

// Whether writing `value` as `type` and reading it back gives a value the reader
// accepts and, for integers and doubles, the same value. Standard properties must be
// finite; extra properties may carry NaN or infinity in floating types.
inline bool representable(PlyScalarType type, double value, bool standard) {
  if (type == PlyScalarType::Float64) return !standard || std::isfinite(value);
  if (type == PlyScalarType::Float32) {
    if (std::isfinite(value)) return std::fabs(value) <= static_cast<double>(FLT_MAX);
    return !standard;
  }
  const auto [low, high] = integer_range(type);
  return value >= low && value <= high && value == std::trunc(value);
}

// The value a reader gets back after `value` is written as `type`. The float goes
// through a volatile because GCC 12.2's SLP vectorizer (-O2) was seen to drop paired
// double -> float -> double roundings.
inline double as_written(PlyScalarType type, double value) {
  if (type != PlyScalarType::Float32) return value;
  const volatile float rounded = static_cast<float>(value);
  return rounded;
}

// A quaternion that can be normalised: non-zero and with a finite norm.
inline bool usable_quaternion(double w, double x, double y, double z) {
  const double norm2 = w * w + x * x + y * y + z * z;
  return norm2 > 0.0 && std::isfinite(norm2);
}

// Lowers `slot` to `row` if smaller (threads report their first bad row; the smallest
// wins, so the message does not depend on the thread count).
void record_first_bad(std::atomic<std::size_t>& slot, std::size_t row) {
  std::size_t current = slot.load(std::memory_order_relaxed);
  while (row < current && !slot.compare_exchange_weak(current, row, std::memory_order_relaxed)) {
  }
}

// ---------------------------------------------------------------------------------
// Standard 3DGS properties

enum class Field : std::uint8_t { Position, Normal, FDc, FRest, Opacity, LogScale, Rotation, Extra };

struct FieldRef {
  Field field = Field::Extra;
  std::size_t component = 0;
};

constexpr std::string_view kRestPrefix = "f_rest_";

struct NamedField {
  std::string_view name;
  FieldRef ref;
};
const NamedField kFixedFields[] = {
    {"x", {Field::Position, 0}},       {"y", {Field::Position, 1}},       {"z", {Field::Position, 2}},
    {"nx", {Field::Normal, 0}},        {"ny", {Field::Normal, 1}},        {"nz", {Field::Normal, 2}},
    {"f_dc_0", {Field::FDc, 0}},       {"f_dc_1", {Field::FDc, 1}},       {"f_dc_2", {Field::FDc, 2}},
    {"opacity", {Field::Opacity, 0}},  {"scale_0", {Field::LogScale, 0}}, {"scale_1", {Field::LogScale, 1}},
    {"scale_2", {Field::LogScale, 2}}, {"rot_0", {Field::Rotation, 0}},   {"rot_1", {Field::Rotation, 1}},
    {"rot_2", {Field::Rotation, 2}},   {"rot_3", {Field::Rotation, 3}}};
const char* const kRequiredNames[] = {"x",       "y",       "z",       "f_dc_0", "f_dc_1", "f_dc_2", "opacity",
                                      "scale_0", "scale_1", "scale_2", "rot_0",  "rot_1",  "rot_2",  "rot_3"};

// The standard field a property name denotes; nullopt for other names (and for
// malformed f_rest names, which callers reject separately).
std::optional<FieldRef> standard_field(std::string_view name) {
  for (const NamedField& fixed : kFixedFields)
    if (fixed.name == name) return fixed.ref;
  if (name.substr(0, kRestPrefix.size()) != kRestPrefix) return std::nullopt;
  const std::string_view digits = name.substr(kRestPrefix.size());
  // No leading zeros, so each index has exactly one spelling.
  if (digits.empty() || digits.size() > 6 || (digits.size() > 1 && digits[0] == '0')) return std::nullopt;
  std::size_t index = 0;
  const auto result = std::from_chars(digits.data(), digits.data() + digits.size(), index);
  if (result.ec != std::errc() || result.ptr != digits.data() + digits.size()) return std::nullopt;
  return FieldRef{Field::FRest, index};
}

bool has_rest_prefix(std::string_view name) {
  return name.substr(0, kRestPrefix.size()) == kRestPrefix;
}

std::size_t field_stride(const GaussianModel& model, Field field) {
  switch (field) {
  case Field::Position:
  case Field::Normal:
  case Field::FDc:
  case Field::LogScale:
    return 3;
  case Field::Rotation:
    return 4;
  case Field::Opacity:
    return 1;
  case Field::FRest:
    return static_cast<std::size_t>(model.rest_per_gaussian());
  case Field::Extra:
    return model.extra_properties.size();
  }
  return 0;
}

// First double of a field's storage (double* or const double*, following the model).
template <class Model> auto field_base(Model& model, Field field) -> decltype(model.f_rest.data()) {
  switch (field) {
  case Field::Position:
    return model.position.empty() ? nullptr : model.position.front().data();
  case Field::Normal:
    return model.normal.empty() ? nullptr : model.normal.front().data();
  case Field::FDc:
    return model.f_dc.empty() ? nullptr : model.f_dc.front().data();
  case Field::FRest:
    return model.f_rest.data();
  case Field::Opacity:
    return model.opacity_logit.data();
  case Field::LogScale:
    return model.log_scale.empty() ? nullptr : model.log_scale.front().data();
  case Field::Rotation:
    return model.rotation.empty() ? nullptr : model.rotation.front().data();
  case Field::Extra:
    return model.extra_values.data();
  }
  return nullptr;
}

int sh_degree_for_rest_count(std::size_t rest_count) {
  switch (rest_count) {
  case 0:
    return 0;
  case 9:
    return 1;
  case 24:
    return 2;
  case 45:
    return 3;
  default:
    return -1;
  }
}

// ---------------------------------------------------------------------------------
// Buffered reading with absolute offsets

class FileReader {
public:
  enum class LineStatus { Ok, End, TooLong };

  FileReader(const std::string& path, std::FILE* file, std::uint64_t file_size)
      : path_(path), file_(file), file_size_(file_size),
        buffer_(static_cast<std::size_t>(
            std::min<std::uint64_t>(kChunkBytes, std::max<std::uint64_t>(file_size, 4096)))) {}

  std::uint64_t offset() const { return buffer_offset_ + begin_; }
  std::uint64_t file_size() const { return file_size_; }
  const unsigned char* data() const { return buffer_.data() + begin_; }
  std::size_t available() const { return end_ - begin_; }
  void consume(std::size_t n) { begin_ += n; }

  // Makes n bytes available at data(); false when the file ends first.
  bool ensure(std::size_t n) {
    while (available() < n)
      if (!read_more(n)) return false;
    return true;
  }

  // Skips n bytes; false when that passes the end of the file.
  bool skip(std::uint64_t n) {
    if (n <= available()) {
      consume(static_cast<std::size_t>(n));
      return true;
    }
    const std::uint64_t target = offset() + n;
    if (n > file_size_ || target > file_size_) return false;
    begin_ = end_ = 0;
    buffer_offset_ = target;
    if (fseeko(file_, static_cast<off_t>(target), SEEK_SET) != 0)
      fail(path_, "byte offset " + std::to_string(target), std::string("seek failed: ") + std::strerror(errno));
    return true;
  }

  // The next line without its "\n" or "\r\n". The view lives until the next call.
  LineStatus next_line(std::string_view& line, std::size_t max_length) {
    std::size_t scanned = 0;
    for (;;) {
      const auto* start = reinterpret_cast<const char*>(data());
      const std::size_t have = available();
      if (const void* newline = std::memchr(start + scanned, '\n', have - scanned)) {
        const std::size_t length = static_cast<std::size_t>(static_cast<const char*>(newline) - start);
        if (length > max_length) return LineStatus::TooLong;
        line = std::string_view(start, length);
        consume(length + 1);
        break;
      }
      if (have > max_length) return LineStatus::TooLong;
      scanned = have;
      if (!read_more(have + 1)) {
        if (have == 0) return LineStatus::End;
        line = std::string_view(start, have); // last line without a newline
        consume(have);
        break;
      }
    }
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    return LineStatus::Ok;
  }

private:
  // Reads at least one more byte, keeping the unread ones and making room for `wanted`
  // of them; false at the end of the file.
  bool read_more(std::size_t wanted) {
    if (begin_ > 0) {
      std::memmove(buffer_.data(), buffer_.data() + begin_, end_ - begin_);
      buffer_offset_ += begin_;
      end_ -= begin_;
      begin_ = 0;
    }
    if (buffer_.size() < wanted) buffer_.resize(std::max(wanted, 2 * buffer_.size()));
    if (end_ == buffer_.size()) buffer_.resize(2 * buffer_.size());
    const std::size_t got = std::fread(buffer_.data() + end_, 1, buffer_.size() - end_, file_);
    if (got == 0) {
      if (std::ferror(file_))
        fail(path_, "byte offset " + std::to_string(offset()), std::string("read error: ") + std::strerror(errno));
      return false;
    }
    end_ += got;
    return true;
  }

  const std::string& path_;
  std::FILE* file_;
  std::uint64_t file_size_;
  std::vector<unsigned char> buffer_;
  std::size_t begin_ = 0, end_ = 0;
  std::uint64_t buffer_offset_ = 0; // file offset of buffer_[0]
};

struct FileCloser {
  void operator()(std::FILE* file) const { std::fclose(file); }
};
using FileHandle = std::unique_ptr<std::FILE, FileCloser>;

// ---------------------------------------------------------------------------------
// Header

struct ElementProperty {
  std::string name;
  PlyScalarType type = PlyScalarType::Float32; // the item type for a list
  bool is_list = false;
  PlyScalarType count_type = PlyScalarType::UInt8;
};

struct Element {
  std::string name;
  std::uint64_t count = 0;
  std::size_t header_line = 0;
  std::vector<ElementProperty> properties;

  bool has_list() const {
    return std::any_of(properties.begin(), properties.end(), [](const ElementProperty& p) { return p.is_list; });
  }
  // Exact row size without lists; with lists, the size when every list is empty.
  std::uint64_t binary_min_row_bytes() const {
    std::uint64_t bytes = 0;
    for (const ElementProperty& p : properties)
      bytes += ply_scalar_size(p.is_list ? p.count_type : p.type);
    return bytes;
  }
  // One character and one separator per value (a list at least has its count).
  std::uint64_t ascii_min_row_bytes() const { return 2 * properties.size(); }
};

struct Header {
  PlyFormat format = PlyFormat::BinaryLittleEndian;
  std::vector<Element> elements;
  std::size_t vertex_element = 0;
  std::size_t line_count = 0; // header lines including end_header
  std::uint64_t body_offset = 0;
};

std::vector<std::string_view> split_words(std::string_view line) {
  std::vector<std::string_view> words;
  std::size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && (line[i] == ' ' || line[i] == '\t'))
      ++i;
    const std::size_t start = i;
    while (i < line.size() && line[i] != ' ' && line[i] != '\t')
      ++i;
    if (i > start) words.push_back(line.substr(start, i - start));
  }
  return words;
}

bool is_blank(std::string_view line) {
  return std::all_of(line.begin(), line.end(), [](char c) { return c == ' ' || c == '\t' || c == '\r'; });
}

std::string header_where(std::size_t line, const Element* element) {
  std::string where = "header line " + std::to_string(line);
  if (element) where += ", element '" + element->name + "'";
  return where;
}

Header parse_header(FileReader& in, const std::string& path) {
  // The magic first, so that a JPEG or a JSON file is named for what it is not.
  const bool have_magic_bytes = in.ensure(4);
  const auto* start = reinterpret_cast<const char*>(in.data());
  if (!have_magic_bytes || std::memcmp(start, "ply", 3) != 0 || (start[3] != '\n' && start[3] != '\r')) {
    const std::string_view head(start, std::min<std::size_t>(in.available(), 16));
    fail(path, "byte offset 0",
         head.empty() ? "not a PLY file: the file is empty"
                      : "not a PLY file: it starts with " + shown(head, 16) + " instead of the line \"ply\"");
  }

  Header header;
  std::string_view line;
  in.next_line(line, kMaxHeaderLineBytes); // "ply"
  std::size_t line_number = 1;
  bool have_format = false;
  bool have_vertex = false;
  Element* element = nullptr;
  // Sets, not scans: a hostile header may declare a million names.
  std::unordered_set<std::string> element_names;
  std::unordered_set<std::string> property_names; // of the current element

  for (;;) {
    const FileReader::LineStatus status = in.next_line(line, kMaxHeaderLineBytes);
    if (status == FileReader::LineStatus::End)
      fail(path, "header", "missing 'end_header': the file ends after header line " + std::to_string(line_number));
    ++line_number;
    const std::string where = header_where(line_number, element);
    if (status == FileReader::LineStatus::TooLong)
      fail(path, where,
           "header line longer than " + std::to_string(kMaxHeaderLineBytes) +
               " bytes: missing 'end_header' or not a PLY header");
    const std::vector<std::string_view> words = split_words(line);
    if (words.empty()) continue;
    const std::string_view keyword = words[0];

    if (keyword == "comment" || keyword == "obj_info") continue;

    if (keyword == "format") {
      if (have_format) fail(path, where, "second 'format' line");
      if (element) fail(path, where, "'format' line after the first element");
      if (words.size() != 3)
        fail(path, where,
             "malformed format line " + shown(line) +
                 ", expected 'format <ascii|binary_little_endian|binary_big_endian> 1.0'");
      if (words[1] == "binary_little_endian")
        header.format = PlyFormat::BinaryLittleEndian;
      else if (words[1] == "binary_big_endian")
        header.format = PlyFormat::BinaryBigEndian;
      else if (words[1] == "ascii")
        header.format = PlyFormat::Ascii;
      else
        fail(path, where,
             "unknown format " + shown(words[1]) + " (expected ascii, binary_little_endian or binary_big_endian)");
      if (words[2] != "1.0" && words[2] != "1") fail(path, where, "unsupported PLY version " + shown(words[2]));
      have_format = true;
      continue;
    }

    if (keyword == "element") {
      if (!have_format) fail(path, where, "'element' before the 'format' line");
      if (words.size() != 3)
        fail(path, where, "malformed element line " + shown(line) + ", expected 'element <name> <count>'");
      const std::string name(words[1]);
      if (!element_names.insert(name).second) fail(path, where, "duplicate element " + shown(name));
      const std::string_view count_text = words[2];
      std::uint64_t count = 0;
      if (count_text[0] == '-')
        fail(path, where, "element " + shown(name) + " has a negative count " + shown(count_text));
      const auto result = std::from_chars(count_text.data(), count_text.data() + count_text.size(), count);
      if (result.ec == std::errc::result_out_of_range)
        fail(path, where, "element " + shown(name) + " has an absurd count " + shown(count_text));
      if (result.ec != std::errc() || result.ptr != count_text.data() + count_text.size())
        fail(path, where,
             "element " + shown(name) + " count " + shown(count_text) + " is not a non-negative integer");
      header.elements.push_back(Element{name, count, line_number, {}});
      element = &header.elements.back();
      property_names.clear();
      if (name == "vertex") {
        have_vertex = true;
        header.vertex_element = header.elements.size() - 1;
      }
      continue;
    }

    if (keyword == "property") {
      if (!element) fail(path, where, "'property' before any 'element'");
      ElementProperty property;
      if (words.size() >= 2 && words[1] == "list") {
        if (words.size() != 5)
          fail(path, where,
               "malformed list property " + shown(line) +
                   ", expected 'property list <count type> <item type> <name>'");
        const auto count_type = parse_scalar_type(words[2]);
        const auto item_type = parse_scalar_type(words[3]);
        if (!count_type) fail(path, where, "unknown list count type " + shown(words[2]));
        if (!item_type) fail(path, where, "unknown list item type " + shown(words[3]));
        if (!is_integer_type(*count_type))
          fail(path, where, "list count type " + shown(words[2]) + " is not an integer type");
        property = ElementProperty{std::string(words[4]), *item_type, true, *count_type};
        if (element->name == "vertex")
          fail(path, where,
               "property " + shown(property.name) +
                   " is a list; list properties are not supported in the vertex element");
      } else {
        if (words.size() != 3)
          fail(path, where, "malformed property line " + shown(line) + ", expected 'property <type> <name>'");
        const auto type = parse_scalar_type(words[1]);
        if (!type) fail(path, where, "unknown property type " + shown(words[1]));
        property = ElementProperty{std::string(words[2]), *type, false, PlyScalarType::UInt8};
      }
      if (!property_names.insert(property.name).second)
        fail(path, where, "duplicate property " + shown(property.name));
      element->properties.push_back(std::move(property));
      continue;
    }

    if (keyword == "end_header") {
      if (words.size() != 1) fail(path, where, "malformed end_header line " + shown(line));
      break;
    }

    fail(path, where, "malformed header line " + shown(line) + ": unknown keyword " + shown(keyword));
  }

  header.line_count = line_number;
  header.body_offset = in.offset();
  if (!have_format) fail(path, "header", "no 'format' line");
  if (!have_vertex) fail(path, "header", "no 'vertex' element: not a point cloud");
  for (const Element& e : header.elements)
    if (e.count > 0 && e.properties.empty())
      fail(path, header_where(e.header_line, &e), std::to_string(e.count) + " rows but no properties");
  const Element& vertex = header.elements[header.vertex_element];
  if (vertex.count == 0)
    fail(path, header_where(vertex.header_line, &vertex), "0 Gaussians (the vertex count is 0)");
  return header;
}

// Refuses, before anything is allocated, counts the file cannot hold.
void check_counts_fit(const Header& header, std::uint64_t file_size, const std::string& path) {
  const bool ascii = header.format == PlyFormat::Ascii;
  const std::uint64_t remaining = file_size - header.body_offset;
  std::uint64_t needed = 0;
  for (const Element& e : header.elements) {
    const std::uint64_t row = ascii ? e.ascii_min_row_bytes() : e.binary_min_row_bytes();
    const std::string where = header_where(e.header_line, &e);
    const std::string rows = std::to_string(e.count) + " rows of " + (ascii ? "at least " : "") +
                             std::to_string(row) + " bytes from byte offset " +
                             std::to_string(header.body_offset + needed);
    const std::string size_text = "the file has only " + std::to_string(remaining) + " bytes after the header (" +
                                  std::to_string(file_size) + " in all)";
    if (row > 0 && e.count > (std::numeric_limits<std::uint64_t>::max() - needed) / row)
      fail(path, where, "absurd count: " + rows + " overflow 64 bits; " + size_text);
    needed += e.count * row;
    // An ASCII file may end without its last newline.
    if (needed > remaining + (ascii ? 1 : 0))
      fail(path, where,
           "truncated body or absurd count: " + rows + " need " + std::to_string(needed) + " bytes, but " +
               size_text);
  }
}

// ---------------------------------------------------------------------------------
// Vertex layout

struct VertexLayout {
  std::vector<FieldRef> fields; // per vertex property, in file order
  std::vector<PlyProperty> extras;
  int sh_degree = 0;
  bool normals = false;
};

VertexLayout interpret_vertex_properties(const Element& vertex, const std::string& path) {
  const std::string where = header_where(vertex.header_line, &vertex);
  VertexLayout layout;
  std::size_t normal_count = 0;
  std::size_t rest_count = 0;
  std::vector<std::size_t> rest_indices;
  for (const ElementProperty& property : vertex.properties) {
    std::optional<FieldRef> ref = standard_field(property.name);
    if (!ref) {
      if (has_rest_prefix(property.name))
        fail(path, where, "property " + shown(property.name) + " is not of the form f_rest_<index>");
      ref = FieldRef{Field::Extra, layout.extras.size()};
      layout.extras.push_back(PlyProperty{property.name, property.type});
    }
    if (ref->field == Field::Normal) ++normal_count;
    if (ref->field == Field::FRest) {
      ++rest_count;
      rest_indices.push_back(ref->component);
    }
    layout.fields.push_back(*ref);
  }

  auto has = [&](std::string_view name) {
    return std::any_of(vertex.properties.begin(), vertex.properties.end(),
                       [&](const ElementProperty& p) { return p.name == name; });
  };
  std::string missing;
  std::size_t missing_count = 0;
  for (const char* name : kRequiredNames)
    if (!has(name)) missing += (missing_count++ == 0 ? "'" : ", '") + std::string(name) + "'";
  if (missing_count == 1) fail(path, where, "missing required property " + missing);
  if (missing_count > 1) fail(path, where, "missing required properties " + missing);

  if (normal_count != 0 && normal_count != 3) {
    std::string present, absent;
    for (const char* name : {"nx", "ny", "nz"})
      (has(name) ? present : absent) += std::string(" '") + name + "'";
    fail(path, where, "incomplete normals: has" + present + " but not" + absent + " (nx ny nz come together)");
  }
  layout.normals = normal_count == 3;

  layout.sh_degree = sh_degree_for_rest_count(rest_count);
  if (layout.sh_degree < 0)
    fail(path, where, std::to_string(rest_count) + " f_rest_* properties; SH degrees 0-3 need 0, 9, 24 or 45");
  std::sort(rest_indices.begin(), rest_indices.end());
  for (std::size_t i = 0; i < rest_indices.size(); ++i)
    if (rest_indices[i] != i)
      fail(path, where,
           "f_rest_" + std::to_string(i) + " is missing (the " + std::to_string(rest_count) +
               " f_rest_* properties must be f_rest_0..f_rest_" + std::to_string(rest_count - 1) + ")");
  return layout;
}

// ---------------------------------------------------------------------------------
// Body decoding

// Where one vertex property goes: value of Gaussian g -> dest[g * stride].
struct ValueSlot {
  std::size_t offset = 0; // byte offset within a binary row
  PlyScalarType type = PlyScalarType::Float32;
  double* dest = nullptr;
  std::size_t stride = 0;
  bool standard = false; // must be finite
  const std::string* name = nullptr;
};

std::vector<ValueSlot> make_value_slots(GaussianModel& model, const Element& vertex, const VertexLayout& layout) {
  std::vector<ValueSlot> slots;
  std::size_t offset = 0;
  for (std::size_t p = 0; p < vertex.properties.size(); ++p) {
    const ElementProperty& property = vertex.properties[p];
    const FieldRef ref = layout.fields[p];
    ValueSlot slot;
    slot.offset = offset;
    slot.type = property.type;
    slot.dest = field_base(model, ref.field) + ref.component;
    slot.stride = field_stride(model, ref.field);
    slot.standard = ref.field != Field::Extra;
    slot.name = &property.name;
    slots.push_back(slot);
    offset += ply_scalar_size(property.type);
  }
  return slots;
}

std::string value_problem(double value) {
  return "value " + number_text(value) + " is not finite (NaN and infinity are refused in standard properties)";
}

std::string quaternion_problem(const std::array<double, 4>& q) {
  return "rotation quaternion (rot_0..3 = w x y z = " + number_text(q[0]) + " " + number_text(q[1]) + " " +
         number_text(q[2]) + " " + number_text(q[3]) +
         ") is zero or has no finite norm, so it cannot be normalised";
}

// Decodes rows [first, first + n) of the vertex body; rows holding a non-finite
// standard value or an unusable quaternion are reported through first_bad.
template <bool Swap>
void decode_binary_rows(const unsigned char* rows, std::size_t row_bytes, std::size_t first, std::size_t n,
                        const std::vector<ValueSlot>& slots, const std::array<double, 4>* rotation,
                        std::atomic<std::size_t>& first_bad) {
  const ValueSlot* slot_begin = slots.data();
  const ValueSlot* slot_end = slots.data() + slots.size();
#ifdef _OPENMP
#pragma omp parallel for schedule(static)
#endif
  for (std::size_t r = 0; r < n; ++r) {
    const unsigned char* row = rows + r * row_bytes;
    const std::size_t g = first + r;
    bool finite = true;
    for (const ValueSlot* slot = slot_begin; slot != slot_end; ++slot) {
      const double value = load_value<Swap>(slot->type, row + slot->offset);
      slot->dest[g * slot->stride] = value;
      finite &= !slot->standard || std::isfinite(value);
    }
    const std::array<double, 4>& q = rotation[g];
    if (!finite || !usable_quaternion(q[0], q[1], q[2], q[3])) record_first_bad(first_bad, g);
  }
}

void read_binary_vertices(FileReader& in, const Header& header, const Element& vertex,
                          const std::vector<ValueSlot>& slots, GaussianModel& model, const std::string& path) {
  const bool swap = (header.format == PlyFormat::BinaryBigEndian) != kHostBigEndian;
  const std::size_t row_bytes = static_cast<std::size_t>(vertex.binary_min_row_bytes());
  const std::size_t rows_per_chunk = std::max<std::size_t>(1, kChunkBytes / row_bytes);
  const std::uint64_t element_start = in.offset();
  std::atomic<std::size_t> first_bad{kNoRow};
  for (std::size_t first = 0; first < model.count; first += rows_per_chunk) {
    const std::size_t n = std::min(rows_per_chunk, model.count - first);
    if (!in.ensure(n * row_bytes))
      fail(path, "element 'vertex', byte offset " + std::to_string(in.offset() + in.available()),
           "truncated body: the file ends inside Gaussian " + std::to_string(first + in.available() / row_bytes) +
               " of " + std::to_string(model.count));
    if (swap)
      decode_binary_rows<true>(in.data(), row_bytes, first, n, slots, model.rotation.data(), first_bad);
    else
      decode_binary_rows<false>(in.data(), row_bytes, first, n, slots, model.rotation.data(), first_bad);

    const std::size_t bad = first_bad.load();
    if (bad != kNoRow) {
      const unsigned char* row = in.data() + (bad - first) * row_bytes;
      const std::uint64_t row_offset = element_start + static_cast<std::uint64_t>(bad) * row_bytes;
      const std::string gaussian = "element 'vertex', Gaussian " + std::to_string(bad);
      for (const ValueSlot& slot : slots) {
        const double value = load_value(slot.type, row + slot.offset, swap);
        if (slot.standard && !std::isfinite(value))
          fail(path,
               gaussian + ", property '" + *slot.name + "', byte offset " +
                   std::to_string(row_offset + slot.offset),
               value_problem(value));
      }
      fail(path, gaussian + ", byte offset " + std::to_string(row_offset),
           quaternion_problem(model.rotation[bad]));
    }
    in.consume(n * row_bytes);
  }
}

void skip_binary_element(FileReader& in, const Header& header, const Element& element, const std::string& path) {
  const auto truncated = [&](std::uint64_t row, const ElementProperty& property) {
    fail(path,
         "element '" + element.name + "', row " + std::to_string(row) + ", property '" + property.name +
             "', byte offset " + std::to_string(in.offset()),
         "truncated body: the file ends at byte " + std::to_string(in.file_size()) + " inside this element of " +
             std::to_string(element.count) + " rows");
  };
  if (!element.has_list()) {
    // check_counts_fit has bounded count * row size by the file size.
    if (!in.skip(element.count * element.binary_min_row_bytes())) truncated(0, element.properties.front());
    return;
  }
  const bool swap = (header.format == PlyFormat::BinaryBigEndian) != kHostBigEndian;
  for (std::uint64_t row = 0; row < element.count; ++row) {
    for (const ElementProperty& property : element.properties) {
      if (!property.is_list) {
        if (!in.skip(ply_scalar_size(property.type))) truncated(row, property);
        continue;
      }
      const std::size_t count_bytes = ply_scalar_size(property.count_type);
      if (!in.ensure(count_bytes)) truncated(row, property);
      const double count = load_value(property.count_type, in.data(), swap);
      if (count < 0)
        fail(path,
             "element '" + element.name + "', row " + std::to_string(row) + ", property '" + property.name +
                 "', byte offset " + std::to_string(in.offset()),
             "negative list count " + number_text(count));
      in.consume(count_bytes);
      // At most 2^32 - 1 items of at most 8 bytes: no overflow.
      if (!in.skip(static_cast<std::uint64_t>(count) * ply_scalar_size(property.type))) truncated(row, property);
    }
  }
}

// ---- ASCII

// Parses one ASCII value of `type`; on failure returns false and says why.
bool parse_ascii_value(std::string_view token, PlyScalarType type, double& value, std::string& problem) {
  std::string_view digits = token;
  if (digits.size() > 1 && digits[0] == '+' && digits[1] != '-' && digits[1] != '+') digits.remove_prefix(1);
  const char* begin = digits.data();
  const char* end = digits.data() + digits.size();

  if (is_integer_type(type)) {
    long long integer = 0;
    const auto result = std::from_chars(begin, end, integer);
    const auto [low, high] = integer_range(type);
    if (result.ec == std::errc() && result.ptr == end && integer >= low && integer <= high) {
      value = static_cast<double>(integer);
      return true;
    }
    double real = 0;
    const auto as_real = std::from_chars(begin, end, real);
    if (as_real.ec == std::errc::invalid_argument || as_real.ptr != end)
      problem = shown(token) + " is not a number";
    else if (result.ec == std::errc() && result.ptr == end)
      problem = shown(token) + " is out of range for " + ply_scalar_name(type);
    else
      problem = shown(token) + " is not an integer in the range of " + ply_scalar_name(type);
    return false;
  }

  std::errc ec;
  const char* parsed_end;
  if (type == PlyScalarType::Float32) {
    // Parsed as float, so the value is exactly what a binary file would hold.
    float real = 0;
    const auto result = std::from_chars(begin, end, real);
    ec = result.ec;
    parsed_end = result.ptr;
    value = real;
  } else {
    const auto result = std::from_chars(begin, end, value);
    ec = result.ec;
    parsed_end = result.ptr;
  }
  if (ec == std::errc() && parsed_end == end) return true;
  if (ec == std::errc::invalid_argument || parsed_end != end) {
    problem = shown(token) + " is not a number";
    return false;
  }
  // Out of range: an underflow rounds to zero like any other rounding; an overflow is an error.
  double wide = 0;
  const auto result = std::from_chars(begin, end, wide);
  const std::size_t exponent = digits.find_first_of("eE");
  const bool underflow = (result.ec == std::errc() && std::fabs(wide) < 1.0) ||
                         (result.ec == std::errc::result_out_of_range && exponent != std::string_view::npos &&
                          exponent + 1 < digits.size() && digits[exponent + 1] == '-');
  if (underflow) {
    value = digits[0] == '-' ? -0.0 : 0.0;
    return true;
  }
  problem = shown(token) + " is out of range for " + ply_scalar_name(type);
  return false;
}

// The next whitespace-separated token at `cursor`, advancing it; empty at the end.
std::string_view next_token(std::string_view line, std::size_t& cursor) {
  while (cursor < line.size() && (line[cursor] == ' ' || line[cursor] == '\t'))
    ++cursor;
  const std::size_t start = cursor;
  while (cursor < line.size() && line[cursor] != ' ' && line[cursor] != '\t')
    ++cursor;
  return line.substr(start, cursor - start);
}

std::size_t count_tokens(std::string_view line, std::size_t cursor) {
  std::size_t tokens = 0;
  while (!next_token(line, cursor).empty())
    ++tokens;
  return tokens;
}

class AsciiLines {
public:
  AsciiLines(FileReader& in, std::size_t header_lines, const std::string& path)
      : in_(in), line_number_(header_lines), path_(path) {}

  // The next non-blank line; false at the end of the file.
  bool next(std::string_view& line) {
    for (;;) {
      const FileReader::LineStatus status = in_.next_line(line, kMaxAsciiLineBytes);
      if (status == FileReader::LineStatus::End) return false;
      ++line_number_;
      if (status == FileReader::LineStatus::TooLong)
        fail(path_, "line " + std::to_string(line_number_),
             "line longer than " + std::to_string(kMaxAsciiLineBytes) + " bytes");
      if (!is_blank(line)) return true;
    }
  }
  std::size_t line_number() const { return line_number_; }

private:
  FileReader& in_;
  std::size_t line_number_;
  const std::string& path_;
};

void read_ascii_vertices(AsciiLines& lines, const std::vector<ValueSlot>& slots, GaussianModel& model,
                         const std::string& path) {
  std::string problem;
  std::string_view line;
  for (std::size_t g = 0; g < model.count; ++g) {
    if (!lines.next(line))
      fail(path, "element 'vertex', end of file after line " + std::to_string(lines.line_number()),
           "truncated body: the file ends after " + std::to_string(g) + " of the declared " +
               std::to_string(model.count) + " Gaussians");
    const auto where = [&]() {
      return "element 'vertex', line " + std::to_string(lines.line_number()) + ", Gaussian " + std::to_string(g);
    };
    std::size_t cursor = 0;
    for (std::size_t p = 0; p < slots.size(); ++p) {
      const ValueSlot& slot = slots[p];
      const std::string_view token = next_token(line, cursor);
      if (token.empty())
        fail(path, where(),
             "expected " + std::to_string(slots.size()) + " values, found " + std::to_string(p) +
                 " (no value for '" + *slot.name + "')");
      double value = 0;
      if (!parse_ascii_value(token, slot.type, value, problem))
        fail(path, where() + ", property '" + *slot.name + "'", problem);
      if (slot.standard && !std::isfinite(value))
        fail(path, where() + ", property '" + *slot.name + "'", value_problem(value));
      slot.dest[g * slot.stride] = value;
    }
    if (const std::size_t surplus = count_tokens(line, cursor))
      fail(path, where(),
           "expected " + std::to_string(slots.size()) + " values, found " +
               std::to_string(slots.size() + surplus));
    const std::array<double, 4>& q = model.rotation[g];
    if (!usable_quaternion(q[0], q[1], q[2], q[3])) fail(path, where(), quaternion_problem(q));
  }
}

void skip_ascii_element(AsciiLines& lines, const Element& element, const std::string& path) {
  std::string_view line;
  for (std::uint64_t row = 0; row < element.count; ++row) {
    if (!lines.next(line))
      fail(path, "element '" + element.name + "', end of file after line " + std::to_string(lines.line_number()),
           "truncated body: the file ends after " + std::to_string(row) + " of the declared " +
               std::to_string(element.count) + " rows");
    const std::string where = "element '" + element.name + "', line " + std::to_string(lines.line_number()) +
                              ", row " + std::to_string(row);
    std::size_t cursor = 0;
    std::size_t expected = 0;
    for (const ElementProperty& property : element.properties) {
      std::string_view token = next_token(line, cursor);
      ++expected;
      if (token.empty()) fail(path, where, "too few values: nothing for property '" + property.name + "'");
      if (!property.is_list) continue;
      double count = 0;
      std::string problem;
      if (!parse_ascii_value(token, property.count_type, count, problem))
        fail(path, where + ", property '" + property.name + "'", "list count " + problem);
      if (count < 0)
        fail(path, where + ", property '" + property.name + "'", "negative list count " + number_text(count));
      for (double item = 0; item < count; ++item) {
        if (next_token(line, cursor).empty())
          fail(path, where + ", property '" + property.name + "'",
               "list declares " + number_text(count) + " items but the line has fewer");
      }
      expected += static_cast<std::size_t>(count);
    }
    if (const std::size_t surplus = count_tokens(line, cursor))
      fail(path, where,
           "expected " + std::to_string(expected) + " values, found " + std::to_string(expected + surplus));
  }
}

// ---------------------------------------------------------------------------------
// Writing

std::vector<PlyProperty> standard_layout(const GaussianModel& model) {
  std::vector<PlyProperty> layout;
  const auto add = [&](const std::string& name) { layout.push_back(PlyProperty{name, PlyScalarType::Float32}); };
  for (const char* name : {"x", "y", "z"})
    add(name);
  if (!model.normal.empty())
    for (const char* name : {"nx", "ny", "nz"})
      add(name);
  for (const char* name : {"f_dc_0", "f_dc_1", "f_dc_2"})
    add(name);
  for (int i = 0; i < model.rest_per_gaussian(); ++i)
    add("f_rest_" + std::to_string(i));
  add("opacity");
  for (const char* name : {"scale_0", "scale_1", "scale_2", "rot_0", "rot_1", "rot_2", "rot_3"})
    add(name);
  for (const PlyProperty& extra : model.extra_properties)
    layout.push_back(extra);
  return layout;
}

bool valid_property_name(const std::string& name) {
  return !name.empty() && std::all_of(name.begin(), name.end(), [](char c) { return c > ' ' && c < 0x7f; });
}

// Size consistency and names; values are checked while encoding.
void validate_model_structure(const GaussianModel& model, const std::string& path) {
  const std::string where = "writing";
  if (model.sh_degree < 0 || model.sh_degree > 3)
    fail(path, where, "sh_degree " + std::to_string(model.sh_degree) + " is outside 0..3");
  if (model.count == 0) fail(path, where, "0 Gaussians: refusing to write a file no reader accepts");
  const std::size_t n = model.count;
  const auto check_size = [&](const std::string& array, std::size_t size, std::size_t per_gaussian) {
    if (per_gaussian != 0 && n > std::numeric_limits<std::size_t>::max() / per_gaussian)
      fail(path, where, "count " + std::to_string(n) + " overflows the size of " + array);
    if (size != n * per_gaussian)
      fail(path, where,
           array + " has " + std::to_string(size) + " entries but count " + std::to_string(n) + " needs " +
               std::to_string(n * per_gaussian));
  };
  check_size("position", model.position.size(), 1);
  if (!model.normal.empty()) check_size("normal", model.normal.size(), 1);
  check_size("f_dc", model.f_dc.size(), 1);
  check_size("f_rest (sh_degree " + std::to_string(model.sh_degree) + ")", model.f_rest.size(),
             static_cast<std::size_t>(model.rest_per_gaussian()));
  check_size("opacity_logit", model.opacity_logit.size(), 1);
  check_size("log_scale", model.log_scale.size(), 1);
  check_size("rotation", model.rotation.size(), 1);
  check_size("extra_values", model.extra_values.size(), model.extra_properties.size());

  std::unordered_map<std::string, PlyScalarType> extra_types;
  for (const PlyProperty& extra : model.extra_properties) {
    const std::string& name = extra.name;
    if (!valid_property_name(name))
      fail(path, where, "extra property name " + shown(name) + " is empty or has spaces or control characters");
    if (standard_field(name) || has_rest_prefix(name))
      fail(path, where, "extra property " + shown(name) + " has a standard 3DGS name");
    if (!extra_types.emplace(name, extra.type).second)
      fail(path, where, "duplicate extra property " + shown(name));
  }

  if (model.layout.empty()) return;
  const std::size_t expected = 3 + (model.normal.empty() ? 0 : 3) + 3 +
                               static_cast<std::size_t>(model.rest_per_gaussian()) + 1 + 3 + 4 +
                               model.extra_properties.size();
  std::unordered_set<std::string> layout_names;
  for (const PlyProperty& property : model.layout) {
    const std::string bad = "layout property " + shown(property.name);
    if (!valid_property_name(property.name)) fail(path, where, bad + " is not a valid name");
    if (!layout_names.insert(property.name).second) fail(path, where, bad + " appears twice");
    if (const auto ref = standard_field(property.name)) {
      if (ref->field == Field::Normal && model.normal.empty())
        fail(path, where, bad + " but the model has no normals");
      if (ref->field == Field::FRest && ref->component >= static_cast<std::size_t>(model.rest_per_gaussian()))
        fail(path, where, bad + " is beyond sh_degree " + std::to_string(model.sh_degree));
      continue;
    }
    const auto extra = extra_types.find(property.name);
    if (extra == extra_types.end()) fail(path, where, bad + " is neither standard nor an extra property");
    if (extra->second != property.type)
      fail(path, where,
           bad + " has type " + ply_scalar_name(property.type) + " but extra_properties says " +
               ply_scalar_name(extra->second));
  }
  if (model.layout.size() != expected)
    fail(path, where,
         "layout has " + std::to_string(model.layout.size()) + " properties but the model's fields need " +
             std::to_string(expected));
}

struct OutputSlot {
  const double* source = nullptr;
  std::size_t stride = 0;
  PlyScalarType type = PlyScalarType::Float32;
  std::size_t offset = 0; // in a binary row
  bool standard = false;
  const std::string* name = nullptr;
};

struct OutputPlan {
  std::vector<OutputSlot> slots;
  std::size_t row_bytes = 0;
  std::array<PlyScalarType, 4> rotation_types{};
};

OutputPlan plan_output(const GaussianModel& model, const std::vector<PlyProperty>& layout) {
  std::unordered_map<std::string, std::size_t> extra_index;
  for (std::size_t i = 0; i < model.extra_properties.size(); ++i)
    extra_index[model.extra_properties[i].name] = i;
  OutputPlan plan;
  for (const PlyProperty& property : layout) {
    OutputSlot slot;
    const std::optional<FieldRef> standard = standard_field(property.name);
    FieldRef ref;
    if (standard) {
      ref = *standard;
    } else {
      ref.field = Field::Extra;
      ref.component = extra_index.at(property.name); // validated
    }
    slot.source = field_base(model, ref.field) + ref.component;
    slot.stride = field_stride(model, ref.field);
    slot.type = property.type;
    slot.offset = plan.row_bytes;
    slot.standard = ref.field != Field::Extra;
    slot.name = &property.name;
    if (ref.field == Field::Rotation) plan.rotation_types[ref.component] = property.type;
    plan.row_bytes += ply_scalar_size(property.type);
    plan.slots.push_back(slot);
  }
  return plan;
}

bool rotation_writable(const GaussianModel& model, const OutputPlan& plan, std::size_t g) {
  const std::array<double, 4>& q = model.rotation[g];
  return usable_quaternion(as_written(plan.rotation_types[0], q[0]), as_written(plan.rotation_types[1], q[1]),
                           as_written(plan.rotation_types[2], q[2]), as_written(plan.rotation_types[3], q[3]));
}

[[noreturn]] void fail_unwritable_row(const GaussianModel& model, const OutputPlan& plan, std::size_t g,
                                      const std::string& path) {
  const std::string where = "writing element 'vertex', Gaussian " + std::to_string(g);
  for (const OutputSlot& slot : plan.slots) {
    const double value = slot.source[g * slot.stride];
    if (!representable(slot.type, value, slot.standard))
      fail(path, where + ", property '" + *slot.name + "'",
           "value " + number_text(value) + " cannot be written as " + ply_scalar_name(slot.type) +
               (slot.standard ? " (standard properties must be finite)" : ""));
  }
  fail(path, where, quaternion_problem(model.rotation[g]));
}

template <bool Swap>
void encode_binary_rows(unsigned char* rows, std::size_t first, std::size_t n, const GaussianModel& model,
                        const OutputPlan& plan, std::atomic<std::size_t>& first_bad) {
  const OutputSlot* slot_begin = plan.slots.data();
  const OutputSlot* slot_end = plan.slots.data() + plan.slots.size();
#ifdef _OPENMP
#pragma omp parallel for schedule(static)
#endif
  for (std::size_t r = 0; r < n; ++r) {
    unsigned char* row = rows + r * plan.row_bytes;
    const std::size_t g = first + r;
    bool ok = true;
    for (const OutputSlot* slot = slot_begin; slot != slot_end; ++slot) {
      double value = slot->source[g * slot->stride];
      if (!representable(slot->type, value, slot->standard)) {
        ok = false;
        value = 0.0; // never cast an out-of-range value; the file is discarded anyway
      }
      store_value<Swap>(slot->type, value, row + slot->offset);
    }
    if (!ok || !rotation_writable(model, plan, g)) record_first_bad(first_bad, g);
  }
}

char* format_ascii_value(char* out, char* end, PlyScalarType type, double value) {
  if (is_integer_type(type)) return std::to_chars(out, end, static_cast<long long>(value)).ptr;
  // Shortest representation that parses back to the same float or double.
  if (type == PlyScalarType::Float32) return std::to_chars(out, end, static_cast<float>(value)).ptr;
  return std::to_chars(out, end, value).ptr;
}

// The temporary file being written; removed unless committed.
class TemporaryOutput {
public:
  explicit TemporaryOutput(const std::string& path) : path_(path), tmp_path_(path + ".tmp") {
    file_ = std::fopen(tmp_path_.c_str(), "wb");
    if (!file_)
      fail(path_, "writing '" + tmp_path_ + "'", std::string("cannot open for writing: ") + std::strerror(errno));
  }
  TemporaryOutput(const TemporaryOutput&) = delete;
  TemporaryOutput& operator=(const TemporaryOutput&) = delete;
  ~TemporaryOutput() {
    if (file_) std::fclose(file_);
    if (!committed_) {
      std::error_code ignored;
      if (fs::is_regular_file(tmp_path_, ignored)) fs::remove(tmp_path_, ignored);
    }
  }

  void write(const void* data, std::size_t bytes) {
    if (bytes > 0 && std::fwrite(data, 1, bytes, file_) != bytes) io_failure("write failed");
  }

  // Flushes and syncs the data before the rename, so that after a crash `path` holds
  // either the old file or the complete new one.
  void commit() {
    if (std::fflush(file_) != 0) io_failure("write failed");
    if (fsync(fileno(file_)) != 0) io_failure("fsync failed");
    std::FILE* file = file_;
    file_ = nullptr;
    if (std::fclose(file) != 0) io_failure("close failed");
    std::error_code ec;
    fs::rename(tmp_path_, path_, ec);
    if (ec) fail(path_, "writing", "cannot rename '" + tmp_path_ + "' to '" + path_ + "': " + ec.message());
    committed_ = true;
  }

private:
  [[noreturn]] void io_failure(const std::string& what) {
    fail(path_, "writing '" + tmp_path_ + "'", what + ": " + std::strerror(errno));
  }

  std::string path_;
  std::string tmp_path_;
  std::FILE* file_ = nullptr;
  bool committed_ = false;
};

std::string make_header(const GaussianModel& model, const std::vector<PlyProperty>& layout, PlyFormat format) {
  std::string header = "ply\nformat ";
  header += format == PlyFormat::Ascii             ? "ascii"
            : format == PlyFormat::BinaryBigEndian ? "binary_big_endian"
                                                   : "binary_little_endian";
  header += " 1.0\nelement vertex " + std::to_string(model.count) + "\n";
  for (const PlyProperty& property : layout)
    header += std::string("property ") + ply_scalar_name(property.type) + " " + property.name + "\n";
  header += "end_header\n";
  return header;
}

void write_binary_body(TemporaryOutput& out, const GaussianModel& model, const OutputPlan& plan, bool big_endian,
                       const std::string& path) {
  const bool swap = big_endian != kHostBigEndian;
  const std::size_t rows_per_chunk = std::max<std::size_t>(1, kChunkBytes / plan.row_bytes);
  std::vector<unsigned char> buffer(std::min(rows_per_chunk, model.count) * plan.row_bytes);
  std::atomic<std::size_t> first_bad{kNoRow};
  for (std::size_t first = 0; first < model.count; first += rows_per_chunk) {
    const std::size_t n = std::min(rows_per_chunk, model.count - first);
    if (swap)
      encode_binary_rows<true>(buffer.data(), first, n, model, plan, first_bad);
    else
      encode_binary_rows<false>(buffer.data(), first, n, model, plan, first_bad);
    if (first_bad.load() != kNoRow) fail_unwritable_row(model, plan, first_bad.load(), path);
    out.write(buffer.data(), n * plan.row_bytes);
  }
}

void write_ascii_body(TemporaryOutput& out, const GaussianModel& model, const OutputPlan& plan,
                      const std::string& path) {
  // A value takes at most 24 characters plus its separator.
  const std::size_t max_row_chars = 32 * plan.slots.size() + 1;
  std::vector<char> buffer(std::max<std::size_t>(std::size_t(1) << 20, 2 * max_row_chars));
  char* const buffer_end = buffer.data() + buffer.size();
  char* cursor = buffer.data();
  for (std::size_t g = 0; g < model.count; ++g) {
    for (std::size_t p = 0; p < plan.slots.size(); ++p) {
      const OutputSlot& slot = plan.slots[p];
      const double value = slot.source[g * slot.stride];
      if (!representable(slot.type, value, slot.standard)) fail_unwritable_row(model, plan, g, path);
      if (p > 0) *cursor++ = ' ';
      cursor = format_ascii_value(cursor, buffer_end, slot.type, value);
    }
    *cursor++ = '\n';
    if (!rotation_writable(model, plan, g)) fail_unwritable_row(model, plan, g, path);
    if (static_cast<std::size_t>(buffer_end - cursor) < max_row_chars) {
      out.write(buffer.data(), static_cast<std::size_t>(cursor - buffer.data()));
      cursor = buffer.data();
    }
  }
  out.write(buffer.data(), static_cast<std::size_t>(cursor - buffer.data()));
}

// Compares decimal digit strings as numbers (no overflow for any length).
bool numerically_less(std::string_view a, std::string_view b) {
  const auto strip = [](std::string_view s) {
    const std::size_t first = s.find_first_not_of('0');
    return first == std::string_view::npos ? std::string_view() : s.substr(first);
  };
  a = strip(a);
  b = strip(b);
  if (a.size() != b.size()) return a.size() < b.size();
  return a < b;
}

[[noreturn]] void fail_lookup(const std::string& path, const std::string& problem) {
  throw PlyError("3DGS model '" + path + "': " + problem);
}

} // namespace

// ---------------------------------------------------------------------------------

GaussianModel read_gaussian_ply(const std::string& path) {
  std::error_code ec;
  const fs::file_status status = fs::status(path, ec);
  if (!fs::exists(status)) fail(path, "opening", "no such file");
  if (!fs::is_regular_file(status)) fail(path, "opening", "not a regular file");
  const std::uint64_t file_size = fs::file_size(path, ec);
  if (ec) fail(path, "opening", "cannot get the file size: " + ec.message());
  FileHandle file(std::fopen(path.c_str(), "rb"));
  if (!file) fail(path, "opening", std::string("cannot open: ") + std::strerror(errno));

  FileReader in(path, file.get(), file_size);
  const Header header = parse_header(in, path);
  const Element& vertex = header.elements[header.vertex_element];
  const VertexLayout layout = interpret_vertex_properties(vertex, path);
  check_counts_fit(header, file_size, path);

  GaussianModel model;
  model.sh_degree = layout.sh_degree;
  model.extra_properties = layout.extras;
  for (const ElementProperty& property : vertex.properties)
    model.layout.push_back({property.name, property.type});
  try {
    model.resize(static_cast<std::size_t>(vertex.count), layout.normals);
  } catch (const std::bad_alloc&) {
    fail(path, header_where(vertex.header_line, &vertex),
         "not enough memory for " + std::to_string(vertex.count) + " Gaussians");
  } catch (const std::length_error&) {
    fail(path, header_where(vertex.header_line, &vertex),
         "not enough memory for " + std::to_string(vertex.count) + " Gaussians");
  }
  const std::vector<ValueSlot> slots = make_value_slots(model, vertex, layout);

  if (header.format == PlyFormat::Ascii) {
    AsciiLines lines(in, header.line_count, path);
    for (std::size_t e = 0; e < header.elements.size(); ++e) {
      if (e == header.vertex_element)
        read_ascii_vertices(lines, slots, model, path);
      else
        skip_ascii_element(lines, header.elements[e], path);
    }
    std::string_view line;
    if (lines.next(line))
      fail(path, "line " + std::to_string(lines.line_number()),
           "unexpected data after the last element ('" + header.elements.back().name + "', " +
               std::to_string(header.elements.back().count) +
               " rows declared): the declared counts do not match the data");
  } else {
    for (std::size_t e = 0; e < header.elements.size(); ++e) {
      if (e == header.vertex_element)
        read_binary_vertices(in, header, vertex, slots, model, path);
      else
        skip_binary_element(in, header, header.elements[e], path);
    }
    if (in.offset() != file_size)
      fail(path, "byte offset " + std::to_string(in.offset()),
           std::to_string(file_size - in.offset()) + " trailing bytes after the last element ('" +
               header.elements.back().name + "', " + std::to_string(header.elements.back().count) +
               " rows declared): the declared counts do not match the data");
  }
  return model;
}

void write_gaussian_ply(const std::string& path, const GaussianModel& model, PlyFormat format) {
  validate_model_structure(model, path);
  const std::vector<PlyProperty> layout = model.layout.empty() ? standard_layout(model) : model.layout;
  const OutputPlan plan = plan_output(model, layout);

  TemporaryOutput out(path);
  const std::string header = make_header(model, layout, format);
  out.write(header.data(), header.size());
  if (format == PlyFormat::Ascii)
    write_ascii_body(out, model, plan, path);
  else
    write_binary_body(out, model, plan, format == PlyFormat::BinaryBigEndian, path);
  out.commit();
}

std::string find_model_ply(const std::string& path) {
  std::error_code ec;
  const fs::path root(path);
  const fs::file_status status = fs::status(root, ec);
  if (!fs::exists(status)) fail_lookup(path, "no such file or directory");
  if (fs::is_regular_file(status)) {
    std::string extension = root.extension().string();
    std::transform(extension.begin(), extension.end(), extension.begin(),
                   [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
    if (extension != ".ply") fail_lookup(path, "a file but not a .ply file");
    return path;
  }
  if (!fs::is_directory(status)) fail_lookup(path, "neither a .ply file nor a directory");

  const fs::path point_cloud = root / "point_cloud";
  if (!fs::is_directory(point_cloud, ec))
    fail_lookup(path, "no 'point_cloud' directory in it (expected point_cloud/iteration_<N>/point_cloud.ply)");

  constexpr std::string_view prefix = "iteration_";
  std::string best;
  std::vector<std::string> without_ply;
  fs::directory_iterator entries(point_cloud, ec);
  if (ec) fail_lookup(path, "cannot list '" + point_cloud.string() + "': " + ec.message());
  // Advancing the iterator reports errors by exception only: make them PlyErrors.
  try {
    for (const fs::directory_entry& entry : entries) {
      const std::string name = entry.path().filename().string();
      if (name.size() <= prefix.size() || name.compare(0, prefix.size(), prefix) != 0) continue;
      const std::string_view digits = std::string_view(name).substr(prefix.size());
      if (!std::all_of(digits.begin(), digits.end(), [](char c) { return c >= '0' && c <= '9'; })) continue;
      if (!fs::is_directory(entry.path(), ec)) continue;
      if (!fs::is_regular_file(entry.path() / "point_cloud.ply", ec)) {
        without_ply.push_back(name);
        continue;
      }
      const std::string_view best_digits =
          best.empty() ? std::string_view() : std::string_view(best).substr(prefix.size());
      // Ties (iteration_07 vs iteration_7) go to the lexicographically smaller name, for determinism.
      if (best.empty() || numerically_less(best_digits, digits) ||
          (!numerically_less(digits, best_digits) && name < best))
        best = name;
    }
  } catch (const fs::filesystem_error& error) {
    fail_lookup(path, "cannot list '" + point_cloud.string() + "': " + error.code().message());
  }
  if (best.empty()) {
    if (without_ply.empty()) fail_lookup(path, "no iteration_<N> directory in '" + point_cloud.string() + "'");
    std::sort(without_ply.begin(), without_ply.end());
    std::string listed;
    for (std::size_t i = 0; i < without_ply.size() && i < 5; ++i)
      listed += (i ? ", " : "") + without_ply[i];
    if (without_ply.size() > 5) listed += ", ...";
    fail_lookup(path, "no point_cloud.ply in any of '" + point_cloud.string() + "/{" + listed + "}'");
  }
  return (point_cloud / best / "point_cloud.ply").string();
}

} // namespace ipg

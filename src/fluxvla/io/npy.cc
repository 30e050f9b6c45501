#include "fluxvla/io/npy.h"

#include <algorithm>
#include <cctype>
#include <cstring>
#include <limits>
#include <optional>

#include <fmt/format.h>

#include "fluxvla/core/error.h"
#include "fluxvla/io/atomic_file_writer.h"
#include "fluxvla/io/mapped_file.h"

namespace fluxvla::io {
namespace {

constexpr char kMagic[] = "\x93NUMPY";
constexpr size_t kMagicSize = 6;

// A tiny parser for the dict literal numpy writes: keys are quoted strings; values are quoted
// strings, True/False, or tuples of integers. Anything else is a FormatError.
class HeaderParser {
 public:
  HeaderParser(std::string_view text, const std::string& what) : text_(text), what_(what) {}

  void parse(NpyHeader* header) {
    bool have_descr = false, have_order = false, have_shape = false;
    skip_space();
    expect('{');
    while (true) {
      skip_space();
      if (peek() == '}') {
        ++pos_;
        break;
      }
      const std::string key = parse_string();
      skip_space();
      expect(':');
      skip_space();
      if (key == "descr") {
        if (peek() == '[') fail("structured dtypes (a descr list) are not supported");
        header->descr = parse_string();
        have_descr = true;
      } else if (key == "fortran_order") {
        header->fortran_order = parse_bool();
        have_order = true;
      } else if (key == "shape") {
        header->shape = parse_shape();
        have_shape = true;
      } else {
        fail(fmt::format("unexpected key '{}'", key));
      }
      skip_space();
      if (peek() == ',') {
        ++pos_;
        continue;
      }
      skip_space();
      expect('}');
      break;
    }
    skip_space();
    if (pos_ != text_.size()) fail("trailing characters after the dict");
    if (!have_descr || !have_order || !have_shape)
      fail("needs the keys 'descr', 'fortran_order' and 'shape'");
  }

 private:
  [[noreturn]] void fail(const std::string& message) const {
    throw FormatError(fmt::format("{}: npy header: {} (at character {} of \"{}\")", what_, message, pos_,
                                  std::string(text_.substr(0, 200))));
  }
  char peek() const { return pos_ < text_.size() ? text_[pos_] : '\0'; }
  void skip_space() {
    while (pos_ < text_.size() && (text_[pos_] == ' ' || text_[pos_] == '\n' || text_[pos_] == '\t')) ++pos_;
  }
  void expect(char c) {
    if (peek() != c) fail(fmt::format("expected '{}'", c));
    ++pos_;
  }
  std::string parse_string() {
    const char quote = peek();
    if (quote != '\'' && quote != '"') fail("expected a quoted string");
    ++pos_;
    const size_t start = pos_;
    while (pos_ < text_.size() && text_[pos_] != quote) {
      if (text_[pos_] == '\\') fail("escapes in strings are not supported");
      ++pos_;
    }
    if (pos_ >= text_.size()) fail("unterminated string");
    std::string out(text_.substr(start, pos_ - start));
    ++pos_;
    return out;
  }
  bool parse_bool() {
    if (text_.substr(pos_, 4) == "True") {
      pos_ += 4;
      return true;
    }
    if (text_.substr(pos_, 5) == "False") {
      pos_ += 5;
      return false;
    }
    fail("expected True or False");
  }
  Shape parse_shape() {
    Shape shape;
    expect('(');
    while (true) {
      skip_space();
      if (peek() == ')') {
        ++pos_;
        return shape;
      }
      if (!std::isdigit(static_cast<unsigned char>(peek())))
        fail("shape entries must be non-negative integers");
      int64_t v = 0;
      while (std::isdigit(static_cast<unsigned char>(peek()))) {
        const int d = peek() - '0';
        if (v > (std::numeric_limits<int64_t>::max() - d) / 10) fail("shape entry overflows int64");
        v = v * 10 + d;
        ++pos_;
      }
      if (peek() == 'L') ++pos_;  // Python 2 longs
      shape.push_back(v);
      skip_space();
      if (peek() == ',') {
        ++pos_;
        continue;
      }
      skip_space();
      expect(')');
      return shape;
    }
  }

  std::string_view text_;
  const std::string& what_;
  size_t pos_ = 0;
};

struct DescrInfo {
  DType dtype;
  bool big_endian;
};

std::optional<DescrInfo> parse_descr(const std::string& descr) {
  if (descr.size() < 3) return std::nullopt;
  const char order = descr[0];
  const std::string kind = descr.substr(1);
  bool big = false;
  if (order == '>') {
    big = true;
  } else if (order != '<' && order != '|' && order != '=') {
    return std::nullopt;
  }
  struct Entry {
    const char* kind;
    DType dtype;
  };
  static constexpr Entry kEntries[] = {
      {"b1", DType::kBool},    {"u1", DType::kUInt8},   {"i1", DType::kInt8},
      {"i2", DType::kInt16},   {"i4", DType::kInt32},   {"i8", DType::kInt64},
      {"f2", DType::kFloat16}, {"f4", DType::kFloat32}, {"f8", DType::kFloat64},
  };
  for (const auto& e : kEntries) {
    if (kind == e.kind) {
      if (dtype_size(e.dtype) == 1) big = false;
      return DescrInfo{e.dtype, big};
    }
  }
  return std::nullopt;
}

uint32_t read_le(const uint8_t* p, int n) {
  uint32_t v = 0;
  for (int i = n - 1; i >= 0; --i) v = (v << 8) | p[i];
  return v;
}

}  // namespace

std::string npy_descr(DType dtype) {
  switch (dtype) {
    case DType::kBool: return "|b1";
    case DType::kUInt8: return "|u1";
    case DType::kInt8: return "|i1";
    case DType::kInt16: return "<i2";
    case DType::kInt32: return "<i4";
    case DType::kInt64: return "<i8";
    case DType::kFloat16: return "<f2";
    case DType::kFloat32: return "<f4";
    case DType::kFloat64: return "<f8";
    case DType::kBFloat16: break;
  }
  throw InvalidArgument(
      "npy: bfloat16 has no NumPy dtype; convert with Array::to(DType::kFloat32) first (exact), or use "
      "safetensors");
}

NpyHeader parse_npy_header(std::span<const uint8_t> bytes, const std::string& what) {
  if (bytes.size() < kMagicSize + 2 || std::memcmp(bytes.data(), kMagic, kMagicSize) != 0) {
    throw FormatError(fmt::format("{}: not an npy file (magic \\x93NUMPY missing)", what));
  }
  NpyHeader header;
  header.major_version = bytes[6];
  header.minor_version = bytes[7];
  size_t length_bytes = 0;
  if (header.major_version == 1) {
    length_bytes = 2;
  } else if (header.major_version == 2 || header.major_version == 3) {
    length_bytes = 4;
  } else {
    throw FormatError(fmt::format("{}: unsupported npy version {}.{} (1.0, 2.0 and 3.0 are read)", what,
                                  header.major_version, header.minor_version));
  }
  const size_t prefix = kMagicSize + 2 + length_bytes;
  if (bytes.size() < prefix) throw FormatError(fmt::format("{}: truncated npy header length", what));
  const size_t header_len = read_le(bytes.data() + 8, static_cast<int>(length_bytes));
  if (header_len > bytes.size() - prefix) {
    throw FormatError(fmt::format("{}: npy header of {} bytes runs past the end of the data ({} bytes)", what,
                                  header_len, bytes.size()));
  }
  header.data_offset = prefix + header_len;
  const std::string_view text(reinterpret_cast<const char*>(bytes.data() + prefix), header_len);
  if (header.major_version < 3) {
    for (const char c : text) {
      if (static_cast<unsigned char>(c) > 127)
        throw FormatError(fmt::format("{}: npy header is not ASCII", what));
    }
  }
  HeaderParser(text, what).parse(&header);
  if (header.descr.find('O') != std::string::npos) {
    throw FormatError(fmt::format(
        "{}: object arrays (descr '{}') hold pickled Python objects and are refused", what, header.descr));
  }
  const auto info = parse_descr(header.descr);
  if (!info) {
    throw FormatError(fmt::format(
        "{}: unsupported npy descr '{}' (supported: |b1 |u1 |i1 <i2 <i4 <i8 <f2 <f4 <f8, either byte order)",
        what, header.descr));
  }
  header.dtype = info->dtype;
  header.big_endian = info->big_endian;
  return header;
}

Array decode_npy(std::span<const uint8_t> bytes, const std::string& what) {
  const NpyHeader header = parse_npy_header(bytes, what);
  if (header.fortran_order) {
    throw FormatError(
        fmt::format("{}: fortran_order arrays are not supported (save with np.ascontiguousarray)", what));
  }
  Array out;
  try {
    out = Array::zeros(header.dtype, header.shape);
  } catch (const InvalidArgument& e) {
    throw FormatError(fmt::format("{}: npy shape {}: {}", what, shape_to_string(header.shape), e.what()));
  }
  const size_t available = bytes.size() - header.data_offset;
  const size_t elem = dtype_size(header.dtype);
  if (static_cast<uint64_t>(out.numel()) > std::numeric_limits<uint64_t>::max() / elem) {
    throw FormatError(fmt::format("{}: npy shape {} overflows", what, shape_to_string(header.shape)));
  }
  if (out.nbytes() != available) {
    throw FormatError(fmt::format("{}: npy {} {} needs {} data bytes but {} follow the header", what,
                                  header.descr, shape_to_string(header.shape), out.nbytes(), available));
  }
  uint8_t* dst = static_cast<uint8_t*>(out.raw_mutable());
  const uint8_t* src = bytes.data() + header.data_offset;
  if (out.nbytes() > 0) std::memcpy(dst, src, out.nbytes());
  if (header.big_endian) {
    for (size_t i = 0; i < out.nbytes(); i += elem) std::reverse(dst + i, dst + i + elem);
  }
  if (header.dtype == DType::kBool) {
    for (size_t i = 0; i < out.nbytes(); ++i) {
      if (dst[i] > 1) {
        throw FormatError(fmt::format("{}: bool element {} has byte value {} (must be 0 or 1)", what, i,
                                      static_cast<int>(dst[i])));
      }
    }
  }
  return out;
}

Array read_npy(const std::filesystem::path& path) {
  const auto mapping = MappedFile::open(path);
  return decode_npy(mapping->bytes(), mapping->path());
}

std::string encode_npy(const Array& array) {
  std::string dict = "{'descr': '" + npy_descr(array.dtype()) + "', 'fortran_order': False, 'shape': (";
  for (size_t i = 0; i < array.ndim(); ++i) dict += std::to_string(array.shape()[i]) + ", ";
  if (array.ndim() > 1) dict.resize(dict.size() - 2);  // numpy writes (3,) but (2, 3)
  if (array.ndim() == 1) dict.resize(dict.size() - 1);
  dict += "), }";
  int major = 1;
  size_t prefix = 10;
  // Pad with spaces, end with '\n', data at a multiple of 64.
  size_t total = ((prefix + dict.size() + 1 + 63) / 64) * 64;
  if (total - prefix > 65535) {
    major = 2;
    prefix = 12;
    total = ((prefix + dict.size() + 1 + 63) / 64) * 64;
  }
  const size_t header_len = total - prefix;
  dict.append(header_len - dict.size() - 1, ' ');
  dict.push_back('\n');
  std::string out(kMagic, kMagicSize);
  out.push_back(static_cast<char>(major));
  out.push_back(0);
  for (size_t i = 0; i < prefix - 8; ++i) out.push_back(static_cast<char>((header_len >> (8 * i)) & 0xff));
  out += dict;
  out.append(static_cast<const char*>(array.raw()), array.nbytes());
  return out;
}

void write_npy(const std::filesystem::path& path, const Array& array) {
  const std::string bytes = encode_npy(array);
  AtomicFileWriter out(path);
  out.write(bytes);
  out.commit();
}

}  // namespace fluxvla::io

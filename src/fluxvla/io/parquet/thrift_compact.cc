#include "fluxvla/io/parquet/thrift_compact.h"

#include <fmt/format.h>

#include <cstring>

#include "fluxvla/core/error.h"

namespace fluxvla::io::parquet {
namespace {

int64_t unzigzag(uint64_t v) { return static_cast<int64_t>(v >> 1) ^ -static_cast<int64_t>(v & 1); }
uint64_t zigzag(int64_t v) { return (static_cast<uint64_t>(v) << 1) ^ static_cast<uint64_t>(v >> 63); }

bool valid_type(uint8_t t) { return t <= static_cast<uint8_t>(ThriftType::kStruct); }

}  // namespace

ThriftCompactReader::ThriftCompactReader(const uint8_t* data, size_t size, std::string context)
    : data_(data), size_(size), context_(std::move(context)) {}

void ThriftCompactReader::fail(const std::string& what) const {
  throw FormatError(fmt::format("{}: {} (at byte {} of {})", context_, what, pos_, size_));
}

uint8_t ThriftCompactReader::byte() {
  if (pos_ >= size_) fail("truncated thrift data");
  return data_[pos_++];
}

uint64_t ThriftCompactReader::varint() {
  uint64_t result = 0;
  for (int shift = 0; shift < 64; shift += 7) {
    const uint8_t b = byte();
    result |= static_cast<uint64_t>(b & 0x7f) << shift;
    if ((b & 0x80) == 0) return result;
  }
  fail("varint longer than 10 bytes");
}

void ThriftCompactReader::struct_begin() {
  if (last_field_id_.size() >= kMaxDepth) fail("thrift structs nested too deeply");
  last_field_id_.push_back(0);
}

void ThriftCompactReader::struct_end() {
  if (last_field_id_.empty()) fail("unbalanced thrift struct");
  last_field_id_.pop_back();
}

ThriftCompactReader::FieldHeader ThriftCompactReader::field() {
  const uint8_t b = byte();
  const uint8_t type = b & 0x0f;
  if (type == 0) return {ThriftType::kStop, 0};
  if (!valid_type(type)) fail(fmt::format("invalid thrift field type {}", type));
  const uint8_t delta = b >> 4;
  int16_t id;
  if (delta != 0) {
    id = static_cast<int16_t>(last_field_id_.back() + delta);
  } else {
    id = read_i16();
  }
  last_field_id_.back() = id;
  return {static_cast<ThriftType>(type), id};
}

bool ThriftCompactReader::read_bool(const FieldHeader& header) {
  if (header.type == ThriftType::kBoolTrue) return true;
  if (header.type == ThriftType::kBoolFalse) return false;
  fail(fmt::format("field {} should be a bool", header.id));
}

bool ThriftCompactReader::read_bool_element() { return byte() == 1; }
int8_t ThriftCompactReader::read_byte() { return static_cast<int8_t>(byte()); }

int16_t ThriftCompactReader::read_i16() {
  const int64_t v = unzigzag(varint());
  if (v < INT16_MIN || v > INT16_MAX) fail("i16 out of range");
  return static_cast<int16_t>(v);
}

int32_t ThriftCompactReader::read_i32() {
  const int64_t v = unzigzag(varint());
  if (v < INT32_MIN || v > INT32_MAX) fail("i32 out of range");
  return static_cast<int32_t>(v);
}

int64_t ThriftCompactReader::read_i64() { return unzigzag(varint()); }

double ThriftCompactReader::read_double() {
  if (remaining() < 8) fail("truncated double");
  double v;
  std::memcpy(&v, data_ + pos_, 8);
  pos_ += 8;
  return v;
}

std::string ThriftCompactReader::read_binary() {
  const uint64_t n = varint();
  if (n > remaining()) fail(fmt::format("binary length {} exceeds the {} bytes left", n, remaining()));
  std::string out(reinterpret_cast<const char*>(data_ + pos_), n);
  pos_ += n;
  return out;
}

std::pair<ThriftType, uint32_t> ThriftCompactReader::list_begin() {
  const uint8_t b = byte();
  const uint8_t type = b & 0x0f;
  if (!valid_type(type) || type == 0) fail(fmt::format("invalid thrift list element type {}", type));
  uint64_t n = b >> 4;
  if (n == 15) n = varint();
  // Every element takes at least one byte except bools-in-headers, which lists never use.
  if (n > remaining()) fail(fmt::format("list of {} elements exceeds the {} bytes left", n, remaining()));
  return {static_cast<ThriftType>(type), static_cast<uint32_t>(n)};
}

void ThriftCompactReader::skip(ThriftType type) { skip_depth(type, 0); }

void ThriftCompactReader::skip_depth(ThriftType type, int depth) {
  if (depth > kMaxDepth) fail("thrift value nested too deeply");
  switch (type) {
    case ThriftType::kBoolTrue:
    case ThriftType::kBoolFalse: return;  // value was in the field header
    case ThriftType::kByte: byte(); return;
    case ThriftType::kI16:
    case ThriftType::kI32:
    case ThriftType::kI64: varint(); return;
    case ThriftType::kDouble:
      if (remaining() < 8) fail("truncated double");
      pos_ += 8;
      return;
    case ThriftType::kBinary: {
      const uint64_t n = varint();
      if (n > remaining()) fail("truncated binary");
      pos_ += n;
      return;
    }
    case ThriftType::kList:
    case ThriftType::kSet: {
      auto [element, n] = list_begin();
      for (uint32_t i = 0; i < n; ++i) {
        if (element == ThriftType::kBoolTrue || element == ThriftType::kBoolFalse) {
          byte();
        } else {
          skip_depth(element, depth + 1);
        }
      }
      return;
    }
    case ThriftType::kMap: {
      const uint64_t n = varint();
      if (n == 0) return;
      const uint8_t kv = byte();
      const auto key = static_cast<ThriftType>(kv >> 4), value = static_cast<ThriftType>(kv & 0x0f);
      if (!valid_type(kv >> 4) || !valid_type(kv & 0x0f)) fail("invalid thrift map types");
      if (n > remaining()) fail("thrift map larger than the data left");
      for (uint64_t i = 0; i < n; ++i) {
        skip_depth(key, depth + 1);
        skip_depth(value, depth + 1);
      }
      return;
    }
    case ThriftType::kStruct: {
      struct_begin();
      for (;;) {
        const FieldHeader h = field();
        if (h.type == ThriftType::kStop) break;
        skip_depth(h.type, depth + 1);
      }
      struct_end();
      return;
    }
    case ThriftType::kStop: fail("unexpected thrift stop");
  }
}

void ThriftCompactWriter::varint(uint64_t value) {
  while (value >= 0x80) {
    out_.push_back(static_cast<char>((value & 0x7f) | 0x80));
    value >>= 7;
  }
  out_.push_back(static_cast<char>(value));
}

void ThriftCompactWriter::struct_begin() { last_field_id_.push_back(0); }

void ThriftCompactWriter::struct_end() {
  out_.push_back(0);
  last_field_id_.pop_back();
}

void ThriftCompactWriter::field(ThriftType type, int16_t id) {
  const int delta = id - last_field_id_.back();
  if (delta > 0 && delta <= 15) {
    out_.push_back(static_cast<char>((delta << 4) | static_cast<uint8_t>(type)));
  } else {
    out_.push_back(static_cast<char>(type));
    varint(zigzag(id));
  }
  last_field_id_.back() = id;
}

void ThriftCompactWriter::bool_field(int16_t id, bool value) {
  field(value ? ThriftType::kBoolTrue : ThriftType::kBoolFalse, id);
}

void ThriftCompactWriter::i32_field(int16_t id, int32_t value) {
  field(ThriftType::kI32, id);
  write_i32(value);
}

void ThriftCompactWriter::i64_field(int16_t id, int64_t value) {
  field(ThriftType::kI64, id);
  write_i64(value);
}

void ThriftCompactWriter::binary_field(int16_t id, std::string_view value) {
  field(ThriftType::kBinary, id);
  write_binary(value);
}

void ThriftCompactWriter::list_begin(int16_t id, ThriftType element_type, uint32_t size) {
  field(ThriftType::kList, id);
  list_header(element_type, size);
}

void ThriftCompactWriter::list_header(ThriftType element_type, uint32_t size) {
  if (size < 15) {
    out_.push_back(static_cast<char>((size << 4) | static_cast<uint8_t>(element_type)));
  } else {
    out_.push_back(static_cast<char>(0xf0 | static_cast<uint8_t>(element_type)));
    varint(size);
  }
}

void ThriftCompactWriter::write_i32(int32_t value) { varint(zigzag(value)); }
void ThriftCompactWriter::write_i64(int64_t value) { varint(zigzag(value)); }

void ThriftCompactWriter::write_binary(std::string_view value) {
  varint(value.size());
  out_.append(value.data(), value.size());
}

}  // namespace fluxvla::io::parquet

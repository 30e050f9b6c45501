// Thrift compact protocol: the encoding of Parquet's footer and page headers.
//
// ThriftCompactReader reads from a bounded byte range and never reads past it: every read checks
// the remaining length and throws FormatError("<context>: ...") on truncation, oversized lengths,
// invalid types or nesting deeper than kMaxDepth (so hostile input cannot exhaust the stack).
// ThriftCompactWriter appends to a std::string.
// Spec: Apache Thrift "compact protocol" (field header nibbles, zigzag varints, list headers).
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace fluxvla::io::parquet {

enum class ThriftType : uint8_t {
  kStop = 0,
  kBoolTrue = 1,
  kBoolFalse = 2,
  kByte = 3,
  kI16 = 4,
  kI32 = 5,
  kI64 = 6,
  kDouble = 7,
  kBinary = 8,
  kList = 9,
  kSet = 10,
  kMap = 11,
  kStruct = 12,
};

class ThriftCompactReader {
 public:
  static constexpr int kMaxDepth = 64;

  // `context` prefixes every error (e.g. "file.parquet: footer").
  ThriftCompactReader(const uint8_t* data, size_t size, std::string context);

  struct FieldHeader {
    ThriftType type;
    int16_t id;
  };
  // Enters a struct (resets the field-id delta base).
  void struct_begin();
  void struct_end();
  // Next field header; type kStop ends the struct.
  FieldHeader field();

  bool read_bool(const FieldHeader& header);  // a bool field's value lives in its header
  bool read_bool_element();                   // a bool inside a list
  int8_t read_byte();
  int16_t read_i16();
  int32_t read_i32();
  int64_t read_i64();
  double read_double();
  std::string read_binary();
  // List or set header: element type and count (count bounded by the bytes remaining).
  std::pair<ThriftType, uint32_t> list_begin();

  // Skips a value of `type` (recursively for containers), bounded by kMaxDepth.
  void skip(ThriftType type);

  size_t position() const { return pos_; }
  size_t remaining() const { return size_ - pos_; }
  [[noreturn]] void fail(const std::string& what) const;

 private:
  uint8_t byte();
  uint64_t varint();
  void skip_depth(ThriftType type, int depth);

  const uint8_t* data_;
  size_t size_;
  size_t pos_ = 0;
  std::string context_;
  std::vector<int16_t> last_field_id_;
};

class ThriftCompactWriter {
 public:
  void struct_begin();
  void struct_end();  // writes the stop byte
  void field(ThriftType type, int16_t id);
  void bool_field(int16_t id, bool value);
  void i32_field(int16_t id, int32_t value);
  void i64_field(int16_t id, int64_t value);
  void binary_field(int16_t id, std::string_view value);
  void list_begin(int16_t id, ThriftType element_type, uint32_t size);  // field header + list header
  void list_header(ThriftType element_type, uint32_t size);
  void write_i32(int32_t value);
  void write_i64(int64_t value);
  void write_binary(std::string_view value);
  void write_byte(uint8_t value) { out_.push_back(static_cast<char>(value)); }

  const std::string& bytes() const { return out_; }
  std::string take() { return std::move(out_); }

 private:
  void varint(uint64_t value);
  std::string out_;
  std::vector<int16_t> last_field_id_{0};
};

}  // namespace fluxvla::io::parquet

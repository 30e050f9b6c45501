// Parquet value and level encodings, decode and (where the writer needs them) encode.
//
// Decoders read from a bounded byte range and throw FormatError("<context>: ...") on truncated or
// inconsistent input; they never read past `size`. Fixed-width values are produced as raw
// little-endian bytes appended to a std::vector<uint8_t>; byte arrays as ByteArrays
// (concatenated bytes + offsets). Booleans are produced one byte (0/1) per value.
// Spec: Apache Parquet "Encodings.md" (PLAIN, RLE/bit-packed hybrid, dictionary,
// DELTA_BINARY_PACKED, DELTA_LENGTH_BYTE_ARRAY, DELTA_BYTE_ARRAY, BYTE_STREAM_SPLIT).
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace fluxvla::io::parquet {

struct ByteArrays {
  std::string bytes;
  std::vector<int64_t> offsets{0};  // size() + 1 entries

  size_t size() const { return offsets.size() - 1; }
  std::string_view at(size_t i) const {
    return std::string_view(bytes).substr(offsets[i], offsets[i + 1] - offsets[i]);
  }
  void append(const void* data, size_t n) {
    bytes.append(static_cast<const char*>(data), n);
    offsets.push_back(static_cast<int64_t>(bytes.size()));
  }
  void clear() {
    bytes.clear();
    offsets.assign(1, 0);
  }
};

// Number of bits needed for values in [0, max_value].
int bit_width_for(uint64_t max_value);

// RLE / bit-packed hybrid.
class RleDecoder {
 public:
  RleDecoder(const uint8_t* data, size_t size, int bit_width, const std::string* context);
  // Decodes exactly n values. Throws if the data ends first.
  void decode(uint32_t* out, size_t n);
  void decode(int16_t* out, size_t n);

 private:
  template <class T>
  void decode_impl(T* out, size_t n);
  [[noreturn]] void fail(const std::string& what) const;
  bool next_run();
  const uint8_t* data_;
  size_t size_;
  size_t pos_ = 0;
  int bit_width_;
  const std::string* context_;
  // Current run.
  bool literal_ = false;
  uint32_t run_value_ = 0;
  size_t run_left_ = 0;
  // Literal (bit-packed) state.
  const uint8_t* literal_data_ = nullptr;
  size_t literal_bytes_ = 0;  // bytes of the current bit-packed run present in the buffer
  size_t literal_bit_ = 0;
};

// Appends the hybrid encoding of `values` (each < 2^bit_width).
void rle_encode(const uint32_t* values, size_t n, int bit_width, std::string* out);

// PLAIN. Each returns the number of input bytes consumed.
size_t decode_plain_fixed(const uint8_t* in, size_t size, size_t n, size_t width, std::vector<uint8_t>* out,
                          const std::string& context);
size_t decode_plain_bool(const uint8_t* in, size_t size, size_t n, std::vector<uint8_t>* out,
                         const std::string& context);
size_t decode_plain_byte_array(const uint8_t* in, size_t size, size_t n, ByteArrays* out,
                               const std::string& context);

// DELTA_BINARY_PACKED of n int32 (width 4) or int64 (width 8) values; returns bytes consumed.
size_t decode_delta_binary_packed(const uint8_t* in, size_t size, size_t n, size_t width,
                                  std::vector<uint8_t>* out, const std::string& context);
size_t decode_delta_length_byte_array(const uint8_t* in, size_t size, size_t n, ByteArrays* out,
                                      const std::string& context);
size_t decode_delta_byte_array(const uint8_t* in, size_t size, size_t n, ByteArrays* out,
                               const std::string& context);
// BYTE_STREAM_SPLIT of n values of `width` bytes; needs exactly n * width bytes.
size_t decode_byte_stream_split(const uint8_t* in, size_t size, size_t n, size_t width,
                                std::vector<uint8_t>* out, const std::string& context);

}  // namespace fluxvla::io::parquet

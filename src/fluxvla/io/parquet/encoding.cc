#include "fluxvla/io/parquet/encoding.h"

#include <fmt/format.h>

#include <cstring>

#include "fluxvla/core/error.h"

namespace fluxvla::io::parquet {
namespace {

[[noreturn]] void fail_at(const std::string& context, const std::string& what) {
  throw FormatError(fmt::format("{}: {}", context, what));
}

// Unsigned LEB128; advances *pos; throws on truncation.
uint64_t read_varint(const uint8_t* in, size_t size, size_t* pos, const std::string& context) {
  uint64_t result = 0;
  for (int shift = 0; shift < 64; shift += 7) {
    if (*pos >= size) fail_at(context, "truncated varint");
    const uint8_t b = in[(*pos)++];
    result |= static_cast<uint64_t>(b & 0x7f) << shift;
    if ((b & 0x80) == 0) return result;
  }
  fail_at(context, "varint longer than 10 bytes");
}

void write_varint(uint64_t v, std::string* out) {
  while (v >= 0x80) {
    out->push_back(static_cast<char>((v & 0x7f) | 0x80));
    v >>= 7;
  }
  out->push_back(static_cast<char>(v));
}

// Reads `bit_width` bits starting at bit `bit` of `data` (LSB first). Caller guarantees bounds.
inline uint64_t read_bits(const uint8_t* data, size_t bit, int bit_width) {
  uint64_t value = 0;
  int got = 0;
  size_t byte = bit / 8;
  int offset = static_cast<int>(bit % 8);
  while (got < bit_width) {
    const int take = std::min(8 - offset, bit_width - got);
    value |= static_cast<uint64_t>((data[byte] >> offset) & ((1u << take) - 1)) << got;
    got += take;
    offset = 0;
    ++byte;
  }
  return value;
}

// Unpacks `count` values of `w` bits (w <= 32) starting at `bit`; uses 8-byte windows where the
// buffer allows and the byte-wise path near its end.
template <class T>
void unpack_bits(const uint8_t* data, size_t data_bytes, size_t bit, int w, T* out, size_t count) {
  const uint64_t mask = (uint64_t{1} << w) - 1;
  for (size_t i = 0; i < count; ++i, bit += w) {
    const size_t byte = bit >> 3;
    if (byte + 8 <= data_bytes) {
      uint64_t word;
      std::memcpy(&word, data + byte, 8);
      out[i] = static_cast<T>((word >> (bit & 7)) & mask);
    } else {
      out[i] = static_cast<T>(read_bits(data, bit, w));
    }
  }
}

}  // namespace

int bit_width_for(uint64_t max_value) {
  int w = 0;
  while (max_value > 0) {
    ++w;
    max_value >>= 1;
  }
  return w;
}

RleDecoder::RleDecoder(const uint8_t* data, size_t size, int bit_width, const std::string* context)
    : data_(data), size_(size), bit_width_(bit_width), context_(context) {
  if (bit_width < 0 || bit_width > 32) fail(fmt::format("invalid RLE bit width {}", bit_width));
}

void RleDecoder::fail(const std::string& what) const { fail_at(*context_, what); }

bool RleDecoder::next_run() {
  if (pos_ >= size_) return false;
  const uint64_t header = read_varint(data_, size_, &pos_, *context_);
  if (header & 1) {
    const uint64_t groups = header >> 1;
    const uint64_t bytes = groups * static_cast<uint64_t>(bit_width_);  // 8 values * w bits / 8
    if (groups == 0) fail("empty bit-packed run");
    if (bytes > size_ - pos_) {
      // Writers may end the last run early: keep only the whole values actually present.
      const uint64_t available_values = (static_cast<uint64_t>(size_ - pos_) * 8) / std::max(bit_width_, 1);
      if (bit_width_ == 0) {
        run_left_ = groups * 8;
      } else {
        run_left_ = available_values;
      }
      literal_ = true;
      literal_data_ = data_ + pos_;
      literal_bytes_ = size_ - pos_;
      literal_bit_ = 0;
      pos_ = size_;
      return run_left_ > 0;
    }
    literal_ = true;
    literal_data_ = data_ + pos_;
    literal_bytes_ = bytes;
    literal_bit_ = 0;
    run_left_ = groups * 8;
    pos_ += bytes;
  } else {
    run_left_ = header >> 1;
    const size_t value_bytes = (bit_width_ + 7) / 8;
    if (value_bytes > size_ - pos_) fail("truncated RLE run value");
    uint32_t v = 0;
    for (size_t i = 0; i < value_bytes; ++i) v |= static_cast<uint32_t>(data_[pos_ + i]) << (8 * i);
    pos_ += value_bytes;
    if (bit_width_ < 32 && (v >> bit_width_) != 0)
      fail(fmt::format("RLE value {} does not fit {} bits", v, bit_width_));
    run_value_ = v;
    literal_ = false;
  }
  return true;
}

void RleDecoder::decode(uint32_t* out, size_t n) { decode_impl(out, n); }
void RleDecoder::decode(int16_t* out, size_t n) { decode_impl(out, n); }

template <class T>
void RleDecoder::decode_impl(T* out, size_t n) {
  size_t done = 0;
  while (done < n) {
    if (run_left_ == 0) {
      if (!next_run()) fail(fmt::format("RLE data ended after {} of {} values", done, n));
      continue;
    }
    const size_t take = std::min(run_left_, n - done);
    if (literal_) {
      if (bit_width_ == 0) {
        std::fill(out + done, out + done + take, T{0});
      } else {
        unpack_bits(literal_data_, literal_bytes_, literal_bit_, bit_width_, out + done, take);
        literal_bit_ += take * bit_width_;
      }
    } else {
      std::fill(out + done, out + done + take, static_cast<T>(run_value_));
    }
    run_left_ -= take;
    done += take;
  }
}

void rle_encode(const uint32_t* values, size_t n, int bit_width, std::string* out) {
  // Groups of 8: a group of 8 equal values extends or starts an RLE run; any other group joins a
  // bit-packed run. The tail (< 8 values) extends a matching RLE run or becomes a padded literal
  // group, which is allowed only at the end of the data.
  const size_t value_bytes = (bit_width + 7) / 8;
  std::vector<uint32_t> literals;
  uint32_t run_value = 0;
  size_t run_length = 0;
  auto flush_run = [&] {
    if (run_length == 0) return;
    write_varint(static_cast<uint64_t>(run_length) << 1, out);
    for (size_t i = 0; i < value_bytes; ++i) out->push_back(static_cast<char>((run_value >> (8 * i)) & 0xff));
    run_length = 0;
  };
  auto flush_literals = [&] {
    if (literals.empty()) return;
    while (literals.size() % 8) literals.push_back(0);
    write_varint(((literals.size() / 8) << 1) | 1, out);
    std::vector<uint8_t> packed(literals.size() * bit_width / 8, 0);
    size_t bit = 0;
    for (uint32_t v : literals) {
      for (int b = 0; b < bit_width; ++b, ++bit) {
        if ((v >> b) & 1u) packed[bit / 8] |= static_cast<uint8_t>(1u << (bit % 8));
      }
    }
    out->append(reinterpret_cast<const char*>(packed.data()), packed.size());
    literals.clear();
  };
  size_t i = 0;
  for (; i + 8 <= n; i += 8) {
    bool same = true;
    for (size_t k = 1; k < 8; ++k) same &= values[i + k] == values[i];
    if (same) {
      if (run_length > 0 && run_value == values[i]) {
        run_length += 8;
      } else {
        flush_literals();
        flush_run();
        run_value = values[i];
        run_length = 8;
      }
    } else {
      flush_run();
      literals.insert(literals.end(), values + i, values + i + 8);
    }
  }
  if (i < n) {
    bool tail_matches_run = run_length > 0;
    for (size_t k = i; k < n && tail_matches_run; ++k) tail_matches_run = values[k] == run_value;
    if (tail_matches_run) {
      run_length += n - i;
    } else {
      flush_run();
      literals.insert(literals.end(), values + i, values + n);
    }
  }
  flush_literals();
  flush_run();
}

size_t decode_plain_fixed(const uint8_t* in, size_t size, size_t n, size_t width, std::vector<uint8_t>* out,
                          const std::string& context) {
  if (width != 0 && n > size / width) {
    fail_at(context, fmt::format("PLAIN data holds {} bytes, {} values of {} bytes need {}", size, n, width,
                                 n * width));
  }
  const size_t bytes = n * width;
  out->insert(out->end(), in, in + bytes);
  return bytes;
}

size_t decode_plain_bool(const uint8_t* in, size_t size, size_t n, std::vector<uint8_t>* out,
                         const std::string& context) {
  const size_t bytes = (n + 7) / 8;
  if (bytes > size) fail_at(context, fmt::format("PLAIN booleans need {} bytes, page has {}", bytes, size));
  const size_t start = out->size();
  out->resize(start + n);
  for (size_t i = 0; i < n; ++i) (*out)[start + i] = (in[i / 8] >> (i % 8)) & 1;
  return bytes;
}

size_t decode_plain_byte_array(const uint8_t* in, size_t size, size_t n, ByteArrays* out,
                               const std::string& context) {
  // Every value carries a 4-byte length: a count the page cannot hold is an error before anything is
  // allocated (a hostile num_values would otherwise reserve gigabytes; found by the fuzzer).
  if (n > size / 4) {
    fail_at(context,
            fmt::format("PLAIN byte arrays: {} values need at least {} bytes, page has {}", n, 4 * n, size));
  }
  size_t pos = 0;
  out->offsets.reserve(out->offsets.size() + n);
  for (size_t i = 0; i < n; ++i) {
    if (size - pos < 4) fail_at(context, fmt::format("PLAIN byte array {} of {}: truncated length", i, n));
    uint32_t length;
    std::memcpy(&length, in + pos, 4);
    pos += 4;
    if (length > size - pos) {
      fail_at(context, fmt::format("PLAIN byte array {} of {}: length {} exceeds the {} bytes left", i, n,
                                   length, size - pos));
    }
    out->append(in + pos, length);
    pos += length;
  }
  return pos;
}

namespace {

// Decodes DELTA_BINARY_PACKED into int64 values.
size_t decode_delta_values(const uint8_t* in, size_t size, size_t n, std::vector<int64_t>* values,
                           const std::string& context) {
  size_t pos = 0;
  const uint64_t block_size = read_varint(in, size, &pos, context);
  const uint64_t miniblocks = read_varint(in, size, &pos, context);
  const uint64_t total = read_varint(in, size, &pos, context);
  const uint64_t first_zz = read_varint(in, size, &pos, context);
  if (block_size == 0 || block_size % 128 != 0 || miniblocks == 0 || block_size % miniblocks != 0 ||
      (block_size / miniblocks) % 32 != 0) {
    fail_at(context, fmt::format("DELTA_BINARY_PACKED: invalid block size {} / miniblocks {}", block_size,
                                 miniblocks));
  }
  if (total < n) fail_at(context, fmt::format("DELTA_BINARY_PACKED holds {} values, {} needed", total, n));
  const uint64_t per_miniblock = block_size / miniblocks;
  uint64_t value =
      static_cast<uint64_t>(static_cast<int64_t>(first_zz >> 1) ^ -static_cast<int64_t>(first_zz & 1));
  values->clear();
  values->reserve(n);
  if (n == 0) return pos;
  values->push_back(static_cast<int64_t>(value));
  std::vector<uint8_t> widths(miniblocks);
  while (values->size() < total) {
    const uint64_t min_zz = read_varint(in, size, &pos, context);
    const uint64_t min_delta =
        static_cast<uint64_t>(static_cast<int64_t>(min_zz >> 1) ^ -static_cast<int64_t>(min_zz & 1));
    if (miniblocks > size - pos) fail_at(context, "DELTA_BINARY_PACKED: truncated miniblock widths");
    std::memcpy(widths.data(), in + pos, miniblocks);
    pos += miniblocks;
    for (uint64_t m = 0; m < miniblocks && values->size() < total; ++m) {
      const int w = widths[m];
      if (w > 64) fail_at(context, fmt::format("DELTA_BINARY_PACKED: bit width {} > 64", w));
      const size_t bytes = per_miniblock * w / 8;
      if (bytes > size - pos) fail_at(context, "DELTA_BINARY_PACKED: truncated miniblock");
      for (uint64_t k = 0; k < per_miniblock && values->size() < total; ++k) {
        const uint64_t delta = w == 0 ? 0 : read_bits(in + pos, k * w, w);
        value += min_delta + delta;  // wrapping arithmetic, as the spec requires
        values->push_back(static_cast<int64_t>(value));
      }
      pos += bytes;
    }
  }
  values->resize(n);
  return pos;
}

}  // namespace

size_t decode_delta_binary_packed(const uint8_t* in, size_t size, size_t n, size_t width,
                                  std::vector<uint8_t>* out, const std::string& context) {
  std::vector<int64_t> values;
  const size_t used = decode_delta_values(in, size, n, &values, context);
  const size_t start = out->size();
  out->resize(start + n * width);
  for (size_t i = 0; i < n; ++i) {
    if (width == 4) {
      const int32_t v = static_cast<int32_t>(values[i]);
      std::memcpy(out->data() + start + 4 * i, &v, 4);
    } else {
      std::memcpy(out->data() + start + 8 * i, &values[i], 8);
    }
  }
  return used;
}

size_t decode_delta_length_byte_array(const uint8_t* in, size_t size, size_t n, ByteArrays* out,
                                      const std::string& context) {
  std::vector<int64_t> lengths;
  size_t pos = decode_delta_values(in, size, n, &lengths, context);
  for (size_t i = 0; i < n; ++i) {
    if (lengths[i] < 0 || static_cast<uint64_t>(lengths[i]) > size - pos) {
      fail_at(context,
              fmt::format("DELTA_LENGTH_BYTE_ARRAY: value {} length {} exceeds the data", i, lengths[i]));
    }
    out->append(in + pos, lengths[i]);
    pos += lengths[i];
  }
  return pos;
}

size_t decode_delta_byte_array(const uint8_t* in, size_t size, size_t n, ByteArrays* out,
                               const std::string& context) {
  std::vector<int64_t> prefixes;
  size_t pos = decode_delta_values(in, size, n, &prefixes, context);
  ByteArrays suffixes;
  pos += decode_delta_length_byte_array(in + pos, size - pos, n, &suffixes, context);
  std::string previous;
  for (size_t i = 0; i < n; ++i) {
    if (prefixes[i] < 0 || static_cast<uint64_t>(prefixes[i]) > previous.size()) {
      fail_at(context, fmt::format("DELTA_BYTE_ARRAY: value {} prefix {} longer than the previous value ({})",
                                   i, prefixes[i], previous.size()));
    }
    std::string value = previous.substr(0, prefixes[i]);
    value.append(suffixes.at(i));
    out->append(value.data(), value.size());
    previous = std::move(value);
  }
  return pos;
}

size_t decode_byte_stream_split(const uint8_t* in, size_t size, size_t n, size_t width,
                                std::vector<uint8_t>* out, const std::string& context) {
  if (width == 0 || n > size / width) {
    fail_at(context,
            fmt::format("BYTE_STREAM_SPLIT: {} bytes cannot hold {} values of {} bytes", size, n, width));
  }
  // Streams cover the whole page: stride is the page's value count, which is size / width.
  const size_t stride = size / width;
  const size_t start = out->size();
  out->resize(start + n * width);
  for (size_t i = 0; i < n; ++i) {
    for (size_t b = 0; b < width; ++b) (*out)[start + i * width + b] = in[b * stride + i];
  }
  return n * width;
}

}  // namespace fluxvla::io::parquet

#include "fluxvla/serve/wire_codec.h"

#include <cstring>

#include <fmt/format.h>

#include "fluxvla/core/error.h"
#include "fluxvla/io/jpeg.h"
#include "fluxvla/io/npy.h"

namespace fluxvla::serve {

using json = nlohmann::json;

std::string encode_message(const json& message) {
  const std::vector<uint8_t> bytes = json::to_msgpack(message);
  return std::string(bytes.begin(), bytes.end());
}

namespace {

// msgpack -> json with bulk copies of bin / str payloads (nlohmann's reader appends them one byte
// at a time: ~0.3 ms for two camera frames). Every length is checked against the bytes left
// before anything is allocated, nesting is bounded, and errors name the byte offset.
class MsgpackReader {
 public:
  MsgpackReader(std::string_view bytes, const std::string& where)
      : begin_(reinterpret_cast<const uint8_t*>(bytes.data())),
        p_(begin_),
        end_(begin_ + bytes.size()),
        where_(where) {}

  json read_document() {
    json value = read(0);
    if (p_ != end_) fail(fmt::format("{} trailing bytes after the message", end_ - p_));
    return value;
  }

 private:
  static constexpr int kMaxDepth = 64;

  [[noreturn]] void fail(const std::string& what) const {
    throw FormatError(
        fmt::format("{}: malformed msgpack at byte {} of {}: {}", where_, p_ - begin_, end_ - begin_, what));
  }
  void need(uint64_t n) const {
    if (static_cast<uint64_t>(end_ - p_) < n) fail(fmt::format("needs {} more bytes, {} left", n, end_ - p_));
  }
  uint64_t big_endian(int n) {
    need(static_cast<uint64_t>(n));
    uint64_t v = 0;
    for (int i = 0; i < n; ++i) v = (v << 8) | p_[i];
    p_ += n;
    return v;
  }
  std::string_view take(uint64_t n) {
    need(n);
    std::string_view s(reinterpret_cast<const char*>(p_), static_cast<size_t>(n));
    p_ += n;
    return s;
  }
  json binary(uint64_t n) {
    need(n);
    json b = json::binary(std::vector<std::uint8_t>(p_, p_ + n));
    p_ += n;
    return b;
  }
  json array(uint64_t n, int depth) {
    need(n);  // every element takes at least one byte
    json a = json::array();
    a.get_ref<json::array_t&>().reserve(static_cast<size_t>(n));
    for (uint64_t i = 0; i < n; ++i) a.push_back(read(depth + 1));
    return a;
  }
  json map(uint64_t n, int depth) {
    need(2 * n);
    json m = json::object();
    for (uint64_t i = 0; i < n; ++i) {
      need(1);
      const uint8_t k = *p_;
      uint64_t len;
      if ((k & 0xe0) == 0xa0)
        ++p_, len = k & 0x1f;
      else if (k == 0xd9)
        ++p_, len = big_endian(1);
      else if (k == 0xda)
        ++p_, len = big_endian(2);
      else if (k == 0xdb)
        ++p_, len = big_endian(4);
      else
        fail(fmt::format("map key {} is not a string (type byte 0x{:02x})", i, k));
      const std::string_view key = take(len);
      m[std::string(key)] = read(depth + 1);
    }
    return m;
  }
  template <class T>
  T raw_float() {
    const uint64_t bits = big_endian(sizeof(T));
    T v;
    if constexpr (sizeof(T) == 4) {
      const uint32_t b32 = static_cast<uint32_t>(bits);
      std::memcpy(&v, &b32, 4);
    } else {
      std::memcpy(&v, &bits, 8);
    }
    return v;
  }
  json read(int depth) {
    if (depth > kMaxDepth) fail(fmt::format("nested deeper than {} levels", kMaxDepth));
    need(1);
    const uint8_t t = *p_++;
    if (t <= 0x7f) return static_cast<uint64_t>(t);
    if (t >= 0xe0) return static_cast<int64_t>(static_cast<int8_t>(t));
    if ((t & 0xf0) == 0x80) return map(t & 0x0f, depth);
    if ((t & 0xf0) == 0x90) return array(t & 0x0f, depth);
    if ((t & 0xe0) == 0xa0) return std::string(take(t & 0x1f));
    switch (t) {
      case 0xc0: return nullptr;
      case 0xc2: return false;
      case 0xc3: return true;
      case 0xc4: return binary(big_endian(1));
      case 0xc5: return binary(big_endian(2));
      case 0xc6: return binary(big_endian(4));
      case 0xca: return static_cast<double>(raw_float<float>());
      case 0xcb: return raw_float<double>();
      case 0xcc: return big_endian(1);
      case 0xcd: return big_endian(2);
      case 0xce: return big_endian(4);
      case 0xcf: return big_endian(8);
      case 0xd0: return static_cast<int64_t>(static_cast<int8_t>(big_endian(1)));
      case 0xd1: return static_cast<int64_t>(static_cast<int16_t>(big_endian(2)));
      case 0xd2: return static_cast<int64_t>(static_cast<int32_t>(big_endian(4)));
      case 0xd3: return static_cast<int64_t>(big_endian(8));
      case 0xd9: return std::string(take(big_endian(1)));
      case 0xda: return std::string(take(big_endian(2)));
      case 0xdb: return std::string(take(big_endian(4)));
      case 0xdc: return array(big_endian(2), depth);
      case 0xdd: return array(big_endian(4), depth);
      case 0xde: return map(big_endian(2), depth);
      case 0xdf: return map(big_endian(4), depth);
      default:
        --p_;
        fail(fmt::format("unsupported type byte 0x{:02x} (ext types and 0xc1 are not part of the protocol)",
                         t));
    }
  }

  const uint8_t* begin_;
  const uint8_t* p_;
  const uint8_t* end_;
  const std::string& where_;
};

}  // namespace

json decode_message(std::string_view bytes, const std::string& where) {
  json j = MsgpackReader(bytes, where).read_document();
  if (!j.is_object())
    throw FormatError(fmt::format("{}: expected a msgpack map, got {}", where, j.type_name()));
  return j;
}

namespace {
json binary(const std::string& bytes) {
  return json::binary(std::vector<std::uint8_t>(bytes.begin(), bytes.end()));
}
std::span<const uint8_t> payload(const json& value, const std::string& where) {
  const auto it = value.find("data");
  // msgpack-python before 1.0 (use_bin_type=False) sends bytes as raw str: accepted as bytes.
  if (it != value.end() && it->is_string()) {
    const std::string& s = it->get_ref<const std::string&>();
    return {reinterpret_cast<const uint8_t*>(s.data()), s.size()};
  }
  if (it == value.end() || !it->is_binary())
    throw FormatError(fmt::format("{}: 'data' must be msgpack bin (bytes)", where));
  const auto& b = it->get_binary();
  return {b.data(), b.size()};
}
}  // namespace

json array_to_wire(const Array& array, const WireEncodeOptions& options) {
  if (options.jpeg_images && array.dtype() == DType::kUInt8 && array.ndim() == 3 && array.dim(2) == 3) {
    io::JpegEncodeOptions jo;
    jo.quality = options.jpeg_quality;
    return {{"__jpeg__", true}, {"data", binary(io::encode_jpeg(array, jo))}};
  }
  return {{"__ndarray__", true}, {"data", binary(io::encode_npy(array))}};
}

Array array_from_wire(const json& value, const std::string& where) {
  if (!value.is_object())
    throw FormatError(fmt::format("{}: expected an array map, got {}", where, value.type_name()));
  if (value.value("__ndarray__", false)) return io::decode_npy(payload(value, where), where);
  if (value.value("__jpeg__", false)) return io::decode_jpeg(payload(value, where), {}, where);
  throw FormatError(fmt::format("{}: a map without __ndarray__ or __jpeg__", where));
}

json sample_to_wire(const Sample& sample, const WireEncodeOptions& options) {
  json out = json::object();
  for (const auto& [key, value] : sample) {
    if (const Array* a = std::get_if<Array>(&value)) {
      out[key] = array_to_wire(*a, options);
    } else if (const std::string* s = std::get_if<std::string>(&value)) {
      out[key] = *s;
    } else if (const int64_t* i = std::get_if<int64_t>(&value)) {
      out[key] = *i;
    } else if (const double* d = std::get_if<double>(&value)) {
      out[key] = *d;
    } else if (const bool* b = std::get_if<bool>(&value)) {
      out[key] = *b;
    } else {
      throw InvalidArgument(fmt::format("'{}': a {} value has no wire form", key, sample_value_kind(value)));
    }
  }
  return out;
}

Sample sample_from_wire(const json& map, const std::string& where, ThreadPool* pool) {
  if (!map.is_object()) throw FormatError(fmt::format("{}: expected a map, got {}", where, map.type_name()));
  // Arrays first (the expensive part: JPEG decoding), in parallel when a pool is given.
  std::vector<std::pair<std::string, const json*>> arrays;
  for (const auto& [key, value] : map.items())
    if (value.is_object()) arrays.emplace_back(key, &value);
  std::vector<Array> decoded(arrays.size());
  const auto decode = [&](size_t i) {
    decoded[i] = array_from_wire(*arrays[i].second, fmt::format("{}['{}']", where, arrays[i].first));
  };
  if (pool != nullptr && arrays.size() > 1) {
    pool->parallel_for(arrays.size(), decode);
  } else {
    for (size_t i = 0; i < arrays.size(); ++i) decode(i);
  }
  Sample s;
  size_t next_array = 0;
  for (const auto& [key, value] : map.items()) {
    if (value.is_object()) {
      s.set(key, std::move(decoded[next_array++]));
    } else if (value.is_string()) {
      s.set(key, value.get<std::string>());
    } else if (value.is_boolean()) {
      s.set(key, value.get<bool>());
    } else if (value.is_number_integer()) {
      s.set(key, value.get<int64_t>());
    } else if (value.is_number_float()) {
      s.set(key, value.get<double>());
    } else {
      throw FormatError(fmt::format("{}['{}']: unsupported value of type {}", where, key, value.type_name()));
    }
  }
  return s;
}

}  // namespace fluxvla::serve

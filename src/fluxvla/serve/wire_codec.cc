#include "fluxvla/serve/wire_codec.h"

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

json decode_message(std::string_view bytes, const std::string& where) {
  json j;
  try {
    j = json::from_msgpack(bytes.begin(), bytes.end());
  } catch (const json::exception& e) {
    throw FormatError(fmt::format("{}: not a msgpack message ({} bytes): {}", where, bytes.size(), e.what()));
  }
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

Sample sample_from_wire(const json& map, const std::string& where) {
  if (!map.is_object()) throw FormatError(fmt::format("{}: expected a map, got {}", where, map.type_name()));
  Sample s;
  for (const auto& [key, value] : map.items()) {
    const std::string at = fmt::format("{}['{}']", where, key);
    if (value.is_object()) {
      s.set(key, array_from_wire(value, at));
    } else if (value.is_string()) {
      s.set(key, value.get<std::string>());
    } else if (value.is_boolean()) {
      s.set(key, value.get<bool>());
    } else if (value.is_number_integer()) {
      s.set(key, value.get<int64_t>());
    } else if (value.is_number_float()) {
      s.set(key, value.get<double>());
    } else {
      throw FormatError(fmt::format("{}: unsupported value of type {}", at, value.type_name()));
    }
  }
  return s;
}

}  // namespace fluxvla::serve

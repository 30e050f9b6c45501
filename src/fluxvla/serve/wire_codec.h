// The msgpack wire codec shared by the environment bridge (eval) and, as it lands, policy
// serving (DESIGN.md section 9; facts in shared/formats/original_fluxvla.md). No libtorch.
//
// A message is a msgpack map. Arrays travel as the original FluxVLA encodes them:
//   {"__ndarray__": true, "data": <bin: .npy bytes, no pickle>}
//   {"__jpeg__": true, "data": <bin: JPEG bytes>}           (uint8 [H, W, 3] camera frames)
// strings, numbers, booleans and nested maps / lists as themselves.
// encode_message / decode_message convert between a message and nlohmann::json (which carries
// msgpack bin as json::binary_t). observation_to_wire / sample_from_wire convert a Sample's
// values (Array, string, int, real, bool) to and from such a map.
// Errors: FormatError naming `where` (the endpoint or the key) for malformed msgpack, a
// non-map message, a bad ndarray / jpeg payload or an unsupported value.
// Thread-safety: plain functions.
#pragma once

#include <string>
#include <string_view>

#include <nlohmann/json.hpp>

#include "fluxvla/core/sample.h"
#include "fluxvla/core/thread_pool.h"

namespace fluxvla::serve {

std::string encode_message(const nlohmann::json& message);
// Throws FormatError naming `where` unless `bytes` is one msgpack map.
nlohmann::json decode_message(std::string_view bytes, const std::string& where);

struct WireEncodeOptions {
  bool jpeg_images = false;  // uint8 [H, W, 3] arrays as {__jpeg__}; otherwise everything as npy
  int jpeg_quality = 95;
};

// One value <-> wire (arrays as ndarray / jpeg maps).
nlohmann::json array_to_wire(const Array& array, const WireEncodeOptions& options = {});
Array array_from_wire(const nlohmann::json& value, const std::string& where);

nlohmann::json sample_to_wire(const Sample& sample, const WireEncodeOptions& options = {});
// `pool` (optional): arrays (JPEG / npy payloads) decoded in parallel on it and the caller.
Sample sample_from_wire(const nlohmann::json& map, const std::string& where, ThreadPool* pool = nullptr);

}  // namespace fluxvla::serve

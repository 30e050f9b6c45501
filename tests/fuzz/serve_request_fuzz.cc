// libFuzzer target for the policy server's request decoding (serve/protocol.h): any bytes a peer
// sends must either parse or throw RequestError (which the server answers as a structured error);
// crashes, hangs, leaks, out-of-bounds reads (ASan) and any other exception escaping are bugs.
// Each input runs the whole path of the server's I/O thread: the envelope, predict_action's data
// (the nested v1 obs_data msgpack, npy and JPEG payloads, the v2 RTC context), and the error reply
// for what failed. Built and run by `tests/fuzz/run_fuzz.sh serve_request`; plants in fuzz_plant.h.
#include <cstdint>
#include <string_view>

#include "fluxvla/serve/protocol.h"
#include "fuzz_plant.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const fluxvla::fuzz::Plant plant = fluxvla::fuzz::plant_from_env();
  namespace serve = fluxvla::serve;
  fluxvla::fuzz::plant_leak(plant);
  serve::ReplyHeader header;
  try {
    fluxvla::fuzz::plant_exception(plant);
    const serve::Envelope env =
        serve::parse_envelope(std::string_view(reinterpret_cast<const char*>(data), size), &header);
    if (env.endpoint == serve::Endpoint::kPredictAction) (void)serve::parse_predict(env);
    (void)serve::encode_result(header, {{"status", "ok"}});
  } catch (const serve::RequestError& e) {
    (void)serve::encode_error(header, e.code(), e.what());
  }
  return 0;
}

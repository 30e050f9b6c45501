// The policy-serving protocol (docs/serving.md): request envelopes, predict_action payloads and
// replies, versions 1 (the original FluxVLA client's msgpack schema) and 2 (request ids,
// sessions, deadlines, RTC context, structured errors). Pure functions on bytes and JSON: no
// sockets, no threads, no libtorch. The server (policy_server.h), the client (remote_policy.h)
// and the request fuzzer (tests/fuzz/serve_request_fuzz.cc) all go through these.
//
// Errors: parsing throws RequestError carrying the wire error code and a message naming the
// field (`data.obs_data['observation.state']: ...`). Anything a peer sends maps to a
// RequestError; no other exception escapes parse_envelope / parse_predict.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

#include <nlohmann/json.hpp>

#include "fluxvla/core/error.h"
#include "fluxvla/core/sample.h"
#include "fluxvla/core/thread_pool.h"
#include "fluxvla/runtime/policy.h"

namespace fluxvla::serve {

inline constexpr int kLatestProtocolVersion = 2;

enum class ErrorCode {
  kBadRequest,
  kUnknownEndpoint,
  kMessageTooLarge,
  kOverloaded,
  kDeadlineExceeded,
  kForbidden,
  kPolicyError,
  kUnsupportedVersion,
  kInternal,
};
// "bad_request", "unknown_endpoint", ... (the `code` field on the wire)
const char* to_string(ErrorCode code);
// kInternal for a name it does not know (a newer server's code is still an error).
ErrorCode parse_error_code(std::string_view name);

// A request the server answers with an error instead of running.
class RequestError : public Error {
 public:
  RequestError(ErrorCode code, std::string message) : Error(std::move(message)), code_(code) {}
  ErrorCode code() const { return code_; }

 private:
  ErrorCode code_;
};

// An error reply received by a client: the server's code and message.
class RemoteError : public Error {
 public:
  RemoteError(ErrorCode code, std::string message) : Error(std::move(message)), code_(code) {}
  ErrorCode code() const { return code_; }

 private:
  ErrorCode code_;
};

enum class Endpoint { kPredictAction, kPing, kReset, kGetStatus, kGetMetadata, kKill };
const char* to_string(Endpoint endpoint);

// What a reply must echo; filled as far as a request could be read, so that even a malformed
// v2 request is answered in the v2 shape with its id.
struct ReplyHeader {
  int version = 1;
  std::optional<uint64_t> id;
  std::optional<double> sent_unix_s;
};

struct Envelope {
  ReplyHeader header;
  Endpoint endpoint = Endpoint::kPredictAction;
  std::string session;                // "": the connection
  std::optional<double> deadline_ms;  // unset: the server's default
  nlohmann::json data;                // the endpoint's data map (null when absent)
};

// `header` (optional) receives the version and id as soon as they are read.
// Throws RequestError: kBadRequest (not msgpack, not a map, a wrongly typed field),
// kUnsupportedVersion, kUnknownEndpoint.
Envelope parse_envelope(std::string_view bytes, ReplyHeader* header = nullptr);

struct PredictRequest {
  Sample observation;             // robot units, one time step
  runtime::PolicyRequest policy;  // noise seed and RTC context
  bool has_noise_seed = false;    // false: the server picks (the session's request count)
  std::string unnorm_key;         // v1 only; informational
};
// predict_action's data: v1 {obs_data: bin(msgpack map), unnorm_key}, v2 {observation: map,
// noise_seed, rtc}. Throws RequestError(kBadRequest) naming the field. `pool` (optional): camera
// frames decoded in parallel on it.
PredictRequest parse_predict(const Envelope& envelope, ThreadPool* pool = nullptr);

// Server timing echoed in v2 replies (milliseconds; received_unix_s is the server's clock).
struct ServerTiming {
  double received_unix_s = 0;
  double queue_ms = 0;
  double decode_ms = 0;
  double infer_ms = 0;
  double encode_ms = 0;
};

// {"error": message, "code": code} (+ version, id, status for v2).
std::string encode_error(const ReplyHeader& header, ErrorCode code, std::string_view message);
// v1: `result` as is. v2: `result` + {version, id, status: "ok", sent_unix_s (echoed), server}.
std::string encode_result(const ReplyHeader& header, nlohmann::json result,
                          const ServerTiming* timing = nullptr);
// predict_action's reply: v1 {action_data: npy [1, H, D], infer_time}; v2 {actions [H, D],
// model_actions [H, D_m], infer_time, timing, noise_seed}. `timing->encode_ms` is measured here.
std::string encode_predict_reply(const ReplyHeader& header, const runtime::PolicyOutput& output,
                                 uint64_t noise_seed, ServerTiming timing);

// get_metadata's policy fields (name, action_horizon, action_dim, model_action_dim, fps,
// cameras, rtc) and back (FormatError naming the field).
nlohmann::json policy_info_to_json(const runtime::PolicyInfo& info);
runtime::PolicyInfo policy_info_from_json(const nlohmann::json& metadata, const std::string& where);

// Client side. Builds a v2 request.
std::string encode_request(Endpoint endpoint, uint64_t id, const std::string& session,
                           nlohmann::json data = nullptr, std::optional<double> deadline_ms = std::nullopt);
// v2 predict_action data for `observation` and `request`.
nlohmann::json predict_data(const Sample& observation, const runtime::PolicyRequest& request,
                            bool jpeg_images);
// Decodes a reply; throws RemoteError for an error reply, FormatError (naming `where`) for a
// malformed one or one whose id is not `expected_id` (when given).
nlohmann::json decode_reply(std::string_view bytes, const std::string& where,
                            std::optional<uint64_t> expected_id = std::nullopt);

}  // namespace fluxvla::serve

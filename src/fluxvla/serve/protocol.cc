#include "fluxvla/serve/protocol.h"

#include <array>
#include <chrono>
#include <utility>

#include <fmt/format.h>

#include "fluxvla/core/timing.h"
#include "fluxvla/io/npy.h"
#include "fluxvla/serve/wire_codec.h"

namespace fluxvla::serve {

using json = nlohmann::json;

namespace {

constexpr std::array<std::pair<ErrorCode, const char*>, 9> kErrorNames = {{
    {ErrorCode::kBadRequest, "bad_request"},
    {ErrorCode::kUnknownEndpoint, "unknown_endpoint"},
    {ErrorCode::kMessageTooLarge, "message_too_large"},
    {ErrorCode::kOverloaded, "overloaded"},
    {ErrorCode::kDeadlineExceeded, "deadline_exceeded"},
    {ErrorCode::kForbidden, "forbidden"},
    {ErrorCode::kPolicyError, "policy_error"},
    {ErrorCode::kUnsupportedVersion, "unsupported_version"},
    {ErrorCode::kInternal, "internal"},
}};

constexpr std::array<std::pair<Endpoint, const char*>, 6> kEndpointNames = {{
    {Endpoint::kPredictAction, "predict_action"},
    {Endpoint::kPing, "ping"},
    {Endpoint::kReset, "reset"},
    {Endpoint::kGetStatus, "get_status"},
    {Endpoint::kGetMetadata, "get_metadata"},
    {Endpoint::kKill, "kill"},
}};

[[noreturn]] void bad_request(std::string message) {
  throw RequestError(ErrorCode::kBadRequest, std::move(message));
}

// Runs `fn`, turning anything it throws into a RequestError(kBadRequest) (the peer's fault).
template <class Fn>
auto peer_input(Fn&& fn) {
  try {
    return fn();
  } catch (const RequestError&) {
    throw;
  } catch (const std::exception& e) {
    bad_request(e.what());
  }
}

const json* field(const json& map, const char* key) {
  const auto it = map.find(key);
  return it == map.end() ? nullptr : &*it;
}

double number(const json& value, const std::string& where) {
  if (!value.is_number()) bad_request(fmt::format("{}: expected a number, got {}", where, value.type_name()));
  return value.get<double>();
}

uint64_t unsigned_integer(const json& value, const std::string& where) {
  if (value.is_number_unsigned()) return value.get<uint64_t>();
  if (value.is_number_integer() && value.get<int64_t>() >= 0)
    return static_cast<uint64_t>(value.get<int64_t>());
  bad_request(fmt::format("{}: expected an unsigned integer, got {}", where, value.dump()));
}

const std::string& string_field(const json& value, const std::string& where) {
  if (!value.is_string()) bad_request(fmt::format("{}: expected a string, got {}", where, value.type_name()));
  return value.get_ref<const std::string&>();
}

json binary_of(const std::string& bytes) {
  return json::binary(std::vector<std::uint8_t>(bytes.begin(), bytes.end()));
}

runtime::RtcInputs parse_rtc(const json& rtc) {
  if (!rtc.is_object()) bad_request(fmt::format("data.rtc: expected a map, got {}", rtc.type_name()));
  runtime::RtcInputs in;
  if (const json* r = field(rtc, "route"))
    in.route = runtime::parse_rtc_route(string_field(*r, "data.rtc.route"));
  if (in.route == runtime::RtcRoute::kNone) return in;
  const json* prefix = field(rtc, "prefix");
  if (prefix == nullptr) bad_request("data.rtc.prefix: required when data.rtc.route is not none");
  in.prefix = array_from_wire(*prefix, "data.rtc.prefix");
  if (in.prefix.dtype() != DType::kFloat32 || in.prefix.ndim() != 2)
    bad_request(fmt::format("data.rtc.prefix: expected float32 [H, D_m], got {}", in.prefix.describe()));
  if (const json* p = field(rtc, "prefix_length")) {
    if (!p->is_number_integer()) bad_request("data.rtc.prefix_length: expected an integer");
    in.prefix_length = p->get<int64_t>();
    if (in.prefix_length < 0 || in.prefix_length > in.prefix.dim(0))
      bad_request(
          fmt::format("data.rtc.prefix_length: {} is outside [0, {}]", in.prefix_length, in.prefix.dim(0)));
  }
  if (const json* s = field(rtc, "schedule"))
    in.schedule = runtime::parse_rtc_schedule(string_field(*s, "data.rtc.schedule"));
  if (const json* w = field(rtc, "max_guidance_weight"))
    in.max_guidance_weight = number(*w, "data.rtc.max_guidance_weight");
  return in;
}

json rtc_to_wire(const runtime::RtcInputs& rtc) {
  json out = {{"route", runtime::to_string(rtc.route)}};
  if (rtc.route == runtime::RtcRoute::kNone) return out;
  out["prefix"] = array_to_wire(rtc.prefix);
  out["prefix_length"] = rtc.prefix_length;
  out["schedule"] = runtime::to_string(rtc.schedule);
  out["max_guidance_weight"] = rtc.max_guidance_weight;
  return out;
}

json timing_to_json(const ServerTiming& t) {
  return {{"received_unix_s", t.received_unix_s},
          {"queue_ms", t.queue_ms},
          {"decode_ms", t.decode_ms},
          {"infer_ms", t.infer_ms},
          {"encode_ms", t.encode_ms}};
}

}  // namespace

const char* to_string(ErrorCode code) {
  for (const auto& [c, name] : kErrorNames)
    if (c == code) return name;
  return "internal";
}

ErrorCode parse_error_code(std::string_view name) {
  for (const auto& [c, n] : kErrorNames)
    if (name == n) return c;
  return ErrorCode::kInternal;
}

const char* to_string(Endpoint endpoint) {
  for (const auto& [e, name] : kEndpointNames)
    if (e == endpoint) return name;
  return "?";
}

Envelope parse_envelope(std::string_view bytes, ReplyHeader* header) {
  ReplyHeader scratch;
  ReplyHeader& h = header != nullptr ? *header : scratch;
  json message = peer_input([&] { return decode_message(bytes, "request"); });
  Envelope env;
  if (const json* v = field(message, "version")) {
    if (!v->is_number_integer())
      bad_request(fmt::format("version: expected an integer, got {}", v->type_name()));
    const int64_t version = v->get<int64_t>();
    if (version != 1 && version != 2)
      throw RequestError(ErrorCode::kUnsupportedVersion,
                         fmt::format("version {} is not served (this server speaks 1 and 2)", version));
    h.version = static_cast<int>(version);
  }
  if (h.version >= 2) {
    if (const json* id = field(message, "id")) h.id = unsigned_integer(*id, "id");
    if (const json* t = field(message, "sent_unix_s")) h.sent_unix_s = number(*t, "sent_unix_s");
    if (const json* s = field(message, "session")) env.session = string_field(*s, "session");
    if (const json* d = field(message, "deadline_ms"); d != nullptr && !d->is_null()) {
      env.deadline_ms = number(*d, "deadline_ms");
      if (*env.deadline_ms < 0) bad_request(fmt::format("deadline_ms: {} is negative", *env.deadline_ms));
    }
  }
  if (const json* e = field(message, "endpoint")) {
    const std::string& name = string_field(*e, "endpoint");
    bool known = false;
    for (const auto& [endpoint, n] : kEndpointNames)
      if (name == n) env.endpoint = endpoint, known = true;
    if (!known) {
      std::string names;
      for (const auto& [endpoint, n] : kEndpointNames) names += (names.empty() ? "" : ", ") + std::string(n);
      throw RequestError(ErrorCode::kUnknownEndpoint,
                         fmt::format("endpoint '{}' is not served ({})", name, names));
    }
  }
  if (const json* d = field(message, "data"); d != nullptr && !d->is_null()) {
    if (!d->is_object()) bad_request(fmt::format("data: expected a map, got {}", d->type_name()));
    env.data = std::move(message["data"]);
  }
  env.header = h;
  return env;
}

PredictRequest parse_predict(const Envelope& env, ThreadPool* pool) {
  return peer_input([&] {
    PredictRequest req;
    if (!env.data.is_object()) bad_request("data: predict_action needs a data map");
    if (env.header.version == 1) {
      const json* obs = field(env.data, "obs_data");
      if (obs == nullptr) bad_request("data.obs_data: required (msgpack bytes of the observation map)");
      std::string_view bytes;  // bin, or raw str from msgpack-python < 1.0 (use_bin_type=False)
      if (obs->is_binary()) {
        const auto& b = obs->get_binary();
        bytes = std::string_view(reinterpret_cast<const char*>(b.data()), b.size());
      } else if (obs->is_string()) {
        bytes = obs->get_ref<const std::string&>();
      } else {
        bad_request(fmt::format("data.obs_data: expected msgpack bytes, got {}", obs->type_name()));
      }
      const json map = decode_message(bytes, "data.obs_data");
      req.observation = sample_from_wire(map, "data.obs_data", pool);
      if (const json* k = field(env.data, "unnorm_key"); k != nullptr && !k->is_null())
        req.unnorm_key = string_field(*k, "data.unnorm_key");
      return req;
    }
    const json* obs = field(env.data, "observation");
    if (obs == nullptr) bad_request("data.observation: required (a map of observation values)");
    req.observation = sample_from_wire(*obs, "data.observation", pool);
    if (const json* s = field(env.data, "noise_seed"); s != nullptr && !s->is_null()) {
      req.policy.noise_seed = unsigned_integer(*s, "data.noise_seed");
      req.has_noise_seed = true;
    }
    if (const json* r = field(env.data, "rtc"); r != nullptr && !r->is_null()) req.policy.rtc = parse_rtc(*r);
    return req;
  });
}

std::string encode_error(const ReplyHeader& header, ErrorCode code, std::string_view message) {
  json reply = {{"error", std::string(message)}, {"code", to_string(code)}};
  if (header.version >= 2) {
    reply["version"] = header.version;
    reply["status"] = "error";
    reply["id"] = header.id ? json(*header.id) : json(nullptr);
  }
  return encode_message(reply);
}

std::string encode_result(const ReplyHeader& header, json result, const ServerTiming* timing) {
  if (result.is_null()) result = json::object();
  if (header.version >= 2) {
    result["version"] = header.version;
    result["status"] = "ok";
    result["id"] = header.id ? json(*header.id) : json(nullptr);
    if (header.sent_unix_s) result["sent_unix_s"] = *header.sent_unix_s;
    if (timing != nullptr) result["server"] = timing_to_json(*timing);
  }
  return encode_message(result);
}

std::string encode_predict_reply(const ReplyHeader& header, const runtime::PolicyOutput& output,
                                 uint64_t noise_seed, ServerTiming timing) {
  const auto t0 = std::chrono::steady_clock::now();
  const double infer_time = timing.infer_ms / 1e3;
  json result;
  if (header.version == 1) {
    Array chunk = output.actions;
    chunk = chunk.reshape({1, chunk.dim(0), chunk.dim(1)});
    result = {{"action_data", binary_of(io::encode_npy(chunk))}, {"infer_time", infer_time}};
    return encode_message(result);
  }
  result = {{"actions", array_to_wire(output.actions)},
            {"infer_time", infer_time},
            {"noise_seed", noise_seed},
            {"timing",
             {{"preprocess_s", output.timing.preprocess_s},
              {"model_s", output.timing.model_s},
              {"denormalize_s", output.timing.denormalize_s}}}};
  if (output.model_actions.numel() > 0) result["model_actions"] = array_to_wire(output.model_actions);
  timing.encode_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  return encode_result(header, std::move(result), &timing);
}

json policy_info_to_json(const runtime::PolicyInfo& info) {
  return {{"name", info.name},
          {"action_horizon", info.action_horizon},
          {"action_dim", info.action_dim},
          {"model_action_dim", info.model_action_dim},
          {"fps", info.fps},
          {"cameras", info.cameras},
          {"rtc",
           {{"prefix", info.rtc.prefix},
            {"guidance", info.rtc.guidance},
            {"trained_max_delay", info.rtc.trained_max_delay}}}};
}

runtime::PolicyInfo policy_info_from_json(const json& m, const std::string& where) {
  try {
    runtime::PolicyInfo info;
    info.name = m.at("name").get<std::string>();
    info.action_horizon = m.at("action_horizon").get<int64_t>();
    info.action_dim = m.at("action_dim").get<int64_t>();
    info.model_action_dim = m.at("model_action_dim").get<int64_t>();
    info.fps = m.at("fps").get<double>();
    info.cameras = m.at("cameras").get<std::vector<std::string>>();
    const json& rtc = m.at("rtc");
    info.rtc.prefix = rtc.at("prefix").get<bool>();
    info.rtc.guidance = rtc.at("guidance").get<bool>();
    info.rtc.trained_max_delay = rtc.at("trained_max_delay").get<int64_t>();
    if (info.action_horizon < 1 || info.action_dim < 1)
      throw FormatError(fmt::format("{}: action_horizon {} / action_dim {} must be >= 1", where,
                                    info.action_horizon, info.action_dim));
    return info;
  } catch (const json::exception& e) {
    throw FormatError(fmt::format("{}: malformed metadata: {}", where, e.what()));
  }
}

std::string encode_request(Endpoint endpoint, uint64_t id, const std::string& session, json data,
                           std::optional<double> deadline_ms) {
  json request = {{"version", kLatestProtocolVersion},
                  {"id", id},
                  {"endpoint", to_string(endpoint)},
                  {"sent_unix_s", unix_seconds()}};
  if (!session.empty()) request["session"] = session;
  if (deadline_ms) request["deadline_ms"] = *deadline_ms;
  if (!data.is_null()) request["data"] = std::move(data);
  return encode_message(request);
}

json predict_data(const Sample& observation, const runtime::PolicyRequest& request, bool jpeg_images) {
  WireEncodeOptions o;
  o.jpeg_images = jpeg_images;
  json data = {{"observation", sample_to_wire(observation, o)}, {"noise_seed", request.noise_seed}};
  if (request.rtc.route != runtime::RtcRoute::kNone) data["rtc"] = rtc_to_wire(request.rtc);
  return data;
}

json decode_reply(std::string_view bytes, const std::string& where, std::optional<uint64_t> expected_id) {
  json reply = decode_message(bytes, where);
  if (const json* e = field(reply, "error")) {
    const json* code = field(reply, "code");
    throw RemoteError(
        code && code->is_string() ? parse_error_code(code->get<std::string>()) : ErrorCode::kInternal,
        fmt::format("{}: {}", where, e->is_string() ? e->get<std::string>() : e->dump()));
  }
  if (expected_id) {
    const json* id = field(reply, "id");
    if (id == nullptr || !id->is_number_unsigned() || id->get<uint64_t>() != *expected_id)
      throw FormatError(fmt::format("{}: reply id {} does not answer request {}", where,
                                    id ? id->dump() : "(none)", *expected_id));
  }
  return reply;
}

}  // namespace fluxvla::serve

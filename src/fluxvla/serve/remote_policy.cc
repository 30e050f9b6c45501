#include "fluxvla/serve/remote_policy.h"

#include <algorithm>
#include <chrono>
#include <random>

#include <fmt/format.h>

#include "fluxvla/core/error.h"
#include "fluxvla/core/timing.h"
#include "fluxvla/serve/protocol.h"
#include "fluxvla/serve/wire_codec.h"

namespace fluxvla::serve {

using json = nlohmann::json;
using Clock = std::chrono::steady_clock;

namespace {
double ms_between(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}
std::string random_session() {
  std::random_device rd;
  return fmt::format("{:08x}{:08x}", rd(), rd());
}
double number_or(const json& map, const char* key, double fallback) {
  const auto it = map.find(key);
  return it != map.end() && it->is_number() ? it->get<double>() : fallback;
}
}  // namespace

RemotePolicy::RemotePolicy(RemotePolicyOptions options) : options_(std::move(options)) {
  if (options_.session.empty()) options_.session = random_session();
  client_ = std::make_unique<RequestClient>(options_.endpoint, options_.client);
  metadata_ = call(Endpoint::kGetMetadata, nullptr);
  info_ = policy_info_from_json(metadata_, options_.endpoint + " get_metadata");
  info_.name = fmt::format("{} ({})", options_.endpoint, info_.name);
}

RemotePolicy::~RemotePolicy() = default;

json RemotePolicy::call(Endpoint endpoint, json data) {
  const uint64_t id = next_id_++;
  const std::string where = fmt::format("{} {}", options_.endpoint, to_string(endpoint));
  const std::string reply = client_->request(encode_request(endpoint, id, options_.session, std::move(data)));
  return decode_reply(reply, where, id);
}

void RemotePolicy::reset() { call(Endpoint::kReset, nullptr); }

std::pair<int, int> RemotePolicy::camera_size(const std::string& camera) const {
  const auto sizes = metadata_.find("image_sizes");
  if (sizes != metadata_.end() && sizes->contains(camera)) {
    const json& s = (*sizes)[camera];
    if (s.is_array() && s.size() == 2) return {s[0].get<int>(), s[1].get<int>()};
  }
  return {224, 224};
}

runtime::PolicyOutput RemotePolicy::predict(const Sample& observation,
                                            const runtime::PolicyRequest& request) {
  const Clock::time_point t0 = Clock::now();
  const uint64_t id = next_id_++;
  const std::string payload =
      encode_request(Endpoint::kPredictAction, id, options_.session,
                     predict_data(observation, request, options_.jpeg_images),
                     options_.deadline_ms > 0 ? std::optional<double>(options_.deadline_ms) : std::nullopt);
  const Clock::time_point t1 = Clock::now();
  const std::string reply = client_->request(payload);
  const Clock::time_point t2 = Clock::now();
  const std::string where = options_.endpoint + " predict_action";
  const json r = decode_reply(reply, where, id);
  runtime::PolicyOutput out;
  try {
    out.actions = array_from_wire(r.at("actions"), where + " actions");
    if (r.contains("model_actions"))
      out.model_actions = array_from_wire(r.at("model_actions"), where + " model_actions");
  } catch (const json::exception& e) {
    throw FormatError(fmt::format("{}: malformed reply: {}", where, e.what()));
  }
  if (out.actions.dtype() != DType::kFloat32 || out.actions.ndim() != 2 ||
      out.actions.dim(0) != info_.action_horizon || out.actions.dim(1) != info_.action_dim)
    throw FormatError(fmt::format("{}: actions {} do not have the metadata's [{}, {}] float32 layout", where,
                                  out.actions.describe(), info_.action_horizon, info_.action_dim));
  const Clock::time_point t3 = Clock::now();
  const json timing = r.value("timing", json::object());
  out.timing.preprocess_s = number_or(timing, "preprocess_s", 0);
  out.timing.model_s = number_or(timing, "model_s", number_or(r, "infer_time", 0));
  out.timing.denormalize_s = number_or(timing, "denormalize_s", 0);
  const double total_s = ms_between(t0, t3) / 1e3;
  out.timing.transport_s =
      std::max(0.0, total_s - out.timing.preprocess_s - out.timing.model_s - out.timing.denormalize_s);

  RemoteRequestProfile p;
  p.serialize_ms = ms_between(t0, t1);
  p.roundtrip_ms = ms_between(t1, t2);
  p.server_infer_ms = number_or(r, "infer_time", 0) * 1e3;
  p.network_ms = p.roundtrip_ms - p.server_infer_ms;
  p.deserialize_ms = ms_between(t2, t3);
  p.total_ms = ms_between(t0, t3);
  p.payload_kb = static_cast<double>(payload.size()) / 1024.0;
  p.response_kb = static_cast<double>(reply.size()) / 1024.0;
  profile_.push_back(p);
  return out;
}

json RemotePolicy::profile_summary() const {
  json out = {
      {"requests", profile_.size()}, {"reconnects", client_->reconnects()}, {"endpoint", options_.endpoint}};
  const auto field = [&](const char* name, double RemoteRequestProfile::*member) {
    std::vector<double> v;
    v.reserve(profile_.size());
    for (const RemoteRequestProfile& p : profile_) v.push_back(p.*member);
    if (v.empty()) return;
    std::sort(v.begin(), v.end());
    double sum = 0;
    for (double x : v) sum += x;
    out[name] = {{"p50", percentile_sorted(v, 0.5)},
                 {"p99", percentile_sorted(v, 0.99)},
                 {"mean", sum / static_cast<double>(v.size())}};
  };
  field("serialize_ms", &RemoteRequestProfile::serialize_ms);
  field("roundtrip_ms", &RemoteRequestProfile::roundtrip_ms);
  field("server_infer_ms", &RemoteRequestProfile::server_infer_ms);
  field("network_ms", &RemoteRequestProfile::network_ms);
  field("deserialize_ms", &RemoteRequestProfile::deserialize_ms);
  field("total_ms", &RemoteRequestProfile::total_ms);
  field("payload_kb", &RemoteRequestProfile::payload_kb);
  field("response_kb", &RemoteRequestProfile::response_kb);
  return out;
}

}  // namespace fluxvla::serve

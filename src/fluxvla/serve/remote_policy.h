// RemotePolicy: the runtime's Policy (runtime/policy.h) answered by a PolicyServer over ZeroMQ
// (docs/serving.md), so `fluxvla infer --remote` runs the same deployment as a local artifact.
//
// Construction asks get_metadata (IoError naming the endpoint when no server answers within
// the timeout and retries; FormatError for a malformed answer) and keeps it as info().
// predict() sends a v2 predict_action with the request's noise seed and RTC context and returns
// the server's chunks; reset() clears this client's session on the server. Every call goes
// through RequestClient (timeouts, lazy-pirate reconnect), so a restarted server is picked up
// by the next retry. Each predict is profiled (RemoteRequestProfile); PolicyOutput::timing
// carries the server's preprocess / model / denormalize time and the rest as transport.
// An error reply is a RemoteError with the server's code. Not thread-safe: one thread.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "fluxvla/runtime/policy.h"
#include "fluxvla/serve/protocol.h"
#include "fluxvla/serve/request_client.h"

namespace fluxvla::serve {

struct RemotePolicyOptions {
  std::string endpoint = "tcp://127.0.0.1:5555";
  RequestClientOptions client{.timeout_ms = 5000, .retries = 3};
  std::string session;      // "": a random one (kept across reconnects)
  bool jpeg_images = true;  // uint8 [H, W, 3] cameras as JPEG (quality 95), else lossless npy
  double deadline_ms = 0;   // the server drops a request that waited longer (0: the server's)
};

// One predict_action, milliseconds and kilobytes (the original client's fields).
struct RemoteRequestProfile {
  double serialize_ms = 0;
  double roundtrip_ms = 0;
  double server_infer_ms = 0;
  double network_ms = 0;  // roundtrip - server_infer
  double deserialize_ms = 0;
  double total_ms = 0;
  double payload_kb = 0;
  double response_kb = 0;
};

class RemotePolicy final : public runtime::Policy {
 public:
  explicit RemotePolicy(RemotePolicyOptions options);
  ~RemotePolicy() override;

  const runtime::PolicyInfo& info() const override { return info_; }
  void reset() override;
  runtime::PolicyOutput predict(const Sample& observation, const runtime::PolicyRequest& request) override;

  const nlohmann::json& metadata() const { return metadata_; }
  // [width, height] of `camera` from the metadata's image_sizes (224 x 224 when absent).
  std::pair<int, int> camera_size(const std::string& camera) const;
  const std::vector<RemoteRequestProfile>& profile() const { return profile_; }
  // {field: {p50, p99, mean}} over every predict so far, plus `requests` and `reconnects`.
  nlohmann::json profile_summary() const;

 private:
  nlohmann::json call(Endpoint endpoint, nlohmann::json data);
  RemotePolicyOptions options_;
  std::unique_ptr<RequestClient> client_;
  nlohmann::json metadata_;
  runtime::PolicyInfo info_;
  uint64_t next_id_ = 1;
  std::vector<RemoteRequestProfile> profile_;
};

}  // namespace fluxvla::serve

// The environment bridge (issue 15): external benchmark environments (Python gymnasium envs such
// as gym-aloha, LIBERO) driven from C++ without Python in the engine. A small server process
// (tools/envbridge/envbridge_server.py) wraps the env and answers msgpack requests over ZeroMQ
// REQ/REP (serve/wire_codec.h: arrays as {__ndarray__, npy} or {__jpeg__}):
//
//   {"endpoint": "spec"}                       -> {"tasks": [..], "action_dim", "control_hz",
//                                                  "horizon", "observation": {key: {shape, dtype}},
//                                                  "protocol": 1}
//   {"endpoint": "reset", "data": {task, seed}} -> {"observation": {...}, "instruction": str}
//   {"endpoint": "step", "data": {action}}      -> {"observation": {...}, "reward", "success", "done"}
//   {"endpoint": "close"}                       -> {"ok": true}, and the server exits
//   errors                                      -> {"error": {"code": str, "message": str}}
//
// BridgeEvalEnv is the EvalEnv of one task on one server; observation keys are renamed by
// `observation_keys` (env key -> policy key) before the policy sees them. A step is never
// retried (it is not idempotent): a timeout is an error naming the endpoint.
// EnvBridgeEvaluator ("EnvBridgeEvaluator") is the ClosedLoopEvaluator over it: each worker
// launches its own server (`server` argv, "{endpoint}" replaced by a per-worker ipc:// socket)
// or uses the running `endpoint` (one worker then).
#pragma once

#include <map>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "fluxvla/core/registry.h"
#include "fluxvla/eval/eval_env.h"
#include "fluxvla/serve/request_client.h"

namespace fluxvla::eval {

// One request on the bridge: sends {"endpoint", "data"}, returns the reply map; a reply with
// "error" becomes Error("<endpoint> <what>: <code>: <message>").
nlohmann::json bridge_call(serve::RequestClient& client, const std::string& what, const nlohmann::json& data);

class BridgeEvalEnv final : public EvalEnv {
 public:
  // `client` is shared by the tasks of one server; `spec` is its "spec" reply.
  BridgeEvalEnv(std::shared_ptr<serve::RequestClient> client, const nlohmann::json& spec, std::string task,
                std::map<std::string, std::string> observation_keys);
  const EvalEnvInfo& info() const override { return info_; }
  void reset(uint64_t seed) override;
  void observe(Sample* out) override;
  EvalStep step(std::span<const double> action) override;
  void frame(const std::string& camera, Array* rgb) override;
  std::string instruction() const override { return instruction_; }
  std::string state_digest() const override;

 private:
  void take_observation(const nlohmann::json& reply, const std::string& where);
  std::shared_ptr<serve::RequestClient> client_;
  std::string task_;
  std::map<std::string, std::string> keys_;
  EvalEnvInfo info_;
  Sample observation_;
  std::string instruction_;
  bool started_ = false;
};

void register_env_bridge_evaluator(Registry& registry);

}  // namespace fluxvla::eval

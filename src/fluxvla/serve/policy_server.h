// PolicyServer: one policy for many clients on one ZeroMQ ROUTER socket (docs/serving.md).
//
// Threads: run()'s caller is the I/O thread: it receives, checks sizes, parses and decodes each
// request (JPEG and npy decoding happen here, overlapping the model), answers ping /
// get_status / get_metadata / kill itself, and queues predict_action and reset for the worker.
// The worker thread owns the sessions (one runtime::Policy each, made by the factory, so a
// session's observation history is its own) and runs them one request at a time, in arrival
// order; an expired request is answered deadline_exceeded without running. With CURVE, a ZAP
// thread authorizes client keys against the allow-list.
// Bounded everywhere: `queue_capacity` queued requests (more: `overloaded`), `max_sessions`
// sessions (least recently used evicted), `max_message_bytes` per message (more:
// `message_too_large`; above twice that, ZeroMQ drops the message and the connection).
// Every malformed request gets an error reply and the server keeps serving.
//
// Construction binds (IoError naming the endpoint when it cannot) and refuses a non-loopback
// bind without CURVE unless allow_insecure_bind (ConfigError saying so). stop() may be called
// from any thread or a signal handler (one atomic store); run() returns within ~0.1 s.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "fluxvla/runtime/policy.h"

namespace fluxvla::serve {

struct PolicyServerOptions {
  std::string bind = "tcp://127.0.0.1:5555";
  int64_t queue_capacity = 16;                   // queued predict_action / reset requests
  int64_t max_message_bytes = 16 << 20;          // larger requests get message_too_large
  double default_deadline_ms = 0;                // a request's deadline when it names none (0: none)
  int64_t max_sessions = 64;                     // observation histories kept (LRU)
  bool allow_kill = false;                       // kill works only with this and an allowed CURVE client
  bool allow_insecure_bind = false;              // a non-loopback bind without CURVE
  std::string secret_key;                        // Z85; non-empty: CURVE server
  std::vector<std::string> allowed_client_keys;  // Z85; empty with a secret key: any client key
  nlohmann::json metadata = nlohmann::json::object();  // extra get_metadata fields
};

// Makes one session's policy; called on the worker thread (and once at construction).
using PolicySessionFactory = std::function<std::unique_ptr<runtime::Policy>()>;

class PolicyServer {
 public:
  PolicyServer(PolicySessionFactory factory, PolicyServerOptions options);
  ~PolicyServer();
  PolicyServer(const PolicyServer&) = delete;
  PolicyServer& operator=(const PolicyServer&) = delete;

  // Serves until stop() or an authorized kill.
  void run();
  void stop();
  // The bound endpoint (a wildcard port resolved: tcp://127.0.0.1:41234).
  const std::string& endpoint() const;
  const nlohmann::json& metadata() const;
  nlohmann::json status() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace fluxvla::serve

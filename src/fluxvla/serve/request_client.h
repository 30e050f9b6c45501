// RequestClient: a ZeroMQ REQ client with a timeout and lazy-pirate retries (a lost reply does
// not wedge the socket: after a timeout the socket is closed and a fresh one reconnects before
// the next try). Used by the environment bridge (eval) and, as it lands, the remote policy.
// request() sends one message and returns the reply bytes; after `retries` timeouts it throws
// IoError naming the endpoint, the timeout and the tries. Not thread-safe: one client per thread.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <string_view>

namespace fluxvla::serve {

struct RequestClientOptions {
  int timeout_ms = 30000;  // per try, send and receive
  int retries = 3;         // tries in all (>= 1)
  // CURVE (Z85 keys, curve.h): all three or none.
  std::string server_public_key;
  std::string client_public_key;
  std::string client_secret_key;
};

// `base` with CURVE keys read from files (curve.h): the server's public key file and this client's
// secret key file, both or neither (ConfigError naming --server-key / --client-key otherwise).
RequestClientOptions with_curve_key_files(RequestClientOptions base, const std::string& server_public_file,
                                          const std::string& client_secret_file);

class RequestClient {
 public:
  RequestClient(std::string endpoint, RequestClientOptions options = {});
  ~RequestClient();
  RequestClient(const RequestClient&) = delete;
  RequestClient& operator=(const RequestClient&) = delete;

  std::string request(std::string_view payload);
  const std::string& endpoint() const { return endpoint_; }
  int64_t reconnects() const { return reconnects_; }
  const RequestClientOptions& options() const { return options_; }

 private:
  void connect();
  struct Impl;
  std::unique_ptr<Impl> impl_;
  std::string endpoint_;
  RequestClientOptions options_;
  int64_t reconnects_ = 0;
};

}  // namespace fluxvla::serve

#include "fluxvla/serve/request_client.h"

#include <fmt/format.h>

#include <zmq.hpp>

#include "fluxvla/core/error.h"
#include "fluxvla/serve/curve.h"

namespace fluxvla::serve {

struct RequestClient::Impl {
  zmq::context_t context{1};
  std::unique_ptr<zmq::socket_t> socket;
};

RequestClientOptions with_curve_key_files(RequestClientOptions o, const std::string& server_public_file,
                                          const std::string& client_secret_file) {
  if (server_public_file.empty() != client_secret_file.empty())
    throw ConfigError(
        "--server-key and --client-key go together (the server's public key and this client's secret key)");
  if (server_public_file.empty()) return o;
  o.server_public_key = read_curve_key(server_public_file);
  o.client_secret_key = read_curve_key(client_secret_file);
  o.client_public_key = curve_public_key(o.client_secret_key);
  return o;
}

RequestClient::RequestClient(std::string endpoint, RequestClientOptions options)
    : impl_(std::make_unique<Impl>()), endpoint_(std::move(endpoint)), options_(options) {
  if (options_.timeout_ms < 1) throw InvalidArgument("RequestClient: timeout_ms must be >= 1");
  if (options_.retries < 1) throw InvalidArgument("RequestClient: retries must be >= 1");
  const int keys = !options_.server_public_key.empty() + !options_.client_public_key.empty() +
                   !options_.client_secret_key.empty();
  if (keys != 0 && keys != 3)
    throw InvalidArgument("RequestClient: CURVE needs the server's public key and the client's key pair");
  connect();
}

RequestClient::~RequestClient() = default;

void RequestClient::connect() {
  impl_->socket = std::make_unique<zmq::socket_t>(impl_->context, zmq::socket_type::req);
  impl_->socket->set(zmq::sockopt::linger, 0);
  impl_->socket->set(zmq::sockopt::rcvtimeo, options_.timeout_ms);
  impl_->socket->set(zmq::sockopt::sndtimeo, options_.timeout_ms);
  if (!options_.server_public_key.empty())
    apply_curve_client(impl_->socket->handle(), options_.server_public_key, options_.client_public_key,
                       options_.client_secret_key);
  try {
    impl_->socket->connect(endpoint_);
  } catch (const zmq::error_t& e) {
    throw InvalidArgument(fmt::format("cannot connect to '{}': {}", endpoint_, e.what()));
  }
}

std::string RequestClient::request(std::string_view payload) {
  for (int attempt = 1; attempt <= options_.retries; ++attempt) {
    const auto sent = impl_->socket->send(zmq::buffer(payload.data(), payload.size()), zmq::send_flags::none);
    zmq::message_t reply;
    const auto got = sent ? impl_->socket->recv(reply, zmq::recv_flags::none) : std::nullopt;
    if (got) return std::string(static_cast<const char*>(reply.data()), reply.size());
    // Lazy pirate: a REQ socket that missed its reply can never send again; start over.
    ++reconnects_;
    connect();
  }
  throw IoError(fmt::format("{}: no reply within {} ms ({} tries); is the server running?", endpoint_,
                            options_.timeout_ms, options_.retries));
}

}  // namespace fluxvla::serve

#include "fluxvla/serve/request_client.h"

#include <fmt/format.h>

#include <zmq.hpp>

#include "fluxvla/core/error.h"

namespace fluxvla::serve {

struct RequestClient::Impl {
  zmq::context_t context{1};
  std::unique_ptr<zmq::socket_t> socket;
};

RequestClient::RequestClient(std::string endpoint, RequestClientOptions options)
    : impl_(std::make_unique<Impl>()), endpoint_(std::move(endpoint)), options_(options) {
  if (options_.timeout_ms < 1) throw InvalidArgument("RequestClient: timeout_ms must be >= 1");
  if (options_.retries < 1) throw InvalidArgument("RequestClient: retries must be >= 1");
  connect();
}

RequestClient::~RequestClient() = default;

void RequestClient::connect() {
  impl_->socket = std::make_unique<zmq::socket_t>(impl_->context, zmq::socket_type::req);
  impl_->socket->set(zmq::sockopt::linger, 0);
  impl_->socket->set(zmq::sockopt::rcvtimeo, options_.timeout_ms);
  impl_->socket->set(zmq::sockopt::sndtimeo, options_.timeout_ms);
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

# fluxvla::serve — policy serving over ZeroMQ (docs/serving.md): the msgpack wire codec, the
# protocol (v1 / v2 requests and replies), CURVE keys, the PolicyServer, the request client and
# RemotePolicy; the codec and client are also the environment bridge's (eval). No libtorch.
find_package(cppzmq REQUIRED)
fluxvla_add_library(serve
  SOURCES
    curve.cc
    policy_server.cc
    protocol.cc
    remote_policy.cc
    request_client.cc
    wire_codec.cc
  PUBLIC_LIBS fluxvla::runtime fluxvla::io fluxvla::core
  PRIVATE_LIBS cppzmq)

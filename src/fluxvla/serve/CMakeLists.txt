# fluxvla::serve — the wire codec (msgpack maps with npy / JPEG arrays) and the ZeroMQ request
# client; shared by the environment bridge (eval) and remote policy serving. No libtorch.
find_package(cppzmq REQUIRED)
fluxvla_add_library(serve
  SOURCES
    request_client.cc
    wire_codec.cc
  PUBLIC_LIBS fluxvla::io fluxvla::core
  PRIVATE_LIBS cppzmq)

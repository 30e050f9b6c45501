# The wire codec and request client (src/fluxvla/serve). No libtorch. The Python side of the
# wire (msgpack + npy, pyzmq) is exercised by tests/interop/test_eval_closed_loop.py's bridge tests.
fluxvla_add_test(serve_wire_codec_test SOURCES wire_codec_test.cc LIBS fluxvla::serve LABELS serve)
set_property(GLOBAL APPEND PROPERTY FLUXVLA_ROBOT_SIDE_TESTS serve_wire_codec_test)

# The wire codec and request client (src/fluxvla/serve). No libtorch. The Python side of the
# wire (msgpack + npy, pyzmq) is exercised by tests/interop/test_eval_closed_loop.py's bridge tests.
fluxvla_add_test(serve_wire_codec_test SOURCES wire_codec_test.cc LIBS fluxvla::serve LABELS serve)
set_property(GLOBAL APPEND PROPERTY FLUXVLA_ROBOT_SIDE_TESTS serve_wire_codec_test)
find_package(cppzmq REQUIRED)
fluxvla_add_test(serve_policy_server_test SOURCES policy_server_test.cc LIBS fluxvla::serve LABELS serve TIMEOUT 120)
target_link_libraries(serve_policy_server_test PRIVATE cppzmq)
set_property(GLOBAL APPEND PROPERTY FLUXVLA_ROBOT_SIDE_TESTS serve_policy_server_test)
# A short libFuzzer run of the server's request decoding (tests/fuzz/serve_request_fuzz.cc,
# corpus tests/fuzz/corpus/serve_request), and the harness's self-test on that binary; skipped
# (77) without clang / libFuzzer, as the Parquet fuzzer is.
add_test(NAME serve_request_fuzz_smoke
  COMMAND bash ${PROJECT_SOURCE_DIR}/tests/fuzz/run_fuzz.sh serve_request 20 ${PROJECT_BINARY_DIR}/fuzz)
set_tests_properties(serve_request_fuzz_smoke PROPERTIES LABELS "serve;fuzz" TIMEOUT 300 SKIP_RETURN_CODE 77
  FIXTURES_SETUP serve_request_fuzzer)
add_test(NAME serve_request_fuzz_self_test
  COMMAND bash ${PROJECT_SOURCE_DIR}/tests/fuzz/run_fuzz.sh serve_request --self-test ${PROJECT_BINARY_DIR}/fuzz)
set_tests_properties(serve_request_fuzz_self_test PROPERTIES LABELS "serve;fuzz" TIMEOUT 120 SKIP_RETURN_CODE 77
  FIXTURES_REQUIRED serve_request_fuzzer)

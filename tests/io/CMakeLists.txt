set(FLUXVLA_IO_PARQUET_TESTS compression encoding metadata reader schema thrift_compact writer)
foreach(name ${FLUXVLA_IO_PARQUET_TESTS})
  fluxvla_add_test(io_${name}_test SOURCES parquet/${name}_test.cc LIBS fluxvla::io LABELS io)
endforeach()
fluxvla_add_test(io_png_test SOURCES png_test.cc LIBS fluxvla::io LABELS io)
fluxvla_add_test(io_hdf5_file_test SOURCES hdf5_file_test.cc LIBS fluxvla::io LABELS io)
include(${CMAKE_CURRENT_SOURCE_DIR}/media_tests.cmake)

# Tools the Python reference tests drive (tests/interop/test_parquet_writer.py).
add_executable(parquet_write_tool tools/parquet_write_tool.cc)
target_link_libraries(parquet_write_tool PRIVATE fluxvla::io)
fluxvla_project_target(parquet_write_tool)

# A short libFuzzer run of the Parquet reader on every test run (needs clang; skipped without:
# exit 77 means only "clang / libFuzzer missing", the script maps every libFuzzer finding to 1).
add_test(NAME io_parquet_fuzz_smoke
  COMMAND bash ${PROJECT_SOURCE_DIR}/tests/fuzz/run_fuzz.sh parquet_reader 20 ${PROJECT_BINARY_DIR}/fuzz)
set_tests_properties(io_parquet_fuzz_smoke PROPERTIES LABELS "io;fuzz" TIMEOUT 300 SKIP_RETURN_CODE 77
  FIXTURES_SETUP parquet_fuzzer)
# The harness itself: the fuzzer built above, run with a planted leak and a planted escaped
# std::exception, must report both as failures (a few seconds; no second compile).
add_test(NAME io_parquet_fuzz_self_test
  COMMAND bash ${PROJECT_SOURCE_DIR}/tests/fuzz/run_fuzz.sh parquet_reader --self-test ${PROJECT_BINARY_DIR}/fuzz)
set_tests_properties(io_parquet_fuzz_self_test PROPERTIES LABELS "io;fuzz" TIMEOUT 120 SKIP_RETURN_CODE 77
  FIXTURES_REQUIRED parquet_fuzzer)

// libFuzzer target for the Parquet reader: any input must either read or throw fluxvla::Error;
// crashes, hangs, leaks, out-of-bounds reads (ASan) and any other exception escaping the reader
// are bugs. Built and run by tests/fuzz/run_parquet_fuzz.sh.
//
// Self-test plants: FLUXVLA_FUZZ_PLANT=leak leaks one allocation per input and
// FLUXVLA_FUZZ_PLANT=foreign_exception throws a std::runtime_error (not a fluxvla::Error) out of
// the reader call. `run_parquet_fuzz.sh --self-test` runs this same binary with each plant and
// fails unless the fuzzer reports it as an error, so a harness change that hides leaks or escaped
// exceptions (e.g. exiting with CTest's skip code) cannot pass unnoticed.
#include <sys/mman.h>
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <stdexcept>
#include <string>

#include "fluxvla/core/error.h"
#include "fluxvla/io/parquet/reader.h"

namespace {

enum class Plant { kNone, kLeak, kForeignException };

Plant plant_from_env() {
  const char* text = std::getenv("FLUXVLA_FUZZ_PLANT");
  if (text == nullptr || *text == '\0') return Plant::kNone;
  if (std::strcmp(text, "leak") == 0) return Plant::kLeak;
  if (std::strcmp(text, "foreign_exception") == 0) return Plant::kForeignException;
  std::fprintf(stderr, "FLUXVLA_FUZZ_PLANT='%s': expected leak or foreign_exception\n", text);
  std::abort();
}

int input_fd() {
  static int fd = memfd_create("parquet-fuzz-input", 0);
  return fd;
}

// Written then cleared so that the allocation is unreachable (a leak LeakSanitizer reports) and the
// compiler cannot drop it.
void* volatile leak_sink = nullptr;

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const Plant plant = plant_from_env();
  const int fd = input_fd();
  if (fd < 0 || ftruncate(fd, 0) != 0) return 0;
  if (size > 0 && pwrite(fd, data, size, 0) != static_cast<ssize_t>(size)) return 0;
  const std::string path = "/proc/self/fd/" + std::to_string(fd);
  if (plant == Plant::kLeak) {
    leak_sink = new char[64];
    leak_sink = nullptr;
  }
  try {
    if (plant == Plant::kForeignException) throw std::runtime_error("planted foreign exception");
    const auto reader = fluxvla::io::parquet::ParquetReader::open(path);
    for (size_t c = 0; c < reader->schema().leaves().size(); ++c) {
      const auto column = reader->read_column(static_cast<int>(c));
      if (!column.is_byte_array && column.list_offsets.size() <= 2) {
        try {
          (void)column.fixed_shape_values();
        } catch (const fluxvla::Error&) {
        }
      }
    }
  } catch (const fluxvla::Error&) {
  }
  return 0;
}

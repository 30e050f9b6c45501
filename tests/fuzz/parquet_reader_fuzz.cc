// libFuzzer target for the Parquet reader: any input must either read or throw fluxvla::Error;
// crashes, hangs, leaks, out-of-bounds reads (ASan) and any other exception escaping the reader
// are bugs. Built and run by `tests/fuzz/run_fuzz.sh parquet_reader`; self-test plants in
// fuzz_plant.h.
#include <sys/mman.h>
#include <unistd.h>

#include <cstdint>
#include <string>

#include "fluxvla/core/error.h"
#include "fluxvla/io/parquet/reader.h"
#include "fuzz_plant.h"

namespace {

int input_fd() {
  static int fd = memfd_create("parquet-fuzz-input", 0);
  return fd;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const fluxvla::fuzz::Plant plant = fluxvla::fuzz::plant_from_env();
  const int fd = input_fd();
  if (fd < 0 || ftruncate(fd, 0) != 0) return 0;
  if (size > 0 && pwrite(fd, data, size, 0) != static_cast<ssize_t>(size)) return 0;
  const std::string path = "/proc/self/fd/" + std::to_string(fd);
  fluxvla::fuzz::plant_leak(plant);
  try {
    fluxvla::fuzz::plant_exception(plant);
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

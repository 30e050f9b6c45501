// Parquet decode throughput: reads every column of FILE (all row groups) REPEAT times with
// fluxvla's reader and prints JSON {"seconds": [...], "rows": N, "bytes": B}.
// Driven by bench/io/parquet_bench.py, which times pyarrow on the same file in the same run.
#include <cstdio>
#include <cstdlib>
#include <nlohmann/json.hpp>

#include "fluxvla/core/error.h"
#include "fluxvla/core/timing.h"
#include "fluxvla/io/parquet/reader.h"

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: parquet_decode_bench FILE [REPEAT]\n");
    return 2;
  }
  const int repeat = argc > 2 ? std::atoi(argv[2]) : 10;
  try {
    nlohmann::json out;
    std::vector<double> seconds;
    int64_t rows = 0;
    int64_t checksum = 0;
    for (int r = 0; r < repeat; ++r) {
      fluxvla::Stopwatch watch;
      const auto reader = fluxvla::io::parquet::ParquetReader::open(argv[1]);
      for (size_t c = 0; c < reader->schema().leaves().size(); ++c) {
        const auto column = reader->read_column(static_cast<int>(c));
        checksum += column.num_slots;  // keeps the work observable
      }
      seconds.push_back(watch.elapsed_s());
      rows = reader->num_rows();
    }
    out["seconds"] = seconds;
    out["rows"] = rows;
    out["slots_checksum"] = checksum;
    std::printf("%s\n", out.dump().c_str());
  } catch (const fluxvla::Error& e) {
    std::fprintf(stderr, "parquet_decode_bench: %s\n", e.what());
    return 1;
  }
  return 0;
}

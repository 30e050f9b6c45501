// `fluxvla io inspect FILE`: one inspector per format; commands_io.cc dispatches by file type.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace fluxvla::app {

struct InspectOptions {
  std::string path;
  int64_t rows = 0;                  // --rows N: print the first N rows' values (0: none)
  std::vector<std::string> columns;  // --columns a,b: only these columns (empty: all)
  bool json = false;                 // --json: machine-readable output, values included
};

// Parquet: schema, row groups, encodings, codecs, key-value metadata and, with rows, values.
// Throws fluxvla::Error (FormatError naming file, column and page on corrupt input).
void inspect_parquet(const InspectOptions& options);

}  // namespace fluxvla::app

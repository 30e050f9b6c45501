// ParquetWriter: writes Parquet files that pyarrow, HF datasets and LeRobot read back: the
// layout pyarrow itself produces for LeRobot data (nullable fields, 3-level LIST with the child
// named `element`, data page v1, RLE levels, dictionary encoding where it pays, SNAPPY by
// default, min/max/null-count statistics, key-value metadata such as `huggingface`).
//
// One write_row_group() call = one row group; copy_row_groups() appends row groups of an existing
// file byte for byte (compressed pages, statistics and all), for appending to a file by
// rewriting it without re-encoding. The file is written under a temporary name and
// published by close() (fsync + rename), so a crash or an exception never leaves a file without
// a footer under the final name; destroying an unclosed writer discards the temporary file.
// Not written: the ARROW:schema key (pyarrow then reads fixed-length lists as variable-length
// lists; the `huggingface` metadata carries the fixed length for datasets / LeRobot).
// Thread-safety: one writer per thread.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "fluxvla/core/array.h"
#include "fluxvla/io/parquet/metadata.h"

namespace fluxvla::io {
class AtomicFileWriter;
}

namespace fluxvla::io::parquet {

class ParquetReader;

struct ColumnSpec {
  enum class Kind {
    kScalar,      // one value of `dtype` per row
    kString,      // UTF-8 string per row
    kBinary,      // bytes per row
    kList,        // list of `dtype` per row (fixed `list_length` >= 0, or ragged with -1);
                  // nested fixed-shape lists with `list_shape` (see below)
    kImage,       // struct {bytes: binary, path: string}, as HF datasets stores Image features
    kStringList,  // list<string> per row (e.g. LeRobot v3 episode `tasks`)
  };
  std::string name;
  Kind kind = Kind::kScalar;
  DType dtype = DType::kFloat32;  // kScalar and kList elements; not bfloat16
  int64_t list_length = -1;
  // kList with 2+ dimensions: every row is a fixed-shape nested list (e.g. [2, 7]: a list of 2
  // lists of 7), stored as nested 3-level LISTs as pyarrow writes list<list<T>>; values are
  // [N, s1, s2, ...] (no offsets, no nulls inside). Empty or 1 entry: a flat list.
  std::vector<int64_t> list_shape;
  bool nullable = true;  // pyarrow's default: fields (and list elements) are nullable
};

// One column of one row group. Use the members that match the column's kind:
//   kScalar: values [N] of the spec dtype.
//   kList: values [N, k] (fixed length) or flat values [M] with offsets int64 [N + 1].
//   kString / kBinary: strings (N entries).
//   kStringList: strings (all elements, flattened) with offsets int64 [N + 1].
//   kImage: strings = PNG/JPEG bytes per row, paths = file names per row (may be empty strings).
// validity (bool [N]) marks null rows for nullable columns; absent = no nulls.
struct ColumnInput {
  Array values;
  std::optional<Array> offsets;
  std::vector<std::string> strings;
  std::vector<std::string> paths;
  std::optional<Array> validity;
};

struct WriterOptions {
  Codec codec = Codec::kSnappy;
  bool dictionary = true;                          // dictionary-encode columns where it pays
  size_t dictionary_page_limit = size_t{1} << 20;  // bytes; above it the chunk falls back to PLAIN
  size_t data_page_size = size_t{1} << 20;         // target uncompressed bytes per data page
  bool statistics = true;
  std::vector<KeyValue> key_value_metadata;
  std::string created_by;  // default: "fluxvla version <engine version>"
};

class ParquetWriter {
 public:
  // Validates the specs (unique names, supported dtypes) and opens the temporary file.
  // Throws InvalidArgument / IoError.
  ParquetWriter(const std::string& path, std::vector<ColumnSpec> columns, WriterOptions options = {});
  ~ParquetWriter();
  ParquetWriter(const ParquetWriter&) = delete;
  ParquetWriter& operator=(const ParquetWriter&) = delete;

  // Writes one row group. Throws InvalidArgument naming the column when an input does not match
  // its spec (wrong dtype, row count, offsets). A failed call leaves the file unusable: the
  // writer then refuses further calls and the temporary file is discarded.
  void write_row_group(const std::vector<ColumnInput>& columns);
  // Appends row groups `row_groups` of `source` (in that order) by copying their column chunks
  // byte for byte and shifting their offsets; nothing is decoded or re-encoded. The source schema
  // must equal this writer's (same elements, names, types, repetitions), else InvalidArgument
  // naming both files. Column / offset indexes of the source are not carried over (the
  // metadata has no fields for them). Throws IoError / FormatError on a short source; a failed
  // call leaves the writer failed, as write_row_group().
  void copy_row_groups(const ParquetReader& source, const std::vector<int>& row_groups);
  // Writes the footer and publishes the file under its final name.
  void close();

  int64_t num_rows() const { return num_rows_; }
  int num_row_groups() const { return static_cast<int>(metadata_.row_groups.size()); }
  const std::vector<ColumnSpec>& columns() const { return specs_; }

  // The `huggingface` key-value value HF datasets writes for these columns:
  // {"info": {"features": {...}}} with Value / Sequence (length) / Image types.
  static std::string huggingface_metadata(const std::vector<ColumnSpec>& columns);

 private:
  void write(const std::string& bytes);

  std::string path_;
  std::vector<ColumnSpec> specs_;
  WriterOptions options_;
  std::unique_ptr<AtomicFileWriter> file_;
  FileMetaData metadata_;
  int64_t offset_ = 0;
  int64_t num_rows_ = 0;
  bool failed_ = false;
  bool closed_ = false;
};

}  // namespace fluxvla::io::parquet

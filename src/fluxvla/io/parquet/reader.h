// ParquetReader: reads Parquet files written by pyarrow / LeRobot (and any conforming writer)
// into fluxvla::Array columns, without Arrow.
//
// Supported: data pages v1 and v2, dictionary pages; PLAIN, RLE/bit-packed (levels, booleans,
// dictionary indices), PLAIN_DICTIONARY / RLE_DICTIONARY, DELTA_BINARY_PACKED,
// DELTA_LENGTH_BYTE_ARRAY, DELTA_BYTE_ARRAY, BYTE_STREAM_SPLIT; codecs UNCOMPRESSED, SNAPPY, ZSTD,
// GZIP; nesting through repetition/definition levels (lists at any depth, structs, maps).
// Unsupported, with a clear error: encryption, external column chunks, LZ4/BROTLI/LZO.
//
// Memory: open() reads only the footer. read_column() reads the byte ranges of the requested
// column chunks (pread) and holds one column's values; memory is bounded by what is read.
// Errors: FormatError naming the file, column (and row group / page) for any malformed input;
// reads never go past the data they were given. IoError for OS failures.
// Thread-safety: a ParquetReader may be shared; read_column() is safe to call concurrently
// (pread, no shared cursor).
// Ownership: the reader owns its file descriptor and is neither copyable nor movable (a copy
// would close the descriptor twice); open() hands it out as a unique_ptr, share it by reference.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "fluxvla/core/array.h"
#include "fluxvla/io/parquet/metadata.h"
#include "fluxvla/io/parquet/schema.h"

namespace fluxvla::io::parquet {

// One leaf column read across the selected row groups.
//
// Layout (Arrow-like): a value slot per leaf position. Flat columns have one slot per row.
// Lists add one offsets array per nesting level, outermost first: list_offsets[0] has
// num_rows + 1 entries and indexes level-1 elements (for one list level these are the slots).
// Byte-array leaves store all bytes in `values` (uint8) and slot boundaries in `value_offsets`.
// Nulls: `validity` (per slot) and `list_validity[level]` (per list) exist only when some
// entry is null; null slots hold zeros.
struct ColumnData {
  std::string name;
  DType dtype = DType::kUInt8;  // element dtype (uint8 for byte arrays)
  bool is_byte_array = false;
  bool is_string = false;
  int64_t num_rows = 0;
  int64_t num_slots = 0;
  Array values;
  std::optional<Array> value_offsets;  // int64 [num_slots + 1]
  std::optional<Array> validity;       // bool [num_slots]
  std::vector<Array> list_offsets;     // int64, one per list level
  std::vector<std::optional<Array>> list_validity;

  // Byte-array slot i as bytes.
  std::string_view bytes_at(int64_t slot) const;
  // All byte-array slots as strings (nulls as "").
  std::vector<std::string> strings() const;
  // For numeric columns whose lists all have one length per level and no nulls: the values as
  // [num_rows, k1, ...] (flat columns: [num_rows]). Throws FormatError naming the first row whose
  // length differs, or the first null.
  Array fixed_shape_values() const;
};

class ParquetReader {
 public:
  // Opens `path` and parses its footer. Throws IoError / FormatError naming the file.
  static std::unique_ptr<ParquetReader> open(const std::string& path);
  ~ParquetReader();
  ParquetReader(const ParquetReader&) = delete;
  ParquetReader& operator=(const ParquetReader&) = delete;
  ParquetReader(ParquetReader&&) = delete;
  ParquetReader& operator=(ParquetReader&&) = delete;

  const std::string& path() const { return path_; }
  const FileMetaData& metadata() const { return metadata_; }
  const Schema& schema() const { return schema_; }
  int64_t num_rows() const { return metadata_.num_rows; }
  int num_row_groups() const { return static_cast<int>(metadata_.row_groups.size()); }
  int64_t row_group_num_rows(int row_group) const;
  int64_t file_size() const { return file_size_; }

  // Key-value metadata lookup (e.g. "huggingface", "ARROW:schema").
  std::optional<std::string> key_value(std::string_view key) const;

  // Leaf column index by name: the leaf's dotted path ("action.list.element"), or a top-level
  // field name that has exactly one leaf ("action"). Throws FormatError listing the columns, with
  // a "did you mean" hint, when nothing matches.
  int find_column(std::string_view name) const;
  std::vector<std::string> column_names() const;  // leaf names

  // Reads leaf `leaf` from `row_groups` (all when empty), concatenated in the given order.
  ColumnData read_column(int leaf, const std::vector<int>& row_groups = {}) const;
  ColumnData read_column(std::string_view name, const std::vector<int>& row_groups = {}) const {
    return read_column(find_column(name), row_groups);
  }

  // Statistics of one column chunk as stored (plain-encoded min/max); nullptr when absent.
  const Statistics* statistics(int row_group, int leaf) const;

  // Encodings actually used by the pages of a column chunk (reads the page headers only).
  struct ChunkPages {
    std::vector<std::string> page_types;  // e.g. DICTIONARY_PAGE, DATA_PAGE
    std::vector<std::string> encodings;   // value encodings in page order
  };
  ChunkPages inspect_pages(int row_group, int leaf) const;

 private:
  ParquetReader() = default;
  struct RawColumn;
  class PageDecoder;  // decodes one column chunk's pages into a RawColumn (reader.cc)
  // Decodes row group `row_group`'s chunk of `leaf`, appending its levels and values to *raw.
  void read_chunk(int row_group, int leaf, RawColumn* raw) const;
  // The chunk's bytes, from its first page; FormatError when they lie outside the data area.
  std::vector<uint8_t> read_chunk_bytes(const ColumnMetaData& meta, const std::string& context) const;
  std::vector<uint8_t> read_range(int64_t offset, int64_t length, const std::string& what) const;
  std::string chunk_context(int row_group, int leaf) const;

  std::string path_;
  int fd_ = -1;
  int64_t file_size_ = 0;
  FileMetaData metadata_;
  Schema schema_;
};

}  // namespace fluxvla::io::parquet

// safetensors: the Hugging Face weight format (https://github.com/huggingface/safetensors).
//
// Layout: u64 little-endian N, N bytes of JSON header, then the data section. The header maps
// tensor name -> {"dtype", "shape", "data_offsets": [begin, end]} (offsets relative to the data
// section) plus an optional "__metadata__" object of string -> string.
//
// Reading maps the file (MappedFile) and returns zero-copy, read-only Array views whose
// keep-alive is the mapping: views stay valid after the SafetensorsFile is destroyed. A tensor
// whose bytes are not aligned to its element size (legal in the format; never the case for
// files written by us or by the `safetensors` package) is copied instead, so typed spans are
// always aligned; SafetensorsTensorInfo::aligned tells which.
//
// Validation at open (FormatError naming the file and the tensor):
//   file shorter than 8 bytes; header length 0, > 100'000'000 (the reference limit) or past
//   the end of the file; header not valid UTF-8 JSON or not an object; an entry that is not an
//   object with a known dtype, a shape of non-negative integers and two offsets begin <= end;
//   byte size != numel * dtype size; offsets past the data section; overlapping tensors; holes
//   between tensors or data not covered up to the end of the file; __metadata__ not a
//   string -> string object. Unknown entry keys are ignored, as the reference does.
// BOOL tensors are checked for bytes other than 0/1 when viewed (tensor()).
//
// dtypes: F64 F32 F16 BF16 I64 I32 I16 I8 U8 BOOL. Others (U16, U32, U64, F8_*) are rejected at
// open with an "unsupported dtype" FormatError.
//
// Writing is atomic (AtomicFileWriter). Tensors are laid out like the reference writer: sorted
// by element size (largest first), then by name, so every tensor is aligned; the header is
// padded with spaces to a multiple of 8 bytes.
// Thread-safety: a SafetensorsFile is immutable after open; concurrent reads are safe.
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "fluxvla/core/array.h"
#include "fluxvla/io/mapped_file.h"

namespace fluxvla::io {

// "F32" <-> DType::kFloat32 and so on for the ten dtypes listed above.
std::string_view safetensors_dtype_name(DType dtype);
std::optional<DType> safetensors_dtype_from_name(std::string_view name);

struct SafetensorsTensorInfo {
  std::string name;
  DType dtype = DType::kFloat32;
  Shape shape;
  uint64_t begin = 0;  // byte offsets relative to the data section, [begin, end)
  uint64_t end = 0;
  bool aligned = true;  // file offset of begin is a multiple of dtype_size(dtype)
  uint64_t nbytes() const { return end - begin; }
};

class SafetensorsFile {
 public:
  // Maps and validates `path`. Throws IoError (cannot open/map) or FormatError (see above).
  static SafetensorsFile open(const std::filesystem::path& path);

  const std::string& path() const { return mapping_->path(); }
  // Tensors in data-offset order.
  const std::vector<SafetensorsTensorInfo>& tensors() const { return tensors_; }
  const std::map<std::string, std::string>& metadata() const { return metadata_; }
  uint64_t header_size() const { return header_size_; }
  // File offset where the data section begins (8 + header_size()).
  uint64_t data_offset() const { return 8 + header_size_; }

  bool contains(std::string_view name) const;
  // Throws InvalidArgument naming the file and the tensor when absent.
  const SafetensorsTensorInfo& info(std::string_view name) const;
  // Zero-copy read-only view (a copy when unaligned). Throws InvalidArgument when absent,
  // FormatError for a BOOL tensor holding bytes other than 0/1.
  Array tensor(std::string_view name) const;
  // All tensors by name.
  std::map<std::string, Array> load_all() const;

 private:
  SafetensorsFile() = default;
  std::shared_ptr<const MappedFile> mapping_;
  std::vector<SafetensorsTensorInfo> tensors_;
  std::map<std::string, size_t, std::less<>> by_name_;
  std::map<std::string, std::string> metadata_;
  uint64_t header_size_ = 0;
};

// Parses and validates a header; `what` names the file in errors, `data_size` is the size of
// the data section (file size - 8 - header length). Exposed for tests and the inspect command.
struct SafetensorsHeader {
  std::vector<SafetensorsTensorInfo> tensors;  // data-offset order
  std::map<std::string, std::string> metadata;
};
SafetensorsHeader parse_safetensors_header(std::string_view json_text, uint64_t data_size,
                                           const std::string& what);

using NamedArrays = std::vector<std::pair<std::string, Array>>;

// Writes `tensors` (any dtype of the ten, any C-contiguous Array) and `metadata` to `path`
// atomically. Throws InvalidArgument for duplicate or empty names or the name "__metadata__",
// IoError on OS failures (no file is left under `path` then).
void write_safetensors(const std::filesystem::path& path, const NamedArrays& tensors,
                       const std::map<std::string, std::string>& metadata = {});

// The bytes write_safetensors would write (header + data), for in-memory use.
std::string serialize_safetensors(const NamedArrays& tensors,
                                  const std::map<std::string, std::string>& metadata = {});

}  // namespace fluxvla::io

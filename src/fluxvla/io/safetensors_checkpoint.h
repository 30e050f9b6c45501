// SafetensorsCheckpoint: one set of named weights stored as a single safetensors file or as
// shards with a Hugging Face index ("model.safetensors.index.json"):
//   {"metadata": {"total_size": 123}, "weight_map": {"a.weight": "model-00001-of-00002.safetensors", ...}}
//
// open() accepts a .safetensors file, an *.index.json file, or a directory holding
// model.safetensors.index.json (preferred) or model.safetensors. Shards are opened (mapped) once
// at open and validated; tensor() returns the same zero-copy views as SafetensorsFile.
//
// Index validation (FormatError naming the index file, tensor and shard): weight_map missing or
// not a string -> string object; a shard path that is absolute or leaves the index's directory;
// a shard that cannot be opened (IoError) or is invalid (its own FormatError); a tensor listed in
// weight_map but absent from its shard; a tensor present in more than one shard. Tensors in a
// shard that weight_map does not list are ignored (as transformers does). metadata.total_size is
// not checked: writers disagree on what it counts.
// Thread-safety: immutable after open; concurrent reads are safe.
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <string>
#include <string_view>
#include <vector>

#include "fluxvla/io/safetensors.h"

namespace fluxvla::io {

class SafetensorsCheckpoint {
 public:
  static SafetensorsCheckpoint open(const std::filesystem::path& path);

  // Sorted tensor names.
  std::vector<std::string> tensor_names() const;
  bool contains(std::string_view name) const;
  // Throw InvalidArgument naming the checkpoint and tensor when absent.
  const SafetensorsTensorInfo& info(std::string_view name) const;
  Array tensor(std::string_view name) const;
  // File holding `name`.
  const std::string& shard_of(std::string_view name) const;
  const std::vector<SafetensorsFile>& shards() const { return shards_; }
  // The index's "metadata" object as JSON text ("{}" for a single file).
  const std::string& index_metadata_json() const { return index_metadata_json_; }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
  std::vector<SafetensorsFile> shards_;
  std::map<std::string, size_t, std::less<>> shard_by_name_;
  std::string index_metadata_json_ = "{}";
};

struct ShardedWriteOptions {
  // A new shard starts when adding a tensor would pass this many bytes (a larger tensor gets a
  // shard of its own). Hugging Face's default is 5 GB.
  uint64_t max_shard_bytes = 5'000'000'000;
  std::string base_name = "model";  // model-00001-of-00003.safetensors, model.safetensors.index.json
};

// Writes `tensors` into `directory` as shards plus the index (or as a single <base>.safetensors
// without index when everything fits one shard). Each file is written atomically, the index
// last. Returns the path of the index (or of the single file).
std::filesystem::path write_safetensors_sharded(const std::filesystem::path& directory,
                                                const NamedArrays& tensors,
                                                const ShardedWriteOptions& options = {},
                                                const std::map<std::string, std::string>& metadata = {});

}  // namespace fluxvla::io

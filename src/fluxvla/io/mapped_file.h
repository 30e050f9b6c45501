// MappedFile: a whole file mapped read-only into memory (mmap), the keep-alive behind zero-copy
// Array views (safetensors tensors, npy data).
//
// Views borrow the mapping: hold the shared_ptr (Array::borrow_readonly's keep-alive) for as
// long as any view lives. shared_ptr is deliberate here: every Array view co-owns the mapping.
// An empty file maps to data() == nullptr, size() == 0.
// The file must not be truncated by another process while mapped (reading a truncated mapping
// raises SIGBUS); files we write are replaced atomically (rename), which keeps old mappings valid.
// Thread-safety: immutable after open; concurrent reads are safe.
#pragma once

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <span>
#include <string>

namespace fluxvla::io {

class MappedFile {
 public:
  // Maps `path` read-only. Throws IoError (naming path and strerror) when it cannot be opened,
  // stat'ed or mapped, and when it is not a regular file.
  static std::shared_ptr<const MappedFile> open(const std::filesystem::path& path);

  ~MappedFile();
  MappedFile(const MappedFile&) = delete;
  MappedFile& operator=(const MappedFile&) = delete;

  const uint8_t* data() const { return data_; }
  size_t size() const { return size_; }
  std::span<const uint8_t> bytes() const { return {data_, size_}; }
  const std::string& path() const { return path_; }

 private:
  MappedFile() = default;
  const uint8_t* data_ = nullptr;
  size_t size_ = 0;
  std::string path_;
};

}  // namespace fluxvla::io

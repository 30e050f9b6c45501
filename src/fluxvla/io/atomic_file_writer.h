// AtomicFileWriter: writes a file under a temporary name next to the target and publishes it
// with fsync + rename, so a crash never leaves a partial file under the final name.
//
//   AtomicFileWriter out("model.safetensors");
//   out.write(header); out.write(data);
//   out.commit();   // fsync(file), rename(tmp, final), fsync(directory)
//
// The temporary is "<final>.tmp-<pid>-<n>" in the same directory (rename is atomic only within
// one file system). Destroying an uncommitted writer (an exception on the way) removes the
// temporary and leaves any existing file under the final name untouched.
// Throws IoError naming the path and strerror on any OS failure.
// Thread-safety: one writer per thread; distinct writers may target distinct files concurrently.
#pragma once

#include <cstddef>
#include <filesystem>
#include <span>
#include <string>
#include <string_view>

namespace fluxvla::io {

class AtomicFileWriter {
 public:
  explicit AtomicFileWriter(const std::filesystem::path& final_path);
  ~AtomicFileWriter();
  AtomicFileWriter(const AtomicFileWriter&) = delete;
  AtomicFileWriter& operator=(const AtomicFileWriter&) = delete;

  void write(const void* data, size_t size);
  void write(std::string_view bytes) { write(bytes.data(), bytes.size()); }
  void write(std::span<const uint8_t> bytes) { write(bytes.data(), bytes.size()); }
  // Flushes to disk and renames onto the final path. Throws IoError; after a failure the
  // temporary is removed by the destructor.
  void commit();

  const std::filesystem::path& final_path() const { return final_path_; }
  const std::filesystem::path& temp_path() const { return temp_path_; }

 private:
  std::filesystem::path final_path_;
  std::filesystem::path temp_path_;
  int fd_ = -1;
  bool committed_ = false;
};

// Publishes `temp` (a finished file written by someone else, e.g. a muxer) under `final_path`:
// fsync(temp), rename, fsync(directory). Throws IoError.
void publish_file_atomically(const std::filesystem::path& temp, const std::filesystem::path& final_path);

// Writes `text` as the whole file through an AtomicFileWriter. Throws IoError.
void write_file_atomically(const std::filesystem::path& path, std::string_view text);
// The whole file as bytes. Throws IoError naming the path.
std::string read_whole_file(const std::filesystem::path& path);

// A unique temporary name next to `final_path` ("<final>.tmp-<pid>-<n>"), not created.
std::filesystem::path temp_path_for(const std::filesystem::path& final_path);

}  // namespace fluxvla::io

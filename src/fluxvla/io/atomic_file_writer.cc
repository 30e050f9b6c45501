#include "fluxvla/io/atomic_file_writer.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstring>
#include <fstream>
#include <sstream>

#include <fmt/format.h>

#include "fluxvla/core/error.h"

namespace fluxvla::io {
namespace {

[[noreturn]] void throw_os(const std::string& what, const std::filesystem::path& path, int err) {
  throw IoError(fmt::format("{} '{}': {}", what, path.string(), std::strerror(err)));
}

void fsync_directory_of(const std::filesystem::path& path) {
  std::filesystem::path dir = path.parent_path();
  if (dir.empty()) dir = ".";
  const int fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) return;  // best effort: some file systems do not allow opening directories
  ::fsync(fd);
  ::close(fd);
}

}  // namespace

std::filesystem::path temp_path_for(const std::filesystem::path& final_path) {
  static std::atomic<uint64_t> counter{0};
  return final_path.string() + fmt::format(".tmp-{}-{}", ::getpid(), counter.fetch_add(1));
}

AtomicFileWriter::AtomicFileWriter(const std::filesystem::path& final_path)
    : final_path_(final_path), temp_path_(temp_path_for(final_path)) {
  fd_ = ::open(temp_path_.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
  if (fd_ < 0) throw_os("cannot create", temp_path_, errno);
}

AtomicFileWriter::~AtomicFileWriter() {
  if (fd_ >= 0) ::close(fd_);
  if (!committed_) ::unlink(temp_path_.c_str());
}

void AtomicFileWriter::write(const void* data, size_t size) {
  if (fd_ < 0) throw IoError(fmt::format("write to '{}' after commit", final_path_.string()));
  const char* p = static_cast<const char*>(data);
  while (size > 0) {
    const ssize_t n = ::write(fd_, p, size);
    if (n < 0) {
      if (errno == EINTR) continue;
      throw_os("cannot write", temp_path_, errno);
    }
    p += n;
    size -= static_cast<size_t>(n);
  }
}

void AtomicFileWriter::commit() {
  if (fd_ < 0) throw IoError(fmt::format("'{}' committed twice", final_path_.string()));
  if (::fsync(fd_) != 0) throw_os("cannot fsync", temp_path_, errno);
  const int rc = ::close(fd_);
  fd_ = -1;
  if (rc != 0) throw_os("cannot close", temp_path_, errno);
  if (::rename(temp_path_.c_str(), final_path_.c_str()) != 0)
    throw_os("cannot rename onto", final_path_, errno);
  committed_ = true;
  fsync_directory_of(final_path_);
}

void write_file_atomically(const std::filesystem::path& path, std::string_view text) {
  AtomicFileWriter out(path);
  out.write(text);
  out.commit();
}

std::string read_whole_file(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw IoError(path.string() + ": cannot open");
  std::stringstream s;
  s << in.rdbuf();
  if (in.bad()) throw IoError(path.string() + ": read failed");
  return s.str();
}

void publish_file_atomically(const std::filesystem::path& temp, const std::filesystem::path& final_path) {
  const int fd = ::open(temp.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) throw_os("cannot open", temp, errno);
  const int rc = ::fsync(fd);
  const int err = errno;
  ::close(fd);
  if (rc != 0) throw_os("cannot fsync", temp, err);
  if (::rename(temp.c_str(), final_path.c_str()) != 0) throw_os("cannot rename onto", final_path, errno);
  fsync_directory_of(final_path);
}

}  // namespace fluxvla::io

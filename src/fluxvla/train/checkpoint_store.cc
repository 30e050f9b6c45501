#include "fluxvla/train/checkpoint_store.h"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <fstream>

#include <fmt/format.h>

#include "fluxvla/core/error.h"
#include "fluxvla/io/atomic_file_writer.h"

namespace fluxvla::train {

namespace fs = std::filesystem;

namespace {

constexpr const char* kStagingPrefix = ".staging-";

std::optional<int64_t> step_of(const std::string& name) {
  if (name.rfind("step-", 0) != 0 || name.size() <= 5) return std::nullopt;
  int64_t v = 0;
  for (size_t i = 5; i < name.size(); ++i) {
    if (name[i] < '0' || name[i] > '9') return std::nullopt;
    v = v * 10 + (name[i] - '0');
  }
  return v;
}

}  // namespace

void fsync_path(const fs::path& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) throw IoError(fmt::format("{}: cannot open to fsync: {}", path.string(), std::strerror(errno)));
  const int rc = ::fsync(fd);
  const int err = errno;
  ::close(fd);
  if (rc != 0) throw IoError(fmt::format("{}: fsync failed: {}", path.string(), std::strerror(err)));
}

CheckpointStore::CheckpointStore(fs::path dir, int64_t keep_last)
    : dir_(std::move(dir)), keep_last_(keep_last) {
  if (keep_last_ < 1)
    throw InvalidArgument(fmt::format("checkpoints: keep_last must be >= 1, got {}", keep_last_));
  std::error_code ec;
  fs::create_directories(dir_, ec);
  if (ec)
    throw IoError(fmt::format("{}: cannot create the checkpoint folder: {}", dir_.string(), ec.message()));
}

std::string CheckpointStore::folder_name(int64_t step) { return fmt::format("step-{:08d}", step); }

fs::path CheckpointStore::begin(int64_t step) {
  for (const auto& entry : fs::directory_iterator(dir_)) {
    if (entry.path().filename().string().rfind(kStagingPrefix, 0) == 0) fs::remove_all(entry.path());
  }
  const fs::path staging = dir_ / fmt::format("{}{}-{}", kStagingPrefix, folder_name(step), ::getpid());
  fs::create_directories(staging);
  return staging;
}

void CheckpointStore::abort(const fs::path& staging) {
  std::error_code ec;
  fs::remove_all(staging, ec);
}

fs::path CheckpointStore::commit(const fs::path& staging) {
  const std::string name = staging.filename().string();
  if (name.rfind(kStagingPrefix, 0) != 0) {
    throw InvalidArgument(fmt::format("{}: not a staging folder of this store", staging.string()));
  }
  const std::string final_name =
      name.substr(std::strlen(kStagingPrefix), name.rfind('-') - std::strlen(kStagingPrefix));
  const fs::path final_path = dir_ / final_name;
  if (fs::exists(final_path)) {
    throw InvalidArgument(fmt::format("{}: checkpoint exists already", final_path.string()));
  }
  for (const auto& entry : fs::recursive_directory_iterator(staging)) {
    if (entry.is_regular_file()) fsync_path(entry.path());
  }
  fsync_path(staging);
  std::error_code ec;
  fs::rename(staging, final_path, ec);
  if (ec)
    throw IoError(
        fmt::format("{} -> {}: rename failed: {}", staging.string(), final_path.string(), ec.message()));
  fsync_path(dir_);
  io::AtomicFileWriter latest(dir_ / "latest");
  latest.write(final_name + "\n");
  latest.commit();
  // Prune the oldest beyond keep_last (the list is sorted; the newest is `latest`).
  const auto all = list();
  for (size_t i = 0; i + static_cast<size_t>(keep_last_) < all.size(); ++i) fs::remove_all(all[i].second);
  return final_path;
}

std::optional<fs::path> CheckpointStore::latest() const {
  std::ifstream in(dir_ / "latest");
  if (!in) return std::nullopt;
  std::string name;
  std::getline(in, name);
  const fs::path path = dir_ / name;
  if (name.empty() || !step_of(name) || !fs::is_directory(path)) {
    throw FormatError(fmt::format("{}: names '{}', which is not a checkpoint folder here",
                                  (dir_ / "latest").string(), name));
  }
  return path;
}

std::vector<std::pair<int64_t, fs::path>> CheckpointStore::list() const {
  std::vector<std::pair<int64_t, fs::path>> out;
  for (const auto& entry : fs::directory_iterator(dir_)) {
    if (!entry.is_directory()) continue;
    if (const auto step = step_of(entry.path().filename().string())) out.emplace_back(*step, entry.path());
  }
  std::sort(out.begin(), out.end());
  return out;
}

}  // namespace fluxvla::train

// CheckpointStore: the run's checkpoints/ folder (DESIGN.md section 7) — complete checkpoints
// only, the newest named by `latest`, the last K kept.
//
//   CheckpointStore store(run_dir / "checkpoints", keep_last);
//   auto staging = store.begin(step);         // an empty folder to write the files into
//   ... write model.safetensors, optimizer state, trainer_state.json into staging ...
//   store.commit(staging);                    // publish as step-XXXXXXXX, update latest, prune
//
// Atomicity: commit() fsyncs every file of the staging folder and the folder itself, renames
// it to `step-XXXXXXXX` (atomic within one file system), fsyncs checkpoints/, then rewrites
// `latest` (a one-line text file holding the folder name) through a temporary + rename. A crash
// at any point leaves `latest` naming a complete checkpoint (or absent before the first one);
// staging folders (`.staging-*`) of crashed writers are removed by the next begin().
// Pruning removes the oldest complete checkpoints beyond keep_last, never the one `latest`
// names. Thread-safety: one writer (rank 0) per folder.
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <vector>

namespace fluxvla::train {

class CheckpointStore {
 public:
  // Creates `dir` if needed. keep_last >= 1.
  CheckpointStore(std::filesystem::path dir, int64_t keep_last);

  std::filesystem::path begin(int64_t step);
  // Returns the published folder. Throws IoError (the staging folder is left for the next
  // begin() to remove) or InvalidArgument when that step already exists.
  std::filesystem::path commit(const std::filesystem::path& staging);
  // Abandons a staging folder (an error while writing it).
  void abort(const std::filesystem::path& staging);

  // The folder `latest` names; nullopt when there is none. Throws FormatError when `latest`
  // names a folder that does not exist.
  std::optional<std::filesystem::path> latest() const;
  // Complete checkpoints, oldest first, as (step, folder).
  std::vector<std::pair<int64_t, std::filesystem::path>> list() const;
  const std::filesystem::path& dir() const { return dir_; }

  static std::string folder_name(int64_t step);  // "step-00001000"

 private:
  std::filesystem::path dir_;
  int64_t keep_last_;
};

// fsyncs a file or folder; throws IoError naming it.
void fsync_path(const std::filesystem::path& path);

}  // namespace fluxvla::train

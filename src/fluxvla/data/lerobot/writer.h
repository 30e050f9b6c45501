// LeRobotDatasetWriter: records episodes into a LeRobot dataset (format v2.1 or v3.0) that
// LeRobot and our reader load.
//
//   auto w = LeRobotDatasetWriter::create(root, features, options);
//   for each step: w->add_frame(sample);   // every declared feature + "task" (a string)
//   w->save_episode();                     // or w->clear_episode() to drop it
//
// Per episode: the data parquet (LeRobot's columns, pyarrow's layout, `huggingface` metadata;
// the default features timestamp = frame_index / fps, frame_index, episode_index, index,
// task_index are filled in), one mp4 per camera (io::VideoEncoder, LeRobot's AV1 defaults),
// exact per-episode statistics of every numeric feature (min, max, mean, std, count; v3.0 adds
// q01 q10 q50 q90 q99, exact order statistics with numpy's linear interpolation) and of every
// camera (per channel, values / 255, over LeRobot's evenly spaced frame sample), tasks, episode
// metadata and info.json.
//
// Crash safety: an episode is written completely or not at all. Every file is written under a
// temporary name and renamed; info.json is written last and is the commit point: the reader
// trusts its totals and ignores metadata of an episode whose save was interrupted. The dataset
// is readable after every save_episode().
// Layout note: v3.0 files hold one episode each (data file and per-camera video; file_index =
// episode index within its chunk); LeRobot packs several episodes per file up to
// data_files_size_in_mb. Both layouts are valid v3.0 and load in LeRobot and here.
// Thread-safety: one writer per dataset, one thread.
#pragma once

#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "fluxvla/core/sample.h"
#include "fluxvla/data/lerobot/episode_index.h"
#include "fluxvla/data/lerobot/info.h"
#include "fluxvla/data/lerobot/stats.h"
#include "fluxvla/io/video_encoder.h"

namespace fluxvla::data::lerobot {

struct LeRobotWriterOptions {
  FormatVersion version = FormatVersion::kV30;
  double fps = 30;
  std::optional<std::string> robot_type;
  int64_t chunks_size = 1000;
  int64_t row_group_size = 1000;  // data rows per Parquet row group
  io::VideoEncoderOptions video;  // codec / crf / gop; fps is taken from `fps`
  // JSON object stored in info.json under "fluxvla" (e.g. embodiment conventions of a
  // conversion); LeRobot ignores unknown keys. Empty: none.
  std::string extra_info_json;
};

class LeRobotDatasetWriter {
 public:
  // `features`: the user features (not the five default ones). Numeric features of shape [1] or
  // [D]; "string" features of shape [1]; cameras with dtype "video" and shape [H, W, 3].
  // `root` must not exist or be empty. Throws InvalidArgument naming the feature.
  static std::unique_ptr<LeRobotDatasetWriter> create(const std::filesystem::path& root,
                                                      std::vector<FeatureSpec> features,
                                                      LeRobotWriterOptions options = {});
  // For conversions: `features` is a complete list including the five default ones, kept in
  // its order, and `video_info` per camera is kept as given.
  static std::unique_ptr<LeRobotDatasetWriter> create_for_import(const std::filesystem::path& root,
                                                                 std::vector<FeatureSpec> features,
                                                                 LeRobotWriterOptions options);
  ~LeRobotDatasetWriter();

  // Buffers one frame. Throws InvalidArgument naming the key on a missing key, wrong dtype or
  // shape; the episode buffer is unchanged then.
  void add_frame(const Sample& frame);
  int64_t episode_frames() const { return static_cast<int64_t>(frames_); }
  // Writes the buffered episode; returns its episode_index. On failure the dataset is left as it
  // was before the call (the episode buffer is kept, so the caller may retry or clear).
  int64_t save_episode();
  void clear_episode();

  // Conversion support: sets the task table (task_index values in imported data refer to it).
  void import_tasks(const std::vector<std::string>& tasks);
  // Adds a finished episode from existing files: copies `data_file` byte for byte (its rows must
  // be this episode's, `index` numbered from the current total) and one video per camera, and
  // records `episode_tasks` and `stats`. Same commit protocol as save_episode().
  int64_t import_episode(const std::filesystem::path& data_file,
                         const std::map<std::string, std::filesystem::path>& videos, int64_t length,
                         const std::vector<std::string>& episode_tasks, const DatasetStats& stats);

  const DatasetInfo& info() const { return info_; }
  int64_t num_episodes() const { return static_cast<int64_t>(episodes_.size()); }

 private:
  LeRobotDatasetWriter() = default;
  void write_metadata();
  // Template fields of episode `ep`'s file paths (chunk / file or episode indices).
  std::map<std::string, int64_t> path_fields(int64_t episode) const;
  // Appends the episode to the in-memory dataset and writes the metadata (info.json last);
  // on failure restores the in-memory state and rethrows.
  void commit_episode(Episode episode, DatasetStats stats, std::vector<std::string> tasks);

  std::filesystem::path root_;
  LeRobotWriterOptions options_;
  DatasetInfo info_;
  std::vector<FeatureSpec> user_features_;
  // Episode buffer: per feature the concatenated raw bytes of its values, per camera frames.
  std::vector<std::vector<uint8_t>> columns_;
  std::vector<std::vector<uint8_t>> camera_frames_;
  std::vector<std::string> frame_tasks_;
  std::vector<std::vector<std::string>> string_columns_;
  size_t frames_ = 0;
  // Dataset so far.
  std::vector<Episode> episodes_;
  std::vector<std::string> tasks_;
  std::vector<DatasetStats> episode_stats_;
};

// Statistics of one feature over `rows` frames of `dim` float64 values each (row-major).
// `quantiles` adds q01 q10 q50 q90 q99.
FeatureStats compute_feature_stats(const std::vector<double>& values, int64_t rows, int64_t dim,
                                   bool quantiles);

}  // namespace fluxvla::data::lerobot

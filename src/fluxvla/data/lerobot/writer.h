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
// v3.0 file packing (as LeRobot): data/chunk-C/file-F.parquet holds consecutive episodes, one row
// group each, and videos/<cam>/chunk-C/file-F.mp4 concatenates them per camera (stream copy,
// io::concat_videos). A new episode goes into the current file unless the current file's size
// plus the episode's own file size would reach `data_files_size_in_mb` (`video_files_size_in_mb`
// per camera, each camera rolling over on its own); then it starts the next file. File indices
// run 0..chunks_size-1 per chunk directory, then continue in the next chunk. The episode rows of
// meta/episodes/chunk-000/file-000.parquet record data/chunk_index, data/file_index,
// dataset_from_index, dataset_to_index, per camera videos/<cam>/chunk_index, file_index,
// from_timestamp (= frames before the episode in that mp4 / fps, exact: it is the episode's
// first pts) and to_timestamp, and the episode's statistics as stats/<feature>/<stat> columns
// (list<double>; count list<int64>; camera statistics nested [3, 1, 1] as LeRobot writes them).
//
// Appending to a data file rewrites it: the committed row groups are copied byte for byte
// (ParquetWriter::copy_row_groups: no decoding or re-encoding) followed by the new episode's row
// group, then the footer. Each append therefore reads and writes the whole current file (O(file)
// disk I/O per episode, O(limit^2 / episode size) over a file's life). Measured (2-core shared
// VM, tests/data/tools/lerobot_write_tool --state-dim=1000 --frames=1000 --no-video, 650 KB
// episodes): save_episode() into a ~50 MB file takes ~0.68 s against ~0.55 s when every episode
// starts its own file, i.e. ~0.1-0.2 s per append at 50 MB, fsync included. Appending a video
// remuxes the current mp4 with the new episode (stream copy; also O(file) per episode).
//
// Crash safety: an episode is written completely or not at all, and the dataset is readable
// with all previously saved episodes whatever point of save_episode() the process dies at.
// Every file is published by writing a temporary, fsync and rename; info.json is written last
// and is the commit point (the reader trusts its totals and ignores episode-table rows beyond
// them). The order in save_episode() and why each intermediate state is valid:
//   1. the episode's own parquet and mp4s are written into <root>/.staging/ (no reader looks there);
//   2. data file: appending -> the combined file (old row groups, unchanged, then the new one)
//      replaces the current file by rename. The old metadata's row ranges all lie in the old
//      row groups, which keep their rows and order, so the old metadata stays true of the new
//      file; the extra trailing rows are not referenced until info.json commits. Starting a new
//      file -> a file no committed metadata names;
//   3. each camera: the same with the concatenated mp4 — the committed episodes' frames keep
//      their pts (the old file is the first input of the stream copy), the new ones follow;
//   4. tasks.parquet, the episode table and stats.json are rewritten (they list the new episode,
//      which readers ignore until info.json counts it);
//   5. info.json commits.
// The new metadata never points at missing rows or frames because it is only committed (5) after
// every file it names was renamed into place (2, 3). Before replacing a file, a hard link to its
// old content is kept in .staging/; if save_episode() throws before the commit, the old files are
// renamed back, files it created are removed and the metadata is rewritten for the old state,
// so the dataset and the writer are exactly as before the call and a retry cannot duplicate
// rows or frames. After a crash (no unwinding) the current data / video file may keep the
// uncommitted episode's rows / frames at its end and .staging/ may keep litter: our reader and
// validate ignore both; tools that glob data/*.parquet instead of following the episode table
// (LeRobot's hf_dataset loader) see the extra trailing rows — remove the last rows beyond
// total_frames, or re-record, before using such a dataset with them.
// import_episode() (conversions) copies the source files byte for byte, so each imported episode
// starts its own data file and video files (one episode per file, still valid v3.0).
// Thread-safety: one writer per dataset, one thread.
#pragma once

#include <filesystem>
#include <functional>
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
  // v3.0 packing limits (info.json keys of the same names; LeRobot's defaults). A file is closed
  // when its size plus the next episode's would reach the limit; an episode larger than the limit
  // gets a file of its own.
  double data_files_size_in_mb = 100;
  double video_files_size_in_mb = 200;
  // Testing only: called with the name of each step of save_episode() as it completes
  // ("data_staged", "data_published", "video_published:<camera>", "metadata_written" (before
  // info.json), "committed" (after info.json)). Throwing before "committed" aborts the save (the
  // rollback path); exiting the process simulates a crash at that point.
  std::function<void(const std::string& step)> test_step_hook;
  // JSON object stored in info.json under "fluxvla" (e.g. embodiment conventions of a
  // conversion); LeRobot ignores unknown keys. Empty: none.
  std::string extra_info_json;
};

// Parallel recording: a camera's episode video encoded outside the writer (a datagen worker).
struct EncodedVideo {
  std::filesystem::path mp4;  // exactly the episode's frames, encoded with the writer's video options and fps
  FeatureStats stats;         // camera_statistics() of the raw frames
};

// A camera's statistics exactly as save_episode() computes them from uint8 [N, H, W, 3] frames:
// per channel, values / 255, over LeRobot's evenly spaced frame sample; v3.0 adds quantiles.
FeatureStats camera_statistics(const Array& frames, FormatVersion version);

class LeRobotDatasetWriter {
 public:
  // `features`: the user features (not the five default ones). Numeric features of shape [1], [D]
  // or 2-D..5-D (stored as nested lists, HF datasets' Array2D..Array5D); "string" features of shape [1];
  // cameras with dtype "video" and shape [H, W, 3]. `root` must not exist or be empty. Throws InvalidArgument
  // naming the feature.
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
  // Writes the buffered episode; returns its episode_index. On failure (an exception) the dataset
  // files and the writer are left as they were before the call (the episode buffer is kept, so
  // the caller may retry or clear). Throws IoError / FormatError naming the file.
  int64_t save_episode();
  void clear_episode();

  // Parallel recording: add_frame() without the video cameras (every other feature and "task"
  // as usual), then save_episode_with_videos() with one EncodedVideo per video camera. The mp4s
  // are copied (v2.1) or appended by stream copy (v3.0), never re-encoded, so an episode written
  // this way from the same frames and encoder options is byte-identical to save_episode()'s.
  // Mixing add_frame() and add_frame_without_videos() in one episode is an InvalidArgument.
  void add_frame_without_videos(const Sample& frame);
  // Throws InvalidArgument naming a missing camera or an mp4 whose frame count differs from the
  // episode's; otherwise as save_episode() (same commit protocol and failure guarantees).
  int64_t save_episode_with_videos(const std::map<std::string, EncodedVideo>& videos);
  const LeRobotWriterOptions& options() const { return options_; }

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
  struct FileCursor {  // the file episodes are currently appended to
    int64_t chunk = 0;
    int64_t file = -1;      // < 0: none yet
    int64_t committed = 0;  // data: row groups of committed episodes; video: their frames
  };
  struct EpisodeFiles {  // where an episode's data and videos live (v3.0 chunk / file indices)
    int64_t data_chunk = 0, data_file = 0;
    std::map<std::string, std::pair<int64_t, int64_t>> videos;
  };
  class EpisodeSave;  // steps 1-3 of one save_episode() call: the episode's files (writer.cc)
  // Rewrites every metadata file, info.json last; `with_steps` calls the test hook before it.
  void write_metadata(bool with_steps = false);
  // v3.0: meta/episodes/chunk-000/file-000.parquet, one row per episode (nothing while empty).
  void write_episode_table(const std::filesystem::path& path) const;
  void step(const std::string& name) const;
  FileCursor next_file(const FileCursor& c) const;
  // Template fields of episode `ep`'s file paths (chunk / file or episode indices).
  std::map<std::string, int64_t> path_fields(int64_t episode) const;
  // Appends the episode to the in-memory dataset and writes the metadata (info.json last);
  // on failure restores the in-memory state and rethrows.
  void commit_episode(Episode episode, EpisodeFiles files, DatasetStats stats,
                      std::vector<std::string> tasks);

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
  bool frames_without_videos_ = false;  // the buffered episode came through add_frame_without_videos
  void add_frame_impl(const Sample& frame, bool with_videos);
  int64_t save_episode_impl(const std::map<std::string, EncodedVideo>* videos);
  // Dataset so far.
  std::vector<Episode> episodes_;
  std::vector<std::string> tasks_;
  std::vector<DatasetStats> episode_stats_;
  std::vector<EpisodeFiles> episode_files_;  // parallel to episodes_
  FileCursor data_cursor_;
  std::map<std::string, FileCursor> video_cursors_;
};

// Statistics of one feature over `rows` frames of `dim` float64 values each (row-major).
// `quantiles` adds q01 q10 q50 q90 q99. The result's shape is [dim].
FeatureStats compute_feature_stats(const std::vector<double>& values, int64_t rows, int64_t dim,
                                   bool quantiles);

}  // namespace fluxvla::data::lerobot

// LeRobotDataset: frame access into a LeRobot v2.1 / v3.0 dataset.
//
// frame(index) / frame(episode, frame) return a Sample with the requested features (all when
// `keys` is empty): numeric features as Arrays of their feature shape ([D] for vectors; 0-d for
// shape-[1] scalars such as `timestamp` and `index`), `task` (the episode's task string, from
// task_index), and video features as uint8 [H, W, 3] RGB frames decoded at
// from_timestamp + timestamp within `tolerance_s`. frames(episode, frame_indices) returns the
// same keys stacked along a new first axis ([N, ...]), decoding each camera with one seek.
//
// Memory: an LRU of `max_cached_episodes` decoded episodes (only the requested columns, only the
// row groups holding the episode) and of `max_open_videos` open decoders. By default every
// episode's numeric columns stay cached when the dataset has no image features (the size of
// the numeric data, never of its videos); with image features, 64 episodes.
// Checks on first use of an episode: the rows' `episode_index` / `frame_index` / `index` match
// the episode index, and consecutive timestamps differ by 1/fps within tolerance_s — errors name
// the episode and frame.
// Thread-safety: none (caches); use one LeRobotDataset per loader worker.
#pragma once

#include <cstdint>
#include <filesystem>
#include <list>
#include <map>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "fluxvla/core/sample.h"
#include "fluxvla/data/lerobot/episode_index.h"
#include "fluxvla/data/lerobot/info.h"
#include "fluxvla/data/lerobot/stats.h"
#include "fluxvla/io/video_decoder_cache.h"

namespace fluxvla::data::lerobot {

struct LeRobotDatasetOptions {
  double tolerance_s = 1e-4;  // LeRobot's default: timestamps and video frame lookup
  // Decoded episode tables kept (requested columns only). 0: every episode when the dataset has
  // no image (PNG-in-Parquet) features, whose tables are only numbers (a v3.0 file packs many
  // episodes into one row group, so each cache miss decodes that whole group again: with 100
  // shuffled episodes and 64 kept, training waited 93% on data), else 64.
  size_t max_cached_episodes = 0;
  size_t max_open_videos = 64;                  // open decoders kept (each holds a few decoded frames)
  bool check_timestamps = true;                 // 1/fps spacing inside each episode
  std::optional<std::string> expected_version;  // fail unless codebase_version equals it
};

class LeRobotDataset {
 public:
  // Loads the metadata (info, episode index, statistics). Throws IoError / FormatError.
  static std::unique_ptr<LeRobotDataset> open(const std::filesystem::path& root,
                                              LeRobotDatasetOptions options = {});

  const std::filesystem::path& root() const { return root_; }
  const DatasetInfo& info() const { return info_; }
  const EpisodeIndex& index() const { return index_; }
  const DatasetStats& stats() const { return stats_; }
  int64_t num_frames() const { return index_.num_frames(); }

  Sample frame(int64_t global_index, const std::vector<std::string>& keys = {});
  Sample frame(int64_t episode_index, int64_t frame_index, const std::vector<std::string>& keys);
  Sample frames(int64_t episode_index, std::span<const int64_t> frame_indices,
                const std::vector<std::string>& keys = {});

 private:
  struct EpisodeTable;
  LeRobotDataset() = default;
  const EpisodeTable& table(const Episode& episode, const std::vector<std::string>& columns);
  std::vector<std::string> resolve_keys(const std::vector<std::string>& keys) const;

  std::filesystem::path root_;
  LeRobotDatasetOptions options_;
  DatasetInfo info_;
  EpisodeIndex index_;
  DatasetStats stats_;
  std::list<std::pair<int64_t, std::shared_ptr<EpisodeTable>>> tables_;  // most recent first
  std::unique_ptr<io::VideoDecoderCache> videos_;
};

}  // namespace fluxvla::data::lerobot

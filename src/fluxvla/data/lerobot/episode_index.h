// EpisodeIndex: where every episode of a LeRobot dataset lives — its global frame range,
// length, tasks, data file and row offset, and per camera the video file and time offset.
//
// v2.1: meta/episodes.jsonl + meta/tasks.jsonl; one data file and one video per episode per
// camera (paths from the info.json templates), offsets 0.
// v3.0: meta/episodes/chunk-*/file-*.parquet (columns looked up by name) + meta/tasks.parquet;
// many episodes per data file (row offset = from_index - first index in that file) and per video
// file (from_timestamp per camera).
// Validation (FormatError naming the file and the line or episode): required fields, duplicate
// episodes, lengths, contiguous index ranges, totals against info.json.
// Memory: a few hundred bytes per episode; no frame data.
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "fluxvla/data/lerobot/info.h"

namespace fluxvla::data::lerobot {

struct CameraSegment {
  std::filesystem::path file;  // relative to the dataset root
  double from_timestamp_s = 0;
  double to_timestamp_s = 0;
};

struct Episode {
  int64_t episode_index = 0;
  int64_t length = 0;
  std::vector<std::string> tasks;
  int64_t from_index = 0;  // global frame range [from_index, to_index)
  int64_t to_index = 0;
  std::filesystem::path data_file;  // relative to the dataset root
  int64_t data_row_offset = 0;      // row of frame 0 within data_file
  std::map<std::string, CameraSegment> videos;
};

class EpisodeIndex {
 public:
  static EpisodeIndex load(const std::filesystem::path& root, const DatasetInfo& info);

  const std::vector<Episode>& episodes() const { return episodes_; }  // by episode_index
  // Throws InvalidArgument naming the index and the valid range.
  const Episode& episode(int64_t episode_index) const;
  // Episode containing global frame `index`; *frame_in_episode receives the frame offset.
  const Episode& episode_of_frame(int64_t index, int64_t* frame_in_episode) const;
  int64_t num_frames() const { return episodes_.empty() ? 0 : episodes_.back().to_index; }

  const std::vector<std::string>& tasks() const { return tasks_; }  // by task_index

 private:
  std::vector<Episode> episodes_;
  std::vector<std::string> tasks_;
};

}  // namespace fluxvla::data::lerobot

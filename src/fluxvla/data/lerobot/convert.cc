#include "fluxvla/data/lerobot/convert.h"

#include <fmt/format.h>

#include <map>
#include <set>

#include "fluxvla/core/error.h"
#include "fluxvla/data/lerobot/dataset.h"
#include "fluxvla/data/lerobot/writer.h"

namespace fluxvla::data::lerobot {
namespace fs = std::filesystem;
namespace {

// Exact statistics of every numeric feature of one episode, read from its data.
DatasetStats numeric_episode_stats(LeRobotDataset& dataset, const Episode& e, bool quantiles) {
  std::vector<std::string> numeric;
  for (const auto& f : dataset.info().features) {
    if (f.numeric_dtype()) numeric.push_back(f.key);
  }
  std::vector<int64_t> rows(e.length);
  for (int64_t i = 0; i < e.length; ++i) rows[i] = i;
  const Sample s = dataset.frames(e.episode_index, rows, numeric);
  DatasetStats stats;
  for (const auto& key : numeric) {
    const Array& a = s.array(key);
    const int64_t dim = a.numel() / e.length;
    std::vector<double> v(a.numel());
    for (int64_t k = 0; k < a.numel(); ++k) v[k] = a.value_as_double(k);
    stats[key] = compute_feature_stats(v, e.length, dim, quantiles);
  }
  return stats;
}

}  // namespace

void convert_dataset(const fs::path& src, const fs::path& dst, FormatVersion to) {
  const DatasetInfo info = DatasetInfo::load(src);
  if (info.version == to) {
    throw InvalidArgument(fmt::format("{} is already {}", src.string(), info.codebase_version));
  }
  const EpisodeIndex index = EpisodeIndex::load(src, info);
  std::map<int64_t, DatasetStats> per_episode;
  if (info.version == FormatVersion::kV21) {
    for (auto& [e, s] : load_episode_stats(src)) per_episode[e] = std::move(s);
  } else {
    // Packed files would have to be split (rows by range; videos re-encoded or cut at key
    // frames): not implemented, refused with the first shared file named.
    std::set<fs::path> seen;
    for (const Episode& e : index.episodes()) {
      if (e.data_row_offset != 0 || !seen.insert(e.data_file).second) {
        throw InvalidArgument(
            fmt::format("{}: episode {} shares data file {} with other episodes; converting packed v3.0 "
                        "files to v2.1 (splitting files) is not implemented",
                        src.string(), e.episode_index, e.data_file.string()));
      }
      for (const auto& [key, seg] : e.videos) {
        if (seg.from_timestamp_s != 0 || !seen.insert(seg.file).second) {
          throw InvalidArgument(
              fmt::format("{}: episode {} camera '{}' lives inside the concatenated video {}; splitting "
                          "videos is not implemented",
                          src.string(), e.episode_index, key, seg.file.string()));
        }
      }
    }
    // Per-episode statistics from the episode table's stats/ columns (cameras included) when
    // present; otherwise recomputed from the data (numeric features only). v2.1 has no quantiles.
    for (auto& [e, s] : load_episode_stats(src, info)) {
      for (auto& [key, f] : s) {
        for (const char* q : {"q01", "q10", "q50", "q90", "q99"}) f.values.erase(q);
      }
      if (!s.empty()) per_episode[e] = std::move(s);
    }
    auto ds = LeRobotDataset::open(src);
    for (const Episode& e : index.episodes()) {
      if (!per_episode.count(e.episode_index))
        per_episode[e.episode_index] = numeric_episode_stats(*ds, e, false);
    }
  }
  LeRobotWriterOptions options;
  options.version = to;
  options.fps = info.fps;
  options.robot_type = info.robot_type;
  options.chunks_size = info.chunks_size;
  auto writer = LeRobotDatasetWriter::create_for_import(dst, info.features, options);
  writer->import_tasks(index.tasks());
  for (const Episode& e : index.episodes()) {
    std::map<std::string, fs::path> videos;
    for (const auto& [key, seg] : e.videos) videos[key] = src / seg.file;
    writer->import_episode(src / e.data_file, videos, e.length, e.tasks, per_episode[e.episode_index]);
  }
}

DatasetStats recompute_stats(LeRobotDataset& dataset) {
  std::vector<DatasetStats> episodes;
  const bool quantiles = dataset.info().version == FormatVersion::kV30;
  for (const Episode& e : dataset.index().episodes())
    episodes.push_back(numeric_episode_stats(dataset, e, quantiles));
  return aggregate_stats(episodes);
}

}  // namespace fluxvla::data::lerobot

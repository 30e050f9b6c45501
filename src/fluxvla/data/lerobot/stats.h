// Dataset statistics as LeRobot stores them, per feature: min, max, mean, std (population),
// count, and in v3 the quantiles q01, q10, q50, q90, q99. Each statistic is a flat vector in the
// feature's element order; `shape` is the stored shape ([D] for vectors, [3, 1, 1] for images).
//
// v2.1: meta/episodes_stats.jsonl aggregated over episodes (LeRobot's rules): count-weighted
// mean; pooled variance sum c (s^2 + (m - M)^2) / sum c; elementwise min / max; summed count;
// quantiles (when present) as the count-weighted mean of per-episode quantiles, which is an
// approximation of the dataset quantile, not the exact value.
// v3.0: meta/stats.json as stored (already aggregated by the writer).
#pragma once

#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "fluxvla/core/array.h"
#include "fluxvla/data/lerobot/info.h"

namespace fluxvla::data::lerobot {

struct FeatureStats {
  Shape shape;
  std::map<std::string, std::vector<double>> values;  // "min", "max", "mean", "std", "count", "q01", ...

  bool has(const std::string& stat) const { return values.count(stat) != 0; }
  // Throws FormatError listing the statistics present.
  const std::vector<double>& get(const std::string& stat) const;
};

using DatasetStats = std::map<std::string, FeatureStats>;

// Loads the dataset's statistics (see above). Throws IoError / FormatError naming file and line.
DatasetStats load_stats(const std::filesystem::path& root, const DatasetInfo& info);

// v2.1 only: the per-episode statistics of meta/episodes_stats.jsonl, in file order.
std::vector<std::pair<int64_t, DatasetStats>> load_episode_stats(const std::filesystem::path& root);
// Either version: v2.1 as above; v3.0 from the `stats/<feature>/<stat>` columns of the episode
// tables (meta/episodes/chunk-*/file-*.parquet; flat or nested lists, the nesting giving the
// shape; null cells skipped), for the committed episodes only (episode_index < total_episodes).
// Episodes without any stats column have empty statistics. Throws FormatError naming file and
// column.
std::vector<std::pair<int64_t, DatasetStats>> load_episode_stats(const std::filesystem::path& root,
                                                                 const DatasetInfo& info);

// Aggregates per-episode statistics with the rules above. Features missing from some episodes
// are aggregated over the episodes that have them; mismatched sizes are a FormatError.
DatasetStats aggregate_stats(const std::vector<DatasetStats>& episodes);

}  // namespace fluxvla::data::lerobot

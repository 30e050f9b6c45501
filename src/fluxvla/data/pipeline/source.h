// SampleSource: the registry category "Dataset" — where raw (untransformed) samples come from
// (issue 5 "Sources, sharding, loader"). A source maps a sample index in [0, size(epoch)) to a
// Sample with the windowed keys of DESIGN.md section 5:
//   <key> [T, ...] and <key>_is_pad bool [T] for every windowed key (cameras uint8 [T, H, W, 3]),
//   action [H, D_a] and action_is_pad [H] when an action horizon is configured,
//   task, episode_index, frame_index, index, timestamp (the anchor frame's), and
//   source (the sample's normalization group).
//
// Types:
//   LeRobotDataset   one LeRobot v2.1 / v3.0 dataset (optionally a subset of its episodes).
//   ConcatDatasets   children one after the other. Statistics are per normalization group:
//                    children with the same `stats_group` share statistics (concatenated),
//                    different groups keep separate ones (grouped).
//   BalancedDatasets a virtual epoch of `epoch_length` samples drawn from the children with
//                    probabilities proportional to `weights` (reshuffled per epoch).
//
// Statistics (per normalization group, over every frame of the source's episodes, of its numeric
// keys: windowed non-camera keys, the action key and extra numeric keys):
//   compute_statistics(source) reads the data and returns exact statistics, quantiles included.
//     It keeps the values of those keys in memory as float32 (4 bytes x frames x dims; 5,000
//     episodes x 400 frames x 28 dims = 224 MB) because exact quantiles need them all.
//   metadata_statistics(source) combines the datasets' stored statistics instead (LeRobot's
//     count-weighted aggregation when a group spans several datasets; quantiles are then the
//     count-weighted mean of the datasets' quantiles, an approximation).
// Thread-safety: get() may be called concurrently with distinct `worker` ids; each worker id
// gets its own dataset readers (opened on first use), so one id must not be used by two threads
// at once. Worker 0 is for single-threaded callers; loaders take fresh ids from
// allocate_worker_id() and give them back with release_worker() (dropping their readers' caches).
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <tuple>
#include <vector>

#include "fluxvla/core/options.h"
#include "fluxvla/core/registry.h"
#include "fluxvla/core/sample.h"
#include "fluxvla/data/lerobot/dataset.h"
#include "fluxvla/data/pipeline/normalization.h"
#include "fluxvla/data/pipeline/windows.h"

namespace fluxvla::data {

struct SampleRequest {
  int64_t index = 0;  // in [0, size(epoch))
  int64_t epoch = 0;
  size_t worker = 0;  // see "Thread-safety" above
};

// A process-wide unique worker id (> 0).
size_t allocate_worker_id();

class StatisticsAccumulator;

class SampleSource {
 public:
  static constexpr std::string_view kRegistryCategory = "Dataset";

  virtual ~SampleSource() = default;
  virtual int64_t size() const = 0;
  virtual Sample get(const SampleRequest& request) = 0;
  // Drops the readers of `worker` (a later get() with it reopens them).
  virtual void release_worker(size_t worker) = 0;
  // Normalization groups this source yields, sorted.
  virtual std::vector<std::string> groups() const = 0;
  virtual double fps() const = 0;
  // Adds every frame's numeric values to `acc` (see compute_statistics).
  virtual void accumulate_statistics(StatisticsAccumulator* acc) = 0;
  // Appends (group, stored statistics) of every underlying dataset.
  virtual void collect_metadata_statistics(
      std::vector<std::pair<std::string, lerobot::DatasetStats>>* out) = 0;
};

// Values per (group, key), for exact statistics.
class StatisticsAccumulator {
 public:
  // `values`: rows x dim, row-major. The dim of a (group, key) must not change.
  void add(const std::string& group, const std::string& key, const Array& values, int64_t rows, int64_t dim);
  NormalizationStats finish() const;

 private:
  struct Column {
    int64_t dim = 0;
    int64_t rows = 0;
    std::vector<float> values;
  };
  std::map<std::pair<std::string, std::string>, Column> columns_;
};

NormalizationStats compute_statistics(SampleSource& source);
NormalizationStats metadata_statistics(SampleSource& source);

// Options of one LeRobot dataset source.
struct LeRobotSourceOptions {
  std::string root;
  std::map<std::string, std::vector<double>> delta_timestamps;  // windowed keys (seconds)
  int64_t action_horizon = 0;        // > 0: `action_key` window of H frames from t + anchor_offset
  int64_t action_anchor_offset = 0;  // 0: actions a_t .. a_{t+H-1}; 1: a_{t+1} .. a_{t+H}
  std::string action_key = "action";
  std::vector<std::string> keys;  // extra features read at the anchor frame, unwindowed
  std::vector<int64_t> episodes;  // subset (empty: all)
  std::string stats_group = "default";
  double tolerance_s = 1e-4;
  std::optional<std::string> expected_version;  // content version the dataset root must have
  int64_t max_cached_episodes = 0;

  template <class V>
  void visit(V& v) {
    v.required("root", &root, "Dataset root directory (holds meta/info.json).");
    v.field("delta_timestamps", &delta_timestamps,
            "Windowed keys: {key: [seconds relative to the anchor frame]}, LeRobot semantics (clamped at the "
            "episode's ends and marked in <key>_is_pad).");
    v.field("action_horizon", &action_horizon, "Action chunk length H (0: no action window).");
    v.field("action_anchor_offset", &action_anchor_offset,
            "First action frame relative to the anchor: 0 gives a_t..a_{t+H-1}, 1 gives a_{t+1}..a_{t+H}.");
    v.field("action_key", &action_key, "Feature holding actions.");
    v.field("keys", &keys, "Extra features read at the anchor frame only (no time axis).");
    v.field("episodes", &episodes, "Episode indices to use (empty: all), e.g. a held-out split.");
    v.field("stats_group", &stats_group,
            "Normalization group: sources with the same group share statistics; the group is the sample's "
            "`source`.");
    v.field("tolerance_s", &tolerance_s, "Timestamp tolerance (delta_timestamps and video frame lookup).");
    v.field("expected_version", &expected_version,
            "Fail at load time unless meta/info.json's codebase_version equals this.");
    v.field("max_cached_episodes", &max_cached_episodes,
            "Decoded episode tables kept per worker (0: every episode unless the dataset stores images in "
            "Parquet, then 64).");
  }
  void validate() const;
};

class LeRobotSource final : public SampleSource {
 public:
  using Options = LeRobotSourceOptions;
  explicit LeRobotSource(Options options);

  int64_t size() const override { return static_cast<int64_t>(anchors_.size()); }
  Sample get(const SampleRequest& request) override;
  void release_worker(size_t worker) override;
  std::vector<std::string> groups() const override { return {options_.stats_group}; }
  void accumulate_statistics(StatisticsAccumulator* acc) override;
  void collect_metadata_statistics(std::vector<std::pair<std::string, lerobot::DatasetStats>>* out) override;
  double fps() const override { return metadata_->info().fps; }
  const Options& options() const { return options_; }
  const lerobot::LeRobotDataset& dataset() const { return *metadata_; }
  // Numeric keys the samples carry (windowed keys and the action key, not cameras).
  std::vector<std::string> numeric_keys() const;

 private:
  std::shared_ptr<lerobot::LeRobotDataset> reader(size_t worker);
  std::unique_ptr<lerobot::LeRobotDataset> open_reader() const;

  Options options_;
  std::vector<WindowSpec> windows_;  // delta_timestamps and the action window
  // Anchors: (episode_index, frame) for every sample, in dataset order.
  std::vector<std::pair<int64_t, int64_t>> anchors_;
  std::unique_ptr<lerobot::LeRobotDataset> metadata_;  // for info / index / stats
  std::mutex readers_mutex_;
  std::map<size_t, std::shared_ptr<lerobot::LeRobotDataset>> readers_;  // by worker id
};

struct ConcatDatasetsOptions {
  std::vector<Component<SampleSource>> datasets;
  template <class V>
  void visit(V& v) {
    v.required("datasets", &datasets, "Child datasets, indexed one after the other.");
  }
};

class ConcatDatasets final : public SampleSource {
 public:
  using Options = ConcatDatasetsOptions;
  ConcatDatasets(Options options, const BuildContext& ctx);

  int64_t size() const override { return offsets_.back(); }
  Sample get(const SampleRequest& request) override;
  void release_worker(size_t worker) override;
  std::vector<std::string> groups() const override;
  void accumulate_statistics(StatisticsAccumulator* acc) override;
  void collect_metadata_statistics(std::vector<std::pair<std::string, lerobot::DatasetStats>>* out) override;
  double fps() const override;

 private:
  std::vector<std::unique_ptr<SampleSource>> children_;
  std::vector<int64_t> offsets_;  // children_[i] covers [offsets_[i], offsets_[i+1])
};

struct BalancedDatasetsOptions {
  std::vector<Component<SampleSource>> datasets;
  std::vector<double> weights;  // empty: equal
  int64_t epoch_length = 0;     // 0: the children's total size
  uint64_t seed = 0;
  template <class V>
  void visit(V& v) {
    v.required("datasets", &datasets, "Child datasets to balance.");
    v.field("weights", &weights, "Sampling weight per child (empty: equal weights).");
    v.field("epoch_length", &epoch_length, "Samples per virtual epoch (0: the children's total size).");
    v.field("seed", &seed, "Seed of the per-epoch draw.");
  }
  void validate() const;
};

// Sample i of epoch e: child c drawn with the weights, then the next unused position of a
// per-(epoch, child) permutation of c's samples (so within an epoch a child repeats only after
// all its samples were used). Deterministic in (seed, epoch, index).
class BalancedDatasets final : public SampleSource {
 public:
  using Options = BalancedDatasetsOptions;
  BalancedDatasets(Options options, const BuildContext& ctx);

  int64_t size() const override { return epoch_length_; }
  Sample get(const SampleRequest& request) override;
  void release_worker(size_t worker) override;
  std::vector<std::string> groups() const override;
  void accumulate_statistics(StatisticsAccumulator* acc) override;
  void collect_metadata_statistics(std::vector<std::pair<std::string, lerobot::DatasetStats>>* out) override;
  double fps() const override;
  // (child, child index) of a virtual sample.
  std::pair<size_t, int64_t> locate(int64_t epoch, int64_t index);

 private:
  struct EpochPlan {
    std::vector<uint32_t> child;  // per virtual index
    std::vector<int64_t> local;   // per virtual index
  };
  const EpochPlan& plan(int64_t epoch);

  Options options_;
  std::vector<std::unique_ptr<SampleSource>> children_;
  int64_t epoch_length_ = 0;
  std::mutex plan_mutex_;
  int64_t plan_epoch_ = -1;
  std::shared_ptr<const EpochPlan> plan_;
};

void register_sources(Registry& registry);

}  // namespace fluxvla::data

// The `data` section of an experiment config and what it builds (DESIGN.md section 4):
//
//   data:
//     dataset: {type: LeRobotDataset | ConcatDatasets | BalancedDatasets, ...}
//     stats_source: metadata | compute | compute_transformed | file   # normalization statistics
//     stats_path: ...                           # file: a stats.json written by a run / artifact
//     transforms: [{type: ..., ...}, ...]       # the ordered pipeline (training and inference)
//     collator: {type: DictCollator, ...}
//     loader: {batch_size: 8, num_workers: 2, ...}
//
// build_data_pipeline() opens the dataset, gets the statistics, builds the transforms (which
// may need the statistics) and the collator; the training runner adds a DataLoader for its
// rank, the inference side an OnlineAdapter. resolved() is the section with every default.
#pragma once

#include <memory>
#include <string>

#include "fluxvla/core/config_value.h"
#include "fluxvla/core/options.h"
#include "fluxvla/core/registry.h"
#include "fluxvla/data/pipeline/collator.h"
#include "fluxvla/data/pipeline/loader.h"
#include "fluxvla/data/pipeline/normalization.h"
#include "fluxvla/data/pipeline/online_adapter.h"
#include "fluxvla/data/pipeline/source.h"
#include "fluxvla/data/pipeline/transform.h"

namespace fluxvla::data {

enum class StatsSource { kMetadata, kCompute, kComputeTransformed, kFile };

}  // namespace fluxvla::data

namespace fluxvla {
template <>
struct EnumTraits<data::StatsSource> {
  static std::vector<std::pair<data::StatsSource, std::string_view>> names() {
    return {{data::StatsSource::kMetadata, "metadata"},
            {data::StatsSource::kCompute, "compute"},
            {data::StatsSource::kComputeTransformed, "compute_transformed"},
            {data::StatsSource::kFile, "file"}};
  }
};
}  // namespace fluxvla

namespace fluxvla::data {

struct DataOptions {
  Component<SampleSource> dataset;
  StatsSource stats_source = StatsSource::kMetadata;
  std::string stats_path;
  int64_t stats_max_samples = 0;
  ConfigValue transforms = ConfigValue::list({});
  Component<Collator> collator;
  LoaderOptions loader;
  template <class V>
  void visit(V& v) {
    v.required("dataset", &dataset, "Where samples come from ({type: LeRobotDataset, ...}).");
    v.field(
        "stats_source", &stats_source,
        "Normalization statistics: metadata (the datasets' stored stats), compute (exact, from the data), "
        "file (stats_path).");
    v.field("stats_path", &stats_path, "stats.json for stats_source: file.");
    v.field("stats_max_samples", &stats_max_samples,
            "compute_transformed: evenly spaced samples to visit (0: all).");
    v.field("transforms", &transforms, "Ordered transform list, the same at training and inference time.");
    v.required("collator", &collator, "Batches transformed samples ({type: DictCollator, ...}).");
    v.field("loader", &loader, "Batch size, worker threads, prefetching, shuffling and the data seed.");
  }
  void validate() const;
};

struct DataPipeline {
  DataOptions options;
  std::shared_ptr<SampleSource> source;
  std::shared_ptr<const NormalizationStats> stats;
  std::shared_ptr<const TransformPipeline> transforms;
  std::shared_ptr<const Collator> collator;
  ConfigValue resolved;  // the section with every option filled in

  std::unique_ptr<DataLoader> make_loader(int64_t rank = 0, int64_t world_size = 1,
                                          LoaderState start = {}) const;
};

// `section` is the config's `data` map at config path `path`.
DataPipeline build_data_pipeline(const Registry& registry, const ConfigValue& section,
                                 const std::string& path = "data");

// The inference side: windows of a LeRobotDataset source config (the action window excluded)
// and the same transforms with `stats` (the artifact's). Other source types: the windows of
// their first LeRobotDataset child.
std::unique_ptr<OnlineAdapter> build_online_adapter(const Registry& registry,
                                                    const ConfigValue& resolved_section,
                                                    std::shared_ptr<const NormalizationStats> stats,
                                                    double fps, const std::string& group = "default");

}  // namespace fluxvla::data

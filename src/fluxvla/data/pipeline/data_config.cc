#include "fluxvla/data/pipeline/data_config.h"

#include <fmt/format.h>

#include "fluxvla/core/error.h"

namespace fluxvla::data {

void DataOptions::validate() const {
  if (stats_source == StatsSource::kFile && stats_path.empty()) {
    throw ConfigError("stats_path: required when stats_source is 'file'");
  }
  if (stats_source != StatsSource::kFile && !stats_path.empty()) {
    throw ConfigError("stats_path: only read when stats_source is 'file'");
  }
  if (!transforms.is_list()) throw ConfigError("transforms: expected a list of transforms");
}

std::unique_ptr<DataLoader> DataPipeline::make_loader(int64_t rank, int64_t world_size,
                                                      LoaderState start) const {
  return std::make_unique<DataLoader>(source, transforms, collator, options.loader, rank, world_size, start);
}

DataPipeline build_data_pipeline(const Registry& registry, const ConfigValue& section,
                                 const std::string& path) {
  DataPipeline p;
  ParseContext ctx{&registry};
  p.options = parse_options<DataOptions>(section, path, ctx);
  p.source = registry.build(p.options.dataset);
  NormalizationStats stats;
  switch (p.options.stats_source) {
    case StatsSource::kMetadata:
      stats = with_context(path + ".stats_source: metadata", [&] { return metadata_statistics(*p.source); });
      break;
    case StatsSource::kCompute: stats = compute_statistics(*p.source); break;
    case StatsSource::kFile: stats = NormalizationStats::load(p.options.stats_path); break;
  }
  for (const std::string& group : p.source->groups()) {
    if (stats.keys(group).empty() && !stats.empty()) {
      throw ConfigError(
          fmt::format("{}: the statistics have no group '{}' that the dataset yields (groups: {})", path,
                      group, join(stats.groups())));
    }
  }
  p.stats = std::make_shared<const NormalizationStats>(std::move(stats));
  TransformEnv env{p.stats};
  p.transforms = std::make_shared<const TransformPipeline>(
      TransformPipeline::build(registry, p.options.transforms, path + ".transforms", env));
  p.collator = registry.build(p.options.collator);
  p.resolved = dump_options(p.options);
  p.resolved.set("transforms", p.transforms->resolved());
  return p;
}

namespace {

const ConfigValue* first_lerobot_source(const ConfigValue& dataset) {
  const ConfigValue* type = dataset.find("type");
  if (type != nullptr && type->is_string() && type->as_string() == "LeRobotDataset") return &dataset;
  if (const ConfigValue* children = dataset.find("datasets"); children != nullptr && children->is_list()) {
    for (const ConfigValue& c : children->as_list()) {
      if (const ConfigValue* found = first_lerobot_source(c)) return found;
    }
  }
  return nullptr;
}

}  // namespace

std::unique_ptr<OnlineAdapter> build_online_adapter(const Registry& registry,
                                                    const ConfigValue& resolved_section,
                                                    std::shared_ptr<const NormalizationStats> stats,
                                                    double fps, const std::string& group) {
  ParseContext ctx{&registry};
  const DataOptions options = parse_options<DataOptions>(resolved_section, "data", ctx);
  std::vector<WindowSpec> windows;
  if (const ConfigValue* src = first_lerobot_source(options.dataset.config)) {
    const LeRobotSourceOptions so = parse_options<LeRobotSourceOptions>(*src, "data.dataset", ctx, {"type"});
    windows = windows_from_delta_timestamps(so.delta_timestamps, fps, so.tolerance_s);
  }
  TransformEnv env{stats};
  auto pipeline = std::make_shared<const TransformPipeline>(
      TransformPipeline::build(registry, options.transforms, "data.transforms", env));
  return std::make_unique<OnlineAdapter>(std::move(windows), std::move(pipeline), fps, group,
                                         options.loader.seed);
}

}  // namespace fluxvla::data

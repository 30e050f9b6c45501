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
  if (stats_max_samples < 0) throw ConfigError("stats_max_samples: must be >= 0");
}

std::unique_ptr<DataLoader> DataPipeline::make_loader(int64_t rank, int64_t world_size,
                                                      LoaderState start) const {
  return std::make_unique<DataLoader>(source, transforms, collator, options.loader, rank, world_size, start);
}

namespace {

// Statistics of the keys the first Normalize transform names, over the samples as that transform
// receives them (the transforms before it applied in inference mode), rows whose `<key>_is_pad`
// is set excluded.
NormalizationStats transformed_statistics(const Registry& registry, const DataOptions& options,
                                          SampleSource& source, const std::string& path) {
  const ConfigValue::List& list = options.transforms.as_list();
  size_t normalize_at = list.size();
  std::vector<std::string> keys;
  for (size_t i = 0; i < list.size(); ++i) {
    const ConfigValue* type = list[i].find("type");
    if (type != nullptr && type->is_string() && type->as_string() == "Normalize") {
      normalize_at = i;
      if (const ConfigValue* modes = list[i].find("modes"); modes != nullptr && modes->is_map()) {
        for (const auto& [key, _] : modes->as_map()) keys.push_back(key);
      }
      break;
    }
  }
  if (normalize_at == list.size()) {
    throw ConfigError(path + ".stats_source: compute_transformed needs a Normalize transform in the list");
  }
  const TransformEnv env{std::make_shared<const NormalizationStats>()};
  const TransformPipeline prefix = TransformPipeline::build(
      registry,
      ConfigValue::list(ConfigValue::List(list.begin(), list.begin() + static_cast<long>(normalize_at))),
      path + ".transforms", env);
  const int64_t n = source.size();
  const int64_t visits = options.stats_max_samples > 0 ? std::min(n, options.stats_max_samples) : n;
  StatisticsAccumulator acc;
  for (int64_t v = 0; v < visits; ++v) {
    const int64_t index = visits == n ? v : v * n / visits;
    Sample s = source.get({index, 0, 0});
    prefix.apply(s, options.loader.seed, 0, index, /*training=*/false);
    for (const std::string& key : keys) {
      if (!s.contains(key)) continue;
      const Array a = s.array(key).to(DType::kFloat32);
      const int64_t dim = a.ndim() == 0 ? 1 : a.dim(-1);
      const int64_t rows = a.numel() / dim;
      const SampleValue* pad = s.find(key + "_is_pad");
      if (pad != nullptr && std::holds_alternative<Array>(*pad) && std::get<Array>(*pad).numel() == rows) {
        const Array mask = std::get<Array>(*pad).to(DType::kBool);
        std::vector<float> kept;
        const auto values = a.span<float>();
        for (int64_t r = 0; r < rows; ++r) {
          if (mask.span<bool>()[static_cast<size_t>(r)]) continue;
          kept.insert(kept.end(), values.begin() + r * dim, values.begin() + (r + 1) * dim);
        }
        const int64_t kept_rows = static_cast<int64_t>(kept.size()) / dim;
        if (kept_rows > 0)
          acc.add(sample_group(s), key, Array::from_vector(kept, {kept_rows, dim}), kept_rows, dim);
      } else {
        acc.add(sample_group(s), key, a, rows, dim);
      }
    }
  }
  return acc.finish();
}

}  // namespace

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
    case StatsSource::kComputeTransformed:
      stats = transformed_statistics(registry, p.options, *p.source, path);
      break;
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

// `fluxvla data preview|stats|bench CONFIG`: the sample pipeline of an experiment's `data`
// section, without a model (docs/data_pipeline.md).
#include <chrono>
#include <cstdio>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "commands.h"
#include "fluxvla/core/config_io.h"
#include "fluxvla/core/config_loader.h"
#include "fluxvla/core/error.h"
#include "fluxvla/data/pipeline/data_config.h"
#include "fluxvla/io/atomic_file_writer.h"
#include "modules.h"

namespace fluxvla::app {

namespace {

struct DataArgs {
  std::string config;
  std::vector<std::string> overrides;
};

void add_config_args(CLI::App* cmd, DataArgs* args) {
  cmd->add_option("config", args->config, "Experiment config file (YAML) with a `data` section")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--set", args->overrides, "Override a config value: path=value (repeatable).")->take_all();
}

data::DataPipeline open_pipeline(const DataArgs& args, const Registry& registry) {
  ConfigLoadOptions options;
  options.overrides = args.overrides;
  const ConfigValue root = load_config(args.config, options);
  const ConfigValue* section = root.find("data");
  if (section == nullptr) throw ConfigError(fmt::format("{}: no `data` section", args.config));
  return data::build_data_pipeline(registry, *section, "data");
}

// A sample as JSON: arrays as {dtype, shape, data (flat, row-major; omitted past max_elements)}.
nlohmann::json sample_json(const Sample& sample, int64_t max_elements) {
  nlohmann::json out = nlohmann::json::object();
  for (const auto& [key, value] : sample) {
    if (const auto* a = std::get_if<Array>(&value)) {
      nlohmann::json j = {{"dtype", dtype_name(a->dtype())}, {"shape", a->shape()}};
      if (a->numel() <= max_elements) {
        nlohmann::json data = nlohmann::json::array();
        for (int64_t i = 0; i < a->numel(); ++i) data.push_back(a->value_as_double(i));
        j["data"] = std::move(data);
      }
      out[key] = std::move(j);
    } else if (const auto* s = std::get_if<std::string>(&value)) {
      out[key] = *s;
    } else if (const auto* l = std::get_if<std::vector<std::string>>(&value)) {
      out[key] = *l;
    } else if (const auto* i = std::get_if<int64_t>(&value)) {
      out[key] = *i;
    } else if (const auto* d = std::get_if<double>(&value)) {
      out[key] = *d;
    } else if (const auto* b = std::get_if<bool>(&value)) {
      out[key] = *b;
    }
  }
  return out;
}

}  // namespace

void add_data_command(CLI::App* app) {
  auto* cmd = app->add_subcommand(
      "data", "The sample pipeline of an experiment: what the model sees (preview), statistics, throughput.");
  cmd->require_subcommand(1);

  struct PreviewArgs : DataArgs {
    std::vector<int64_t> indices = {0};
    bool inference = false;
    bool batch = false;
    bool json = false;
    int64_t max_elements = 100000;
  };
  auto preview_args = std::make_shared<PreviewArgs>();
  auto* preview = cmd->add_subcommand(
      "preview",
      "Print the raw sample (dataset + windows) and the transformed sample for --index, and with --batch\n"
      "the first batch of the loader: every key with its dtype and shape, strings in full.");
  add_config_args(preview, preview_args.get());
  preview->add_option("--index", preview_args->indices, "Sample indices to show (repeatable).")
      ->capture_default_str();
  preview->add_flag("--inference", preview_args->inference,
                    "Run the transforms in inference mode (no augmentation).");
  preview->add_flag("--batch", preview_args->batch, "Also print the first collated batch.");
  preview->add_flag(
      "--json", preview_args->json,
      "Print JSON instead: {samples: [{index, raw, transformed}], batch}, arrays with their values.");
  preview->add_option("--max-elements", preview_args->max_elements, "JSON: omit the values of larger arrays.")
      ->capture_default_str();
  preview->callback([preview_args] {
    Registry registry;
    register_all_modules(&registry);
    data::DataPipeline p = open_pipeline(*preview_args, registry);
    const bool json = preview_args->json;
    nlohmann::json doc = {
        {"size", p.source->size()}, {"fps", p.source->fps()}, {"samples", nlohmann::json::array()}};
    if (!json) {
      std::printf("dataset: %lld samples, fps %g, groups: %s\n", static_cast<long long>(p.source->size()),
                  p.source->fps(), join(p.source->groups()).c_str());
    }
    for (const int64_t index : preview_args->indices) {
      Sample s = p.source->get({index, 0, 0});
      const Sample raw = s;
      p.transforms->apply(s, p.options.loader.seed, 0, index, !preview_args->inference);
      if (json) {
        doc["samples"].push_back({{"index", index},
                                  {"raw", sample_json(raw, preview_args->max_elements)},
                                  {"transformed", sample_json(s, preview_args->max_elements)}});
        continue;
      }
      std::printf("\n-- sample %lld, raw --\n%s", static_cast<long long>(index), raw.describe().c_str());
      std::printf("-- sample %lld, after %zu transforms (%s) --\n%s", static_cast<long long>(index),
                  p.transforms->size(), preview_args->inference ? "inference" : "training",
                  s.describe().c_str());
    }
    if (preview_args->batch) {
      p.options.loader.num_workers = 0;
      auto loader = p.make_loader();
      const Sample b = loader->next();
      if (json) {
        doc["batch"] = sample_json(b, preview_args->max_elements);
      } else {
        std::printf("\n-- batch 0 of %lld per epoch --\n%s",
                    static_cast<long long>(loader->batches_per_epoch()), b.describe().c_str());
      }
    }
    if (json) std::printf("%s\n", doc.dump().c_str());
  });

  struct StatsArgs : DataArgs {
    std::string out;
  };
  auto stats_args = std::make_shared<StatsArgs>();
  auto* stats = cmd->add_subcommand(
      "stats",
      "Write the normalization statistics the config selects (data.stats_source) as stats.json\n"
      "(the file runs and artifacts carry; use --set data.stats_source=compute for exact ones).");
  add_config_args(stats, stats_args.get());
  stats->add_option("--out", stats_args->out, "Output stats.json")->required();
  stats->callback([stats_args] {
    Registry registry;
    register_all_modules(&registry);
    const data::DataPipeline p = open_pipeline(*stats_args, registry);
    p.stats->save(stats_args->out);
    for (const std::string& g : p.stats->groups()) {
      for (const std::string& k : p.stats->keys(g)) {
        const data::KeyStats& s = p.stats->get(g, k);
        std::printf("%s / %s: dim %lld, count %lld\n", g.c_str(), k.c_str(), static_cast<long long>(s.dim()),
                    static_cast<long long>(s.count));
      }
    }
    std::printf("wrote %s\n", stats_args->out.c_str());
  });

  struct BenchArgs : DataArgs {
    int64_t batches = 20;
    std::vector<int64_t> workers = {0, 1, 2};
    std::string json;
  };
  auto bench_args = std::make_shared<BenchArgs>();
  auto* bench = cmd->add_subcommand(
      "bench",
      "Samples per second of the loader (dataset reads, windows, transforms, collation) for each\n"
      "--workers count, after one warm-up batch.");
  add_config_args(bench, bench_args.get());
  bench->add_option("--batches", bench_args->batches, "Batches timed per worker count.")
      ->capture_default_str();
  bench->add_option("--workers", bench_args->workers, "Loader thread counts to time.")->capture_default_str();
  bench->add_option("--json", bench_args->json, "Write the results as JSON here.");
  bench->callback([bench_args] {
    Registry registry;
    register_all_modules(&registry);
    data::DataPipeline p = open_pipeline(*bench_args, registry);
    nlohmann::json results = nlohmann::json::array();
    for (const int64_t w : bench_args->workers) {
      p.options.loader.num_workers = w;
      auto loader = p.make_loader();
      loader->next();  // warm-up: opens readers and decoders
      const auto t0 = std::chrono::steady_clock::now();
      for (int64_t b = 0; b < bench_args->batches; ++b) loader->next();
      const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      const double rate = static_cast<double>(bench_args->batches * p.options.loader.batch_size) / s;
      std::printf("workers %lld: %.1f samples/s (%lld batches of %lld in %.3f s)\n",
                  static_cast<long long>(w), rate, static_cast<long long>(bench_args->batches),
                  static_cast<long long>(p.options.loader.batch_size), s);
      results.push_back({{"workers", w},
                         {"samples_per_s", rate},
                         {"seconds", s},
                         {"batches", bench_args->batches},
                         {"batch_size", p.options.loader.batch_size}});
    }
    if (!bench_args->json.empty()) {
      io::AtomicFileWriter out(bench_args->json);
      out.write(results.dump(2) + "\n");
      out.commit();
    }
  });
}

}  // namespace fluxvla::app

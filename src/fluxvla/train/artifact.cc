#include "fluxvla/train/artifact.h"

#include <unistd.h>

#include <fstream>
#include <sstream>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "fluxvla/core/config_io.h"
#include "fluxvla/core/error.h"
#include "fluxvla/io/atomic_file_writer.h"
#include "fluxvla/models/linear.h"
#include "fluxvla/models/weights.h"
#include "fluxvla/train/checkpoint_store.h"

namespace fluxvla::train {

namespace fs = std::filesystem;

namespace {

constexpr std::string_view kArtifactScheme = "artifact:";

void copy_into(const fs::path& from, const fs::path& to) {
  std::error_code ec;
  fs::create_directories(to.parent_path());
  if (fs::is_directory(from)) {
    fs::copy(from, to, fs::copy_options::recursive, ec);
  } else {
    fs::copy_file(from, to, ec);
  }
  if (ec) throw IoError(fmt::format("{} -> {}: copy failed: {}", from.string(), to.string(), ec.message()));
}

// Copies the files named by string options of every `tokenizer:` block into staging/tokenizer/<n>/
// and rewrites them to artifact: paths.
void bundle_tokenizers(ConfigValue* node, const fs::path& staging, int* counter) {
  if (node->is_map()) {
    for (auto& [key, value] : node->as_map()) {
      if (key == "tokenizer" && value.is_map()) {
        for (auto& [opt, v] : value.as_map()) {
          if (!v.is_string() || v.as_string().empty() || v.as_string().rfind(kArtifactScheme, 0) == 0)
            continue;
          const fs::path src = v.as_string();
          if (!fs::exists(src)) continue;
          const std::string rel = fmt::format("tokenizer/{}/{}", (*counter)++, src.filename().string());
          copy_into(src, staging / rel);
          v = ConfigValue::string(std::string(kArtifactScheme) + rel);
          (void)opt;
        }
      }
      bundle_tokenizers(&value, staging, counter);
    }
  } else if (node->is_list()) {
    for (auto& item : node->as_list()) bundle_tokenizers(&item, staging, counter);
  }
}

}  // namespace

void resolve_artifact_paths(ConfigValue* node, const fs::path& dir) {
  if (node->is_string()) {
    const std::string& s = node->as_string();
    if (s.rfind(kArtifactScheme, 0) == 0)
      *node = ConfigValue::string((dir / s.substr(kArtifactScheme.size())).string());
  } else if (node->is_map()) {
    for (auto& [_, v] : node->as_map()) resolve_artifact_paths(&v, dir);
  } else if (node->is_list()) {
    for (auto& v : node->as_list()) resolve_artifact_paths(&v, dir);
  }
}

fs::path export_artifact(const fs::path& run_dir, const std::optional<fs::path>& checkpoint,
                         const std::optional<fs::path>& out, bool keep_lora) {
  fs::path ck;
  if (checkpoint) {
    ck = *checkpoint;
  } else {
    const std::optional<fs::path> latest = CheckpointStore(run_dir / "checkpoints", 1000000).latest();
    if (!latest) throw InvalidArgument(fmt::format("{}: no complete checkpoint to export", run_dir.string()));
    ck = *latest;
  }
  for (const char* f : {"model.safetensors", "trainer_state.json"}) {
    if (!fs::is_regular_file(ck / f))
      throw FormatError(fmt::format("{}: not a checkpoint (no {})", ck.string(), f));
  }
  for (const char* f : {"config.resolved.yaml", "stats.json", "model_env.json"}) {
    if (!fs::is_regular_file(run_dir / f))
      throw FormatError(fmt::format("{}: not a run directory (no {})", run_dir.string(), f));
  }
  const fs::path dest = out ? *out : run_dir / "artifact";
  const fs::path staging =
      dest.parent_path() / fmt::format(".{}.tmp-{}", dest.filename().string(), ::getpid());
  fs::remove_all(staging);
  fs::create_directories(staging);
  try {
    copy_into(run_dir / "stats.json", staging / "stats.json");
    copy_into(run_dir / "model_env.json", staging / "model_env.json");
    ConfigValue config = load_yaml_file((run_dir / "config.resolved.yaml").string());
    // LoRA is merged on export: the artifact holds plain weights and a config without adapters,
    // so serving pays nothing for them (docs/models.md, "LoRA").
    nlohmann::json lora_merged;
    ConfigValue* lora = config.find("model") ? config.find("model")->find("lora") : nullptr;
    if (!keep_lora && lora != nullptr && lora->find("rank") && lora->find("rank")->as_int() > 0) {
      const int64_t rank = lora->find("rank")->as_int();
      const double alpha = lora->find("alpha") ? lora->find("alpha")->as_float() : 16.0;
      const models::StateDict merged = models::merge_lora_state_dict(
          models::read_state_dict(ck / "model.safetensors"), alpha / static_cast<double>(rank));
      models::write_state_dict_safetensors(merged, staging / "model.safetensors");
      lora_merged = {{"rank", rank}, {"alpha", alpha}};
      lora->set("rank", ConfigValue::integer(0));
    } else {
      copy_into(ck / "model.safetensors", staging / "model.safetensors");
    }
    int counter = 0;
    bundle_tokenizers(&config, staging, &counter);
    {
      io::AtomicFileWriter w(staging / "config.resolved.yaml");
      w.write(to_yaml(config));
      w.commit();
    }
    const nlohmann::json trainer_state =
        nlohmann::json::parse(io::read_whole_file(ck / "trainer_state.json"));
    const nlohmann::json env = nlohmann::json::parse(io::read_whole_file(run_dir / "model_env.json"));
    ArtifactManifest m;
    const ConfigValue* type = config.find("model") ? config.find("model")->find("type") : nullptr;
    m.model_type = type && type->is_string() ? type->as_string() : "";
    m.info = {{"checkpoint", ck.filename().string()},
              {"step", trainer_state.value("step", 0)},
              {"model_env", env},
              {"action_layout",
               {{"key", "action"},
                {"dim", env.value("action_dim", 0)},
                {"horizon", env.value("action_horizon", 0)}}},
              {"state_layout",
               {{"key", "observation.state"},
                {"dim", env.value("state_dim", 0)},
                {"history", env.value("state_history", 0)}}},
              {"normalization", "data.transforms in config.resolved.yaml; statistics in stats.json"}};
    if (!lora_merged.is_null()) m.info["lora_merged"] = lora_merged;
    write_manifest(staging, m);
    for (const auto& e : fs::recursive_directory_iterator(staging)) {
      if (e.is_regular_file()) fsync_path(e.path());
    }
    fs::remove_all(dest);
    fs::rename(staging, dest);
    fsync_path(dest.parent_path());
  } catch (...) {
    std::error_code ec;
    fs::remove_all(staging, ec);
    throw;
  }
  return dest;
}

Policy load_policy(const Registry& registry, const fs::path& dir) {
  Policy p;
  p.dir = dir;
  p.manifest = verify_artifact(dir);
  p.config = load_yaml_file((dir / "config.resolved.yaml").string());
  resolve_artifact_paths(&p.config, dir);
  p.env = models::ModelEnv::from_json(nlohmann::json::parse(io::read_whole_file(dir / "model_env.json")),
                                      (dir / "model_env.json").string());
  p.stats =
      std::make_shared<const data::NormalizationStats>(data::NormalizationStats::load(dir / "stats.json"));
  const ConfigValue* model = p.config.find("model");
  if (model == nullptr)
    throw FormatError(fmt::format("{}: config.resolved.yaml has no `model` section", dir.string()));
  p.model = registry.build<models::VLA>(*model, "model", p.env);
  models::load_weights(*p.model, dir / "model.safetensors");
  p.model->eval();
  return p;
}

}  // namespace fluxvla::train

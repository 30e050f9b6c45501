// The self-contained policy artifact (DESIGN.md section 7):
//   artifact/{manifest.json, model.safetensors, config.resolved.yaml, stats.json, model_env.json,
//             tokenizer/<n>/...}
// export_artifact() copies a checkpoint's weights and the run's resolved config, statistics and
// model dimensions, copies every file a tokenizer option names (any string option of a
// `tokenizer:` block that is an existing path) into tokenizer/<n>/ and rewrites the option to
// "artifact:tokenizer/<n>/<name>", then writes manifest.json with SHA-256 hashes. The folder
// is built under a temporary name and renamed into place.
// load_policy() verifies the manifest (a tampered or incomplete artifact is a FormatError naming
// the file), resolves "artifact:" paths against the artifact folder, and rebuilds the model from
// the artifact alone: no run directory, config file or pretrained weights are read.
#pragma once

#include <filesystem>
#include <memory>

#include "fluxvla/core/config_value.h"
#include "fluxvla/core/registry.h"
#include "fluxvla/data/pipeline/normalization.h"
#include "fluxvla/models/vla.h"
#include "fluxvla/train/artifact_manifest.h"

namespace fluxvla::train {

// `checkpoint`: a checkpoint folder of the run (default: checkpoints/latest). Returns the
// artifact folder (`out`, default run_dir/artifact), replacing an existing one.
// LoRA (model.lora.rank > 0): by default the adapters are merged into the weights
// (models::merge_lora_state_dict) and the artifact's config gets lora.rank 0, so the artifact is a
// plain model; manifest info "lora_merged" records {rank, alpha}. keep_lora = true copies the
// adapter weights and config unchanged (to continue fine-tuning the adapters).
std::filesystem::path export_artifact(const std::filesystem::path& run_dir,
                                      const std::optional<std::filesystem::path>& checkpoint = std::nullopt,
                                      const std::optional<std::filesystem::path>& out = std::nullopt,
                                      bool keep_lora = false);

struct Policy {
  std::shared_ptr<models::VLA> model;  // in eval mode, weights loaded strictly
  models::ModelEnv env;
  ConfigValue config;  // resolved experiment config, artifact: paths resolved
  std::shared_ptr<const data::NormalizationStats> stats;
  ArtifactManifest manifest;
  std::filesystem::path dir;
};

Policy load_policy(const Registry& registry, const std::filesystem::path& artifact_dir);

// Replaces "artifact:<rel>" strings in `config` by (dir / rel) (recursively).
void resolve_artifact_paths(ConfigValue* config, const std::filesystem::path& dir);

}  // namespace fluxvla::train

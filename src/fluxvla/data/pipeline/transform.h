// Transform: the registry category of sample transforms, and TransformPipeline, the ordered
// list a config declares (DESIGN.md section 5; issue 5 "Transforms").
//
// A transform edits one Sample in place. The same pipeline runs at training time (on dataset
// samples) and at inference time (on live observations through the OnlineAdapter), so the model
// sees identical inputs for identical observations. Random augmentation runs only when
// `ctx.training` is true; at inference the deterministic counterpart runs (e.g. RandomCrop ->
// center crop) or nothing.
//
// Randomness: the pipeline gives transform k of sample (seed, epoch, index) the stream
// Rng(seed).fork(epoch).fork(index).fork(k), so augmentation is reproducible whatever the
// thread count or order, and adding a transform does not change the others' draws.
//
// invert() maps model outputs (the predicted `action`, normalized) back to robot space. The
// pipeline calls it in reverse order; `raw` is the observation as it entered the pipeline (the
// unnormalized state that DeltaActions adds back). Most transforms do nothing there.
//
// Construction: registry.build<Transform>(config, path, env). Thread-safety: apply() and
// invert() are const and safe to call concurrently (loader threads share one pipeline).
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <tuple>
#include <vector>

#include "fluxvla/core/config_value.h"
#include "fluxvla/core/registry.h"
#include "fluxvla/core/rng.h"
#include "fluxvla/core/sample.h"
#include "fluxvla/data/pipeline/normalization.h"

namespace fluxvla::data {

class Tokenizer;

struct TransformContext {
  Rng rng;
  bool training = true;
};

// Run-time inputs every transform may use, fixed before the pipeline is built.
struct TransformEnv {
  std::shared_ptr<const NormalizationStats> stats;  // may be empty when no transform needs it
};

class Transform {
 public:
  static constexpr std::string_view kRegistryCategory = "Transform";
  using BuildArgs = std::tuple<const TransformEnv&>;

  virtual ~Transform() = default;
  virtual void apply(Sample& sample, TransformContext& ctx) const = 0;
  virtual void invert(Sample& output, const Sample& raw) const {
    (void)output;
    (void)raw;
  }
  // The tokenizer a transform holds (Tokenize), for the model's vocabulary size; else null.
  virtual const Tokenizer* tokenizer() const { return nullptr; }
};

// The normalization group of a sample: its `source`, or "default".
std::string sample_group(const Sample& sample);

class TransformPipeline {
 public:
  TransformPipeline() = default;
  // `list` is a YAML list of {type: ..., options} blocks at config path `path`.
  static TransformPipeline build(const Registry& registry, const ConfigValue& list, const std::string& path,
                                 const TransformEnv& env);

  // Errors are prefixed with "<path>[k] (<type>)" so a failing transform names itself.
  void apply(Sample& sample, uint64_t seed, int64_t epoch, int64_t index, bool training) const;
  void invert(Sample& output, const Sample& raw) const;

  size_t size() const { return transforms_.size(); }
  // The resolved list (every option filled in), for the run's resolved config.
  const ConfigValue& resolved() const { return resolved_; }
  const Transform& at(size_t i) const { return *transforms_.at(i); }
  // The first transform's tokenizer (see Transform::tokenizer), or null.
  const Tokenizer* tokenizer() const;

 private:
  std::vector<std::shared_ptr<const Transform>> transforms_;
  std::vector<std::string> names_;  // "<path>[k] (<type>)"
  ConfigValue resolved_ = ConfigValue::list({});
};

}  // namespace fluxvla::data

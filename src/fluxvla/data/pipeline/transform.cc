#include "fluxvla/data/pipeline/transform.h"

#include <fmt/format.h>

#include "fluxvla/core/error.h"

namespace fluxvla::data {

std::string sample_group(const Sample& sample) {
  const SampleValue* v = sample.find("source");
  if (v != nullptr) {
    if (const auto* s = std::get_if<std::string>(v)) return *s;
  }
  return "default";
}

TransformPipeline TransformPipeline::build(const Registry& registry, const ConfigValue& list,
                                           const std::string& path, const TransformEnv& env) {
  TransformPipeline p;
  if (list.is_null()) return p;
  if (!list.is_list()) throw ConfigError(fmt::format("{}: expected a list of transforms", path));
  ConfigValue::List resolved;
  for (size_t k = 0; k < list.size(); ++k) {
    const std::string item_path = fmt::format("{}[{}]", path, k);
    const ConfigValue& item = list.as_list()[k];
    ConfigValue r = registry.resolve(Transform::kRegistryCategory, item, item_path);
    p.transforms_.push_back(registry.build<Transform>(r, item_path, env));
    p.names_.push_back(fmt::format("{} ({})", item_path, r.find("type")->as_string()));
    resolved.push_back(std::move(r));
  }
  p.resolved_ = ConfigValue::list(std::move(resolved));
  return p;
}

void TransformPipeline::apply(Sample& sample, uint64_t seed, int64_t epoch, int64_t index,
                              bool training) const {
  const Rng sample_rng = Rng(seed).fork(static_cast<uint64_t>(epoch)).fork(static_cast<uint64_t>(index));
  for (size_t k = 0; k < transforms_.size(); ++k) {
    TransformContext ctx{sample_rng.fork(k), training};
    try {
      transforms_[k]->apply(sample, ctx);
    } catch (Error& e) {
      e.add_context(names_[k]);
      throw;
    }
  }
}

const Tokenizer* TransformPipeline::tokenizer() const {
  for (const auto& t : transforms_) {
    if (const Tokenizer* tok = t->tokenizer()) return tok;
  }
  return nullptr;
}

void TransformPipeline::invert(Sample& output, const Sample& raw) const {
  for (size_t k = transforms_.size(); k-- > 0;) {
    try {
      transforms_[k]->invert(output, raw);
    } catch (Error& e) {
      e.add_context(names_[k] + " (inverse)");
      throw;
    }
  }
}

}  // namespace fluxvla::data

#include "fluxvla/models/vla.h"

#include <dlfcn.h>

#include <cmath>
#include <set>

#include <fmt/format.h>

#include "fluxvla/core/error.h"
#include "fluxvla/core/text.h"
#include "fluxvla/models/encoders.h"
#include "fluxvla/models/policies/autoregressive_policy.h"
#include "fluxvla/models/policies/flow_matching_policy.h"
#include "fluxvla/models/policies/mlp_policy.h"
#include "fluxvla/models/policies/pi0_policy.h"
#include "fluxvla/models/tensor_convert.h"

namespace fluxvla::models {

const torch::Tensor& Batch::at(const std::string& key) const {
  auto it = tensors.find(key);
  if (it == tensors.end()) {
    std::vector<std::string> names;
    for (const auto& [k, _] : tensors) names.push_back(k);
    throw InvalidArgument(
        fmt::format("batch has no tensor '{}'{} (tensors: {})", key, did_you_mean(key, names), join(names)));
  }
  return it->second;
}

void PredictOptions::validate(std::string_view model) const {
  if (denoising_steps < 0) {
    throw InvalidArgument(fmt::format("{}: denoising_steps = {}: must be >= 0 (0 = the model's default)",
                                      model, denoising_steps));
  }
  if (prefix_length < 0) {
    throw InvalidArgument(fmt::format("{}: prefix_length = {}: must be >= 0", model, prefix_length));
  }
  if (!(max_guidance_weight > 0) || !std::isfinite(max_guidance_weight)) {
    throw InvalidArgument(
        fmt::format("{}: max_guidance_weight = {}: must be finite and > 0", model, max_guidance_weight));
  }
}

Batch batch_from_sample(const Sample& sample) {
  Batch b;
  for (const auto& [key, value] : sample) {
    if (const auto* a = std::get_if<Array>(&value)) {
      b.tensors.emplace(key, tensor_from_array(*a));
      if (a->ndim() > 0) b.size = a->dim(0);
    } else if (const auto* l = std::get_if<std::vector<std::string>>(&value)) {
      b.strings.emplace(key, *l);
    }
  }
  return b;
}

nlohmann::ordered_json ModelEnv::to_json() const {
  return {{"action_dim", action_dim},
          {"action_horizon", action_horizon},
          {"state_dim", state_dim},
          {"state_history", state_history},
          {"cameras", cameras},
          {"camera_frames", camera_frames},
          {"image_height", image_height},
          {"image_width", image_width},
          {"max_prompt_length", max_prompt_length},
          {"vocab_size", vocab_size}};
}

ModelEnv ModelEnv::from_json(const nlohmann::json& j, const std::string& where) {
  ModelEnv e;
  try {
    e.action_dim = j.at("action_dim").get<int64_t>();
    e.action_horizon = j.at("action_horizon").get<int64_t>();
    e.state_dim = j.at("state_dim").get<int64_t>();
    e.state_history = j.at("state_history").get<int64_t>();
    e.cameras = j.at("cameras").get<std::vector<std::string>>();
    e.camera_frames = j.at("camera_frames").get<int64_t>();
    e.image_height = j.at("image_height").get<int64_t>();
    e.image_width = j.at("image_width").get<int64_t>();
    e.max_prompt_length = j.at("max_prompt_length").get<int64_t>();
    e.vocab_size = j.at("vocab_size").get<int64_t>();
  } catch (const nlohmann::json::exception& ex) {
    throw FormatError(fmt::format("{}: model environment: {}", where, ex.what()));
  }
  return e;
}

ModelEnv model_env_from_batch(const Sample& batch, int64_t vocab_size) {
  ModelEnv e;
  auto shape_of = [&](const std::string& key, size_t rank) -> const Shape& {
    const Array& a = batch.array(key);
    if (a.ndim() != rank) {
      throw InvalidArgument(fmt::format("batch '{}' is {}; a model expects rank {} (batch axis included)",
                                        key, a.describe(), rank));
    }
    return a.shape();
  };
  const Shape& action = shape_of("action", 3);
  e.action_horizon = action[1];
  e.action_dim = action[2];
  if (batch.contains("observation.state")) {
    const Shape& s = shape_of("observation.state", 3);
    e.state_history = s[1];
    e.state_dim = s[2];
  }
  for (const std::string& key : batch.keys()) {
    if (key.rfind("observation.images.", 0) != 0 || key.size() < 7 ||
        key.compare(key.size() - 7, 7, "_is_pad") == 0) {
      continue;
    }
    const Shape& s = shape_of(key, 5);
    if (s[2] != 3)
      throw InvalidArgument(fmt::format("batch '{}': expected [B, T, 3, H, W] (after NormalizeImages)", key));
    if (!e.cameras.empty() && (s[1] != e.camera_frames || s[3] != e.image_height || s[4] != e.image_width)) {
      throw InvalidArgument(
          fmt::format("batch '{}': cameras must share [T, 3, H, W]; resize them to one size", key));
    }
    e.cameras.push_back(key);
    e.camera_frames = s[1];
    e.image_height = s[3];
    e.image_width = s[4];
  }
  if (batch.contains("lang.tokens")) {
    e.max_prompt_length = shape_of("lang.tokens", 2)[1];
    e.vocab_size = vocab_size;
  }
  return e;
}

std::vector<ParameterGroup> VLA::parameter_groups(double weight_decay) {
  ParameterGroup decay{{}, {}, weight_decay}, no_decay{{}, {}, 0.0};
  for (const auto& item : named_parameters(/*recurse=*/true)) {
    if (!item.value().requires_grad()) continue;
    const std::string& name = item.key();
    const bool is_embedding = name.find("embed") != std::string::npos;
    ParameterGroup& g = (item.value().dim() <= 1 || is_embedding) ? no_decay : decay;
    g.names.push_back(name);
    g.params.push_back(item.value());
  }
  std::vector<ParameterGroup> out;
  if (!decay.params.empty()) out.push_back(std::move(decay));
  if (!no_decay.params.empty()) out.push_back(std::move(no_decay));
  return out;
}

void VLA::freeze(const std::vector<std::string>& modules) {
  const std::vector<std::string> allowed = freezable_modules();
  for (const std::string& m : modules) {
    if (std::find(allowed.begin(), allowed.end(), m) == allowed.end()) {
      throw ConfigError(fmt::format("freeze: '{}' is not a freezable module{} (freezable: {})", m,
                                    did_you_mean(m, allowed), allowed.empty() ? "none" : join(allowed)));
    }
    const auto modules_by_name = named_modules("", /*include_self=*/false);
    const auto* child = modules_by_name.find(m);
    if (child == nullptr) throw ConfigError(fmt::format("freeze: the model has no submodule '{}'", m));
    for (auto& p : (*child)->parameters()) p.set_requires_grad(false);
  }
}

torch::Tensor weighted_sample_mean(const torch::Tensor& per_sample, const Batch& batch) {
  if (batch.has("weight")) {
    const torch::Tensor w = batch.at("weight").to(per_sample.scalar_type()).reshape({-1});
    if (w.size(0) != per_sample.size(0)) {
      throw InvalidArgument(
          fmt::format("batch 'weight' has {} entries for {} samples", w.size(0), per_sample.size(0)));
    }
    return (per_sample * w).mean();
  }
  return per_sample.mean();
}

torch::Tensor masked_action_mean(const torch::Tensor& elementwise, const Batch& batch) {
  torch::Tensor mask = torch::ones_like(elementwise);
  if (batch.has("action_is_pad")) {
    mask = mask * (~batch.at("action_is_pad").to(torch::kBool)).to(elementwise.scalar_type()).unsqueeze(-1);
  }
  if (batch.has("action_dim_mask")) {
    mask = mask * batch.at("action_dim_mask").to(elementwise.scalar_type()).unsqueeze(1);
  }
  const torch::Tensor count = mask.sum({1, 2}).clamp_min(1.0);
  return (elementwise * mask).sum({1, 2}) / count;
}

bool set_compute_threads(int threads) {
  torch::set_num_threads(threads);
  using SetThreads = void (*)(int);
  auto* openblas = reinterpret_cast<SetThreads>(::dlsym(RTLD_DEFAULT, "openblas_set_num_threads"));
  if (openblas != nullptr) openblas(threads);
  return openblas != nullptr;
}

void register_models(Registry& registry) {
  registry.declare_category<VLA>(
      "Vision-language-action policies: forward(batch) -> loss, predict_action(batch) -> [B, H, D_a].",
      "models");
  register_encoders(registry);
  register_autoregressive_policy(registry);
  register_flow_matching_policy(registry);
  register_mlp_policy(registry);
  register_pi0_policy(registry);
}

}  // namespace fluxvla::models

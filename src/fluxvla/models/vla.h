// VLA: the model layer's external contract (DESIGN.md section 6). Every policy family — MLP
// regression, VLM + flow head, VLM + action expert, autoregressive action tokens — implements
// it; the training runner, the evaluators and the inference runner only see this.
//
//   forward(batch)                 -> {loss: scalar (differentiable), metrics: named doubles}
//   predict_action(batch, options) -> [B, H, D_a] float32, in the normalized (model) space
//
// Batch: the collated Sample of the data layer, wrapped zero-copy (batch_from_sample). Keys
// follow DESIGN.md section 5 (`observation.state` [B, T, D_s], `observation.images.<cam>`
// [B, T, 3, H, W], `action` [B, H, D_a], `action_is_pad` [B, H], `lang.tokens` / `lang.mask`
// [B, L], `weight` [B] ...). A per-sample `weight`, when present, scales that sample's loss
// (reward / advantage weighting without touching the runner): loss = mean_b(w_b * l_b).
// ModelEnv: the dimensions a model is built for, read from the data (a first batch) by the
// runner and stored in the artifact, so the artifact alone rebuilds the model.
// Thread-safety: a VLA is a torch::nn::Module; one thread trains or predicts at a time.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <map>
#include <string>
#include <string_view>
#include <tuple>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "fluxvla/core/options.h"
#include "fluxvla/core/registry.h"
#include "fluxvla/core/sample.h"

namespace fluxvla::models {

struct Batch {
  std::map<std::string, torch::Tensor> tensors;
  std::map<std::string, std::vector<std::string>> strings;
  int64_t size = 0;

  bool has(const std::string& key) const { return tensors.count(key) != 0; }
  // Throws InvalidArgument naming the key and listing the batch's tensors.
  const torch::Tensor& at(const std::string& key) const;
};

// Zero-copy for arrays (the tensors keep the Sample's bytes alive); string lists copied.
Batch batch_from_sample(const Sample& batch);

// How predict_action uses the previous chunk (Real-Time Chunking, DESIGN.md section 8).
enum class RtcMode {
  kNone,            // ignore prefix_actions: an independent chunk
  kPrefix,          // inpainting: positions < prefix_length are fixed to prefix_actions (flow
                    // families: held at the clean time through every step; autoregressive:
                    // the first prefix_length * D_a tokens are forced)
  kGuidanceDirect,  // test-time guidance toward prefix_actions, error fed back directly
  kGuidanceVjp,     // test-time guidance through the denoiser's vector-Jacobian product (pi0 RTC)
};
// Per-position guidance weights over the chunk (flow_matching.h guidance_weights): 1 on the
// prefix, then decaying to 0 at 2 * prefix_length (exp: exp(-3 frac); linear: 1 - frac; ones:
// 1 up to there), 0 after. zeros: no guidance at all (equals kNone; a control for studies).
enum class GuidanceSchedule { kExp, kLinear, kOnes, kZeros };

// Inference-time options of predict_action. Families honour what applies to them:
// MlpPolicy (deterministic regression) ignores every field; AutoregressivePolicy uses rtc_mode
// none / prefix and refuses the guidance modes; the flow families (FlowMatchingPolicy, Pi0Policy)
// use all of them. validate() is called by every family that reads the options.
struct PredictOptions {
  // Euler steps of the flow sampler; 0 = the model's configured num_steps. >= 0.
  int64_t denoising_steps = 0;
  // Seed of the initial noise of the flow sampler: the same seed, batch and options give the
  // same chunk bit for bit (CPU). Any value.
  uint64_t noise_seed = 0;
  RtcMode rtc_mode = RtcMode::kNone;
  // The previous chunk, aligned so that row i is the action planned for this chunk's step i,
  // in the normalized (model) space: [B, H', D_a] float with H' >= prefix_length (kPrefix) or
  // H' >= H (guidance modes, which weight every position). Undefined when rtc_mode is kNone.
  torch::Tensor prefix_actions;
  // d: how many leading positions of this chunk are already committed (the inference delay in
  // control steps). >= 0; values above H are clamped to H; 0 with kPrefix = no inpainting.
  int64_t prefix_length = 0;
  GuidanceSchedule schedule = GuidanceSchedule::kExp;
  // Upper clip of the guidance gain (1 - tau) / tau * ... at each step (pi0 RTC's beta). > 0.
  double max_guidance_weight = 5.0;

  // Throws InvalidArgument naming `model` and the field for values outside the ranges above.
  // (Shape checks of prefix_actions need the batch and happen where the chunk is sampled.)
  void validate(std::string_view model) const;
};

// What predict_action honours of PredictOptions' RTC fields (the runtime refuses a route a
// policy cannot honour at construction instead of having it silently dropped).
struct RtcSupport {
  bool prefix = false;            // RtcMode::kPrefix
  bool guidance = false;          // kGuidanceDirect and kGuidanceVjp
  int64_t trained_max_delay = 0;  // training-time RTC: delays drawn in [0, D) (0: trained without)
};

struct ForwardOutput {
  torch::Tensor loss;
  std::vector<std::pair<std::string, double>> metrics;
};

struct ModelEnv {
  int64_t action_dim = 0;
  int64_t action_horizon = 0;
  int64_t state_dim = 0;
  int64_t state_history = 0;  // T_obs of observation.state (0: no state)
  std::vector<std::string> cameras;
  int64_t camera_frames = 0;
  int64_t image_height = 0;
  int64_t image_width = 0;
  int64_t max_prompt_length = 0;  // L of lang.tokens (0: no prompt)
  int64_t vocab_size = 0;

  nlohmann::ordered_json to_json() const;
  static ModelEnv from_json(const nlohmann::json& j, const std::string& where);
};

// Dimensions from a collated batch (see the key list above); vocab_size comes from the
// tokenizer. Throws InvalidArgument naming a key with an unexpected rank.
ModelEnv model_env_from_batch(const Sample& batch, int64_t vocab_size);

struct ParameterGroup {
  std::vector<std::string> names;
  std::vector<torch::Tensor> params;
  double weight_decay = 0;
};

class VLA : public torch::nn::Module {
 public:
  static constexpr std::string_view kRegistryCategory = "VLA";
  using BuildArgs = std::tuple<const ModelEnv&>;

  virtual ForwardOutput forward(const Batch& batch) = 0;
  virtual torch::Tensor predict_action(const Batch& batch, const PredictOptions& options) = 0;
  // Default: no RTC (MlpPolicy).
  virtual RtcSupport rtc_support() const { return {}; }

  // Trainable parameters in two groups: decayed (weights of linear / conv layers) and not
  // decayed (1-D parameters: norm weights, biases; and embeddings). Families may override.
  virtual std::vector<ParameterGroup> parameter_groups(double weight_decay);
  // Submodules the model lets users freeze (`model.freeze: [vision]`), and the units a sharded
  // data-parallel wrapper would wrap (informational until FSDP exists).
  virtual std::vector<std::string> freezable_modules() const { return {}; }
  virtual std::vector<std::string> wrap_units() const { return {}; }
  // Sets requires_grad = false on the named submodules' parameters; throws ConfigError naming
  // an unknown module and listing freezable_modules().
  void freeze(const std::vector<std::string>& modules);
};

// loss = mean_b(w_b * per_sample[b]) with w = batch["weight"] when present, else ones.
torch::Tensor weighted_sample_mean(const torch::Tensor& per_sample, const Batch& batch);

// Mean over the valid (not padded) positions of each sample of `elementwise` [B, H, D]:
// positions with action_is_pad [B, H] and dimensions with action_dim_mask [B, D] == false
// are excluded. Returns [B].
torch::Tensor masked_action_mean(const torch::Tensor& elementwise, const Batch& batch);

// torch intra-op threads AND the OpenBLAS pool libtorch's matmuls run on: torch::set_num_threads
// alone leaves OpenBLAS's own threads spinning (sched_yield) beside the training thread, which
// halved training throughput on 2 cores (docs/train.md). Returns whether OpenBLAS was found.
bool set_compute_threads(int threads);

void register_models(Registry& registry);

}  // namespace fluxvla::models

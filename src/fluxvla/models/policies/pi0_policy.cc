#include "fluxvla/models/policies/pi0_policy.h"

#include <fmt/format.h>

#include "fluxvla/core/check.h"
#include "fluxvla/core/error.h"
#include "fluxvla/models/action_expert.h"
#include "fluxvla/models/encoders.h"
#include "fluxvla/models/flow_matching.h"
#include "fluxvla/models/linear.h"
#include "fluxvla/models/time_embedding.h"
#include "fluxvla/models/vision.h"
#include "fluxvla/models/vla.h"

namespace fluxvla::models {

namespace {

enum class Pi0Variant { kPi0, kPi05 };

}  // namespace
}  // namespace fluxvla::models

namespace fluxvla {
template <>
struct EnumTraits<models::Pi0Variant> {
  static std::vector<std::pair<models::Pi0Variant, std::string_view>> names() {
    return {{models::Pi0Variant::kPi0, "pi0"}, {models::Pi0Variant::kPi05, "pi05"}};
  }
};
}  // namespace fluxvla

namespace fluxvla::models {
namespace {

constexpr const char* kDefaultVision = "{type: SiglipVision, patch_size: 4, width: 32, depth: 1, heads: 2}";

struct Pi0PolicyOptions {
  Pi0Variant variant = Pi0Variant::kPi0;
  std::string decoder_family = "gemma";
  int64_t width = 64;
  int64_t depth = 2;
  int64_t heads = 4;
  int64_t kv_heads = 1;
  int64_t head_dim = 16;
  int64_t intermediate_size = 128;
  int64_t expert_width = 32;
  int64_t expert_intermediate_size = 64;
  Component<VisionEncoder> vision{parse_yaml(kDefaultVision), ""};
  FlowOptions flow;
  std::vector<std::string> freeze;
  LoraOptions lora;

  template <class V>
  void visit(V& v) {
    v.field("variant", &variant,
            "pi0: a state token in the suffix, time mixed into each action token by an MLP; pi05: no "
            "state token (give the state in the prompt: PromptTemplate style task_state), time through "
            "adaptive RMSNorm (adaRMS) in every expert layer.");
    v.field("decoder_family", &decoder_family, "VLM and expert layer convention: gemma | llama | qwen2.");
    v.field("width", &width, "VLM hidden size (image and language tokens).");
    v.field("depth", &depth, "Layers of the VLM and of the action expert (shared attention per layer).");
    v.field("heads", &heads, "Attention heads of both (queries).");
    v.field("kv_heads", &kv_heads, "Key / value heads of both (1: multi-query, as Gemma 2B).");
    v.field("head_dim", &head_dim, "Head size of both (the experts' keys must share one space).");
    v.field("intermediate_size", &intermediate_size, "VLM gated-MLP size.");
    v.field("expert_width", &expert_width, "Action-expert hidden size.");
    v.field("expert_intermediate_size", &expert_intermediate_size, "Action-expert gated-MLP size.");
    v.field("vision", &vision,
            "Camera encoder shared by all cameras and frames (a VisionEncoder; pi0: SigLIP, "
            "SiglipVision); its tokens go through `projector` to the VLM width.");
    flow.visit_fields(v, /*with_convention=*/false);
    v.field("freeze", &freeze,
            "Submodules to freeze: vision, projector, transformer.vlm, transformer.expert, and the "
            "suffix projections.");
    v.field("lora", &lora, "LoRA adapters on linear layers (merged into the weights on artifact export).");
  }
  void validate() const {
    decoder_family_option(decoder_family);
    for (const auto& [name, value] : {std::pair{"width", width},
                                      {"depth", depth},
                                      {"heads", heads},
                                      {"kv_heads", kv_heads},
                                      {"head_dim", head_dim},
                                      {"intermediate_size", intermediate_size},
                                      {"expert_width", expert_width},
                                      {"expert_intermediate_size", expert_intermediate_size}}) {
      if (value < 1) throw ConfigError(fmt::format("{}: {} must be >= 1", name, value));
    }
    if (heads % kv_heads != 0)
      throw ConfigError(fmt::format("heads {} must be a multiple of kv_heads {}", heads, kv_heads));
    flow.validate();
  }
};

class Pi0Policy final : public VLA {
 public:
  using Options = Pi0PolicyOptions;
  Pi0Policy(Options o, const BuildContext& ctx, const ModelEnv& env) : o_(std::move(o)), env_(env) {
    o_.flow.convention = FlowConvention::kPi0;
    if (env_.action_dim <= 0 || env_.action_horizon <= 0)
      throw ConfigError("Pi0Policy needs an action chunk (data: action_horizon > 0)");
    const bool pi05 = o_.variant == Pi0Variant::kPi05;
    const bool has_prompt = env_.max_prompt_length > 0;
    if (has_prompt && env_.vocab_size <= 0)
      throw ConfigError("Pi0Policy: the prompt needs a tokenizer vocabulary size");
    if (env_.cameras.empty() && !has_prompt)
      throw ConfigError(
          "Pi0Policy: the prefix needs cameras or a prompt (lang.tokens); the batch has neither");
    const int64_t w = o_.width, we = o_.expert_width;
    if (!env_.cameras.empty()) {
      vision_ = build_slot(*this, "vision", ctx, o_.vision, kDefaultVision,
                           ImageGeometry{env_.image_height, env_.image_width, 3});
      projector_ = register_module("projector", Linear(vision_->width(), w));
    }
    DecoderModelOptions dm;
    dm.vocab_size = has_prompt ? env_.vocab_size : 1;
    dm.num_layers = o_.depth;
    dm.layer.hidden_size = w;
    dm.layer.intermediate_size = o_.intermediate_size;
    dm.layer.num_heads = o_.heads;
    dm.layer.num_kv_heads = o_.kv_heads;
    dm.layer.head_dim = o_.head_dim;
    dm.apply_family(decoder_family_option(o_.decoder_family));
    ActionExpertOptions eo{we, o_.expert_intermediate_size, pi05 ? we : 0};
    transformer_ = register_module("transformer", MixtureTransformer(dm, eo));
    if (!has_prompt) transformer_->vlm->embed_tokens->weight.set_requires_grad(false);  // never used
    if (!pi05 && env_.state_dim > 0) {
      state_proj_ = register_module("state_proj",
                                    Linear(env_.state_dim * std::max<int64_t>(1, env_.state_history), we));
    }
    action_in_proj_ = register_module("action_in_proj", Linear(env_.action_dim, we));
    if (pi05) {
      time_mlp_in_ = register_module("time_mlp_in", Linear(we, we));
      time_mlp_out_ = register_module("time_mlp_out", Linear(we, we));
    } else {
      action_time_mlp_in_ = register_module("action_time_mlp_in", Linear(2 * we, we));
      action_time_mlp_out_ = register_module("action_time_mlp_out", Linear(we, we));
    }
    action_out_proj_ = register_module("action_out_proj", Linear(we, env_.action_dim));
    // Suffix blocks: [state: 1] [first action: 1, other actions: 0].
    std::vector<int64_t> starts;
    if (state_proj_) starts.push_back(1);
    starts.push_back(1);
    for (int64_t i = 1; i < env_.action_horizon; ++i) starts.push_back(0);
    suffix_block_starts_ = torch::tensor(starts, torch::kLong);
    freeze(o_.freeze);
    apply_lora(*this, o_.lora);
  }

  RtcSupport rtc_support() const override {
    return {.prefix = true, .guidance = true, .trained_max_delay = o_.flow.rtc_max_delay};
  }

  std::vector<std::string> freezable_modules() const override {
    std::vector<std::string> out;
    for (const auto& c : named_children()) {
      if (c.key() == "transformer") {
        out.push_back("transformer.vlm");
        out.push_back("transformer.expert");
      } else {
        out.push_back(c.key());
      }
    }
    return out;
  }
  std::vector<std::string> wrap_units() const override {
    return {"vision.tower.encoder.layers.*", "transformer.vlm.layers.*", "transformer.expert.layers.*"};
  }

  ForwardOutput forward(const Batch& batch) override {
    const torch::Tensor a = batch.at("action").to(torch::kFloat32);
    if (a.dim() != 3 || a.size(1) != env_.action_horizon || a.size(2) != env_.action_dim) {
      throw InvalidArgument(fmt::format("Pi0Policy: batch 'action' is [{}], built for [B, {}, {}]",
                                        fmt::join(a.sizes(), ", "), env_.action_horizon, env_.action_dim));
    }
    const auto [prefix, valid] = embed_prefix(batch);
    KVCache cache = transformer_->encode_prefix(prefix, valid);
    const SuffixAttention attention = transformer_->suffix_attention(valid, suffix_block_starts_);
    const FlowTrainingSample sample = flow_training_sample(a, o_.flow);
    return flow_matching_loss(velocity(batch, sample.x, sample.t, attention, cache), sample, batch);
  }

  torch::Tensor predict_action(const Batch& batch, const PredictOptions& options) override {
    torch::NoGradGuard no_grad;
    const auto [prefix, valid] = embed_prefix(batch);
    // Once per call; every denoising step reads them: the prefix's keys / values, the suffix mask
    // and positions, and the state token (it does not depend on the noisy actions).
    KVCache cache = transformer_->encode_prefix(prefix, valid);
    const SuffixAttention attention = transformer_->suffix_attention(valid, suffix_block_starts_);
    const torch::Tensor state = state_token(batch);
    const VelocityFn v = [&](const torch::Tensor& x, const torch::Tensor& t) {
      return velocity(x, t, state, attention, cache);
    };
    return flow_sample_actions(v, prefix.size(0), env_.action_horizon, env_.action_dim, o_.flow.num_steps,
                               FlowConvention::kPi0, options, "Pi0Policy");
  }

 private:
  // Image tokens (all cameras and frames through one SigLIP tower) then language tokens.
  std::pair<torch::Tensor, torch::Tensor> embed_prefix(const Batch& batch) {
    std::vector<torch::Tensor> tokens, valid;
    for (const std::string& cam : env_.cameras) {
      const torch::Tensor img = batch.at(cam).to(torch::kFloat32);  // [B, T, 3, H, W]
      const int64_t b = img.size(0);
      const torch::Tensor f = projector_(vision_->forward(img.flatten(0, 1)));  // [B*T, N, W]
      tokens.push_back(f.reshape({b, -1, o_.width}));
      valid.push_back(torch::ones({b, tokens.back().size(1)}, torch::kBool));
    }
    if (env_.max_prompt_length > 0) {
      const torch::Tensor ids = batch.at("lang.tokens").to(torch::kLong);
      tokens.push_back(transformer_->vlm->embed(ids));
      valid.push_back(batch.has("lang.mask") ? batch.at("lang.mask").to(torch::kBool)
                                             : torch::ones(ids.sizes(), torch::kBool));
    }
    return {torch::cat(tokens, 1), torch::cat(valid, 1)};
  }

  // pi0's state token [B, D_exp] (undefined for pi05 or without state).
  torch::Tensor state_token(const Batch& batch) {
    if (!state_proj_) return {};
    return state_proj_(batch.at("observation.state").to(torch::kFloat32).flatten(1));
  }

  torch::Tensor velocity(const Batch& batch, const torch::Tensor& x, const torch::Tensor& t,
                         const SuffixAttention& attention, KVCache& cache) {
    return velocity(x, t, state_token(batch), attention, cache);
  }

  // Velocity [B, H, D_a] of noisy actions x [B, H, D_a] at times t [B, H]; `state` from
  // state_token().
  torch::Tensor velocity(const torch::Tensor& x, const torch::Tensor& t, const torch::Tensor& state,
                         const SuffixAttention& attention, KVCache& cache) {
    const int64_t b = x.size(0), h = x.size(1), we = o_.expert_width;
    const torch::Tensor te =
        sinusoidal_embedding(t.reshape({-1}), SinusoidalEmbeddingOptions::pi0(we)).view({b, h, we});
    const torch::Tensor actions = action_in_proj_(x);
    torch::Tensor suffix, cond;
    if (time_mlp_in_) {
      cond = torch::silu(time_mlp_out_(torch::silu(time_mlp_in_(te))));
      suffix = actions;
    } else {
      suffix = action_time_mlp_out_(torch::silu(action_time_mlp_in_(torch::cat({actions, te}, -1))));
    }
    if (state.defined()) suffix = torch::cat({state.unsqueeze(1), suffix}, 1);
    const torch::Tensor out = transformer_->decode_suffix(suffix, cond, attention, cache);
    return action_out_proj_(out.narrow(1, out.size(1) - h, h));
  }

  Options o_;
  ModelEnv env_;
  std::shared_ptr<VisionEncoder> vision_;
  Linear projector_{nullptr};
  MixtureTransformer transformer_{nullptr};
  Linear state_proj_{nullptr}, action_in_proj_{nullptr}, action_out_proj_{nullptr};
  Linear time_mlp_in_{nullptr}, time_mlp_out_{nullptr}, action_time_mlp_in_{nullptr},
      action_time_mlp_out_{nullptr};
  torch::Tensor suffix_block_starts_;
};

}  // namespace

void register_pi0_policy(Registry& registry) {
  registry.add<VLA, Pi0Policy>(
      "Pi0Policy",
      "VLM + action expert (pi0 / pi0.5): SigLIP + Gemma-style prefix cached once, an action expert "
      "that attends to it; flow matching (clean at t=0), RTC, adaRMS time conditioning for pi05.");
}

}  // namespace fluxvla::models

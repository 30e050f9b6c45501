#include "fluxvla/models/policies/flow_matching_policy.h"

#include <cmath>

#include <fmt/format.h>

#include "fluxvla/core/error.h"
#include "fluxvla/models/encoders.h"
#include "fluxvla/models/flow_matching.h"
#include "fluxvla/models/linear.h"
#include "fluxvla/models/norm.h"
#include "fluxvla/models/policies/flow_head.h"
#include "fluxvla/models/time_embedding.h"
#include "fluxvla/models/vla.h"

namespace fluxvla::models {

namespace {

enum class TimeConditioning { kAdd, kAdaLN };

}  // namespace
}  // namespace fluxvla::models

namespace fluxvla {
template <>
struct EnumTraits<models::TimeConditioning> {
  static std::vector<std::pair<models::TimeConditioning, std::string_view>> names() {
    return {{models::TimeConditioning::kAdd, "add"}, {models::TimeConditioning::kAdaLN, "adaln"}};
  }
};
}  // namespace fluxvla

namespace fluxvla::models {
namespace {

constexpr const char* kDefaultVision = "{type: ConvEncoder, channels: [16, 32], pooling: mean}";
constexpr const char* kDefaultLanguage = "{type: TokenEmbedding}";
constexpr const char* kDefaultHead = "{type: CrossAttentionFlowHead}";

struct FlowMatchingPolicyOptions {
  int64_t width = 64;
  Component<VisionEncoder> vision{parse_yaml(kDefaultVision), ""};
  Component<TextEncoder> language{parse_yaml(kDefaultLanguage), ""};
  Component<FlowHead> head{parse_yaml(kDefaultHead), ""};
  std::vector<std::string> embodiments;
  FlowOptions flow;
  std::vector<std::string> freeze;
  LoraOptions lora;
  template <class V>
  void visit(V& v) {
    v.field("width", &width, "Token width of context and flow head.");
    v.field("vision", &vision,
            "Camera encoder, one per camera (a VisionEncoder: ConvEncoder, SiglipVision, ResNetVision); "
            "each frame's tokens are projected to `width` (camera_proj) and join the context.");
    v.field("language", &language,
            "Prompt encoder (a TextEncoder: TokenEmbedding, TransformerTextEncoder); its tokens, padding "
            "masked, join the context (projected by text_proj when its width differs).");
    v.field("head", &head,
            "The flow head (a FlowHead: CrossAttentionFlowHead, MlpFlowHead) predicting the velocity of "
            "the noisy chunk from the context tokens.");
    v.field("embodiments", &embodiments,
            "Two or more: per-embodiment state encoder, action encoder and velocity decoder (GR00T's "
            "category-specific layers), selected by each sample's `source` (its stats_group); empty: "
            "shared.");
    flow.visit_fields(v);
    v.field("freeze", &freeze,
            "Submodules to freeze: cameras, camera_proj, state_proj, language, text_proj, head.");
    v.field("lora", &lora, "LoRA adapters on linear layers (merged into the weights on artifact export).");
  }
  void validate() const {
    if (width < 1) throw ConfigError(fmt::format("width: {} must be >= 1", width));
    flow.validate();
    for (size_t i = 0; i < embodiments.size(); ++i) {
      for (size_t j = 0; j < i; ++j) {
        if (embodiments[i] == embodiments[j])
          throw ConfigError(fmt::format("embodiments: '{}' is listed twice", embodiments[i]));
      }
    }
  }
};

// A Linear, or a CategoryLinear with one weight set per embodiment (two or more), registered on
// `owner` under one name either way (so `state_proj.weight` names the layer in both cases).
struct EmbodimentLinear {
  Linear shared{nullptr};
  CategoryLinear per_embodiment{nullptr};

  void create(torch::nn::Module& owner, const std::string& name, int64_t embodiments, int64_t in,
              int64_t out) {
    if (embodiments > 1) {
      per_embodiment = owner.register_module(name, CategoryLinear(embodiments, in, out));
    } else {
      shared = owner.register_module(name, Linear(in, out));
    }
  }
  explicit operator bool() const { return static_cast<bool>(shared) || static_cast<bool>(per_embodiment); }
  // x [B, ..., in]; embodiment [B] int64 (unused when shared).
  torch::Tensor operator()(const torch::Tensor& x, const torch::Tensor& embodiment) {
    return shared ? shared->forward(x) : per_embodiment->forward(x, embodiment);
  }
};

// Multi-head attention of queries x [B, Lq, W] over keys / values y [B, Lk, W]; key_mask [B, Lk]
// (true = attend) or undefined.
class CrossAttentionImpl : public torch::nn::Module {
 public:
  CrossAttentionImpl(int64_t width, int64_t heads) : heads_(heads) {
    q = register_module("q_proj", Linear(width, width));
    k = register_module("k_proj", Linear(width, width));
    v = register_module("v_proj", Linear(width, width));
    o = register_module("out_proj", Linear(width, width));
  }
  torch::Tensor forward(const torch::Tensor& x, const torch::Tensor& y, const torch::Tensor& key_mask) {
    const int64_t b = x.size(0), lq = x.size(1), lk = y.size(1), w = x.size(2), hd = w / heads_;
    auto split = [&](const torch::Tensor& t, int64_t l) {
      return t.view({b, l, heads_, hd}).transpose(1, 2);
    };
    const torch::Tensor qh = split(q->forward(x), lq), kh = split(k->forward(y), lk),
                        vh = split(v->forward(y), lk);
    torch::Tensor scores = torch::matmul(qh, kh.transpose(-2, -1)) / std::sqrt(static_cast<double>(hd));
    if (key_mask.defined()) {
      scores = scores.masked_fill(~key_mask.view({b, 1, 1, lk}), -1e9);
    }
    const torch::Tensor out =
        torch::matmul(torch::softmax(scores, -1), vh).transpose(1, 2).reshape({b, lq, w});
    return o->forward(out);
  }
  Linear q{nullptr}, k{nullptr}, v{nullptr}, o{nullptr};

 private:
  int64_t heads_;
};
TORCH_MODULE(CrossAttention);

// Pre-norm block: self-attention, cross-attention to the context, MLP. With adaptive
// conditioning (TimeConditioning::kAdaLN) each norm is an adaptive LayerNorm of the per-token time
// embedding and each residual branch is gated (adaLN-Zero: zero-initialized, so a block starts as
// the identity).
class FlowBlockImpl : public torch::nn::Module {
 public:
  FlowBlockImpl(int64_t width, int64_t heads, bool adaptive) {
    for (int k = 0; k < 3; ++k) {
      const std::string name = fmt::format("norm{}", k + 1);
      if (adaptive) {
        AdaptiveNormOptions o;
        o.dim = width;
        o.cond_dim = width;
        o.norm = NormKind::kLayerNorm;
        o.eps = 1e-5;
        o.with_gate = true;
        o.cond_activation = Activation::kSilu;
        adaptive_norms_.push_back(register_module(name, AdaptiveNorm(o)));
      } else {
        norms_.push_back(register_module(name, torch::nn::LayerNorm(torch::nn::LayerNormOptions({width}))));
      }
    }
    self_attn = register_module("self_attn", CrossAttention(width, heads));
    cross_attn = register_module("cross_attn", CrossAttention(width, heads));
    fc1 = register_module("fc1", Linear(width, 4 * width));
    fc2 = register_module("fc2", Linear(4 * width, width));
  }
  // x [B, H, W]; cond [B, H, W] (adaptive) or undefined; ctx [B, N, W], ctx_mask [B, N].
  torch::Tensor forward(torch::Tensor x, const torch::Tensor& cond, const torch::Tensor& ctx,
                        const torch::Tensor& ctx_mask) {
    auto branch = [&](size_t k, const std::function<torch::Tensor(const torch::Tensor&)>& f) {
      if (adaptive_norms_.empty()) return x + f(norms_[k]->forward(x));
      const AdaptiveNormOutput n = adaptive_norms_[k]->forward(x, cond);
      return x + n.gate * f(n.x);
    };
    x = branch(0, [&](const torch::Tensor& n) { return self_attn->forward(n, n, {}); });
    x = branch(1, [&](const torch::Tensor& n) { return cross_attn->forward(n, ctx, ctx_mask); });
    return branch(2, [&](const torch::Tensor& n) { return fc2->forward(torch::gelu(fc1->forward(n))); });
  }
  CrossAttention self_attn{nullptr}, cross_attn{nullptr};
  Linear fc1{nullptr}, fc2{nullptr};

 private:
  std::vector<torch::nn::LayerNorm> norms_;
  std::vector<AdaptiveNorm> adaptive_norms_;
};
TORCH_MODULE(FlowBlock);

struct CrossAttentionFlowHeadOptions {
  int64_t depth = 2;
  int64_t heads = 4;
  TimeConditioning time_conditioning = TimeConditioning::kAdd;
  template <class V>
  void visit(V& v) {
    v.field("depth", &depth, "Blocks (self-attention, cross-attention to the context, MLP).");
    v.field("heads", &heads, "Attention heads (the policy width must be a multiple).");
    v.field("time_conditioning", &time_conditioning,
            "add: the time embedding is added to the action tokens; adaln: every block's norms are "
            "modulated by it (adaptive LayerNorm with zero-initialized scale / shift / gate, GR00T's DiT).");
  }
  void validate() const {
    if (depth < 1 || heads < 1)
      throw ConfigError(fmt::format("depth {} and heads {} must be >= 1", depth, heads));
  }
};

// Noisy chunk tokens (+ position; + time embedding, or adaLN on it) -> blocks -> velocity.
class CrossAttentionFlowHead final : public FlowHead {
 public:
  using Options = CrossAttentionFlowHeadOptions;
  CrossAttentionFlowHead(Options o, const FlowHeadGeometry& g)
      : width_(g.context_width), adaptive_(o.time_conditioning == TimeConditioning::kAdaLN) {
    const int64_t width = g.context_width;
    if (width < 1 || width % o.heads != 0) {
      throw ConfigError(
          fmt::format("heads: the context width {} must be a multiple of heads {}", width, o.heads));
    }
    action_in.create(*this, "action_in", g.embodiments, g.action_dim, width);
    action_position = register_parameter("action_position", torch::randn({g.horizon, width}) * 0.02);
    time_mlp1 = register_module("time_mlp1", Linear(width, width));
    time_mlp2 = register_module("time_mlp2", Linear(width, width));
    blocks = register_module("blocks", torch::nn::ModuleList());
    for (int64_t k = 0; k < o.depth; ++k) blocks->push_back(FlowBlock(width, o.heads, adaptive_));
    if (adaptive_) {
      AdaptiveNormOptions n;
      n.dim = width;
      n.cond_dim = width;
      n.norm = NormKind::kLayerNorm;
      n.eps = 1e-5;
      n.cond_activation = Activation::kSilu;
      final_adaptive_norm = register_module("final_norm", AdaptiveNorm(n));
    } else {
      final_norm = register_module("final_norm", torch::nn::LayerNorm(torch::nn::LayerNormOptions({width})));
    }
    velocity_out.create(*this, "velocity_out", g.embodiments, width, g.action_dim);
  }
  torch::Tensor velocity(const torch::Tensor& x, const torch::Tensor& t, const torch::Tensor& ctx,
                         const torch::Tensor& ctx_mask, const torch::Tensor& embodiment) override {
    const int64_t b = x.size(0), h = x.size(1);
    const torch::Tensor te =
        sinusoidal_embedding(t.reshape({-1}), SinusoidalEmbeddingOptions::pi0(width_)).view({b, h, width_});
    const torch::Tensor time = time_mlp2->forward(torch::silu(time_mlp1->forward(te)));  // [B, H, W]
    torch::Tensor z = action_in(x, embodiment) + action_position.unsqueeze(0);
    if (!adaptive_) z = z + time;
    const torch::Tensor cond = adaptive_ ? time : torch::Tensor();
    for (const auto& blk : *blocks) z = blk->as<FlowBlock>()->forward(z, cond, ctx, ctx_mask);
    z = adaptive_ ? final_adaptive_norm->forward(z, time).x : final_norm->forward(z);
    return velocity_out(z, embodiment);
  }
  EmbodimentLinear action_in, velocity_out;
  Linear time_mlp1{nullptr}, time_mlp2{nullptr};
  torch::Tensor action_position;
  torch::nn::ModuleList blocks{nullptr};
  torch::nn::LayerNorm final_norm{nullptr};
  AdaptiveNorm final_adaptive_norm{nullptr};

 private:
  int64_t width_;
  bool adaptive_;
};

struct MlpFlowHeadOptions {
  int64_t hidden = 256;
  int64_t depth = 2;
  template <class V>
  void visit(V& v) {
    v.field("hidden", &hidden, "Width of the per-token MLP.");
    v.field("depth", &depth, "Hidden layers of the MLP (>= 1).");
  }
  void validate() const {
    if (hidden < 1 || depth < 1)
      throw ConfigError(fmt::format("hidden {} and depth {} must be >= 1", hidden, depth));
  }
};

// Per action token: action_in(x) + position + time_mlp(time embedding) + context_proj(masked mean of
// the context) -> ReLU MLP -> velocity. No attention between tokens or to single context tokens.
class MlpFlowHead final : public FlowHead {
 public:
  using Options = MlpFlowHeadOptions;
  MlpFlowHead(Options o, const FlowHeadGeometry& g) : hidden_(o.hidden) {
    action_in.create(*this, "action_in", g.embodiments, g.action_dim, o.hidden);
    action_position = register_parameter("action_position", torch::randn({g.horizon, o.hidden}) * 0.02);
    time_mlp = register_module("time_mlp", Linear(o.hidden, o.hidden));
    context_proj = register_module("context_proj", Linear(g.context_width, o.hidden));
    trunk = register_module("trunk", torch::nn::Sequential());
    for (int64_t k = 0; k < o.depth; ++k) {
      trunk->push_back(Linear(o.hidden, o.hidden));
      trunk->push_back(torch::nn::Functional(torch::relu));
    }
    velocity_out.create(*this, "velocity_out", g.embodiments, o.hidden, g.action_dim);
  }
  torch::Tensor velocity(const torch::Tensor& x, const torch::Tensor& t, const torch::Tensor& ctx,
                         const torch::Tensor& ctx_mask, const torch::Tensor& embodiment) override {
    const int64_t b = x.size(0), h = x.size(1);
    const torch::Tensor te =
        sinusoidal_embedding(t.reshape({-1}), SinusoidalEmbeddingOptions::pi0(hidden_)).view({b, h, hidden_});
    const torch::Tensor m = ctx_mask.to(ctx.scalar_type()).unsqueeze(-1);
    const torch::Tensor pooled = (ctx * m).sum(1) / m.sum(1).clamp_min(1.0);  // [B, W]
    const torch::Tensor z = action_in(x, embodiment) + action_position.unsqueeze(0) +
                            torch::silu(time_mlp->forward(te)) + context_proj->forward(pooled).unsqueeze(1);
    return velocity_out(trunk->forward(z), embodiment);
  }
  EmbodimentLinear action_in, velocity_out;
  Linear time_mlp{nullptr}, context_proj{nullptr};
  torch::Tensor action_position;
  torch::nn::Sequential trunk{nullptr};

 private:
  int64_t hidden_;
};

class FlowMatchingPolicy final : public VLA {
 public:
  using Options = FlowMatchingPolicyOptions;
  FlowMatchingPolicy(Options o, const BuildContext& ctx, const ModelEnv& env) : o_(std::move(o)), env_(env) {
    if (env_.action_dim <= 0 || env_.action_horizon <= 0) {
      throw ConfigError("FlowMatchingPolicy needs an action chunk (data: action_horizon > 0)");
    }
    const int64_t w = o_.width;
    if (!env_.cameras.empty()) {
      cameras_ = register_module("cameras", torch::nn::ModuleList());
      const ImageGeometry geometry{env_.image_height, env_.image_width, 3};
      int64_t vision_width = 0;
      for (size_t i = 0; i < env_.cameras.size(); ++i) {
        auto enc = build_component(ctx, o_.vision, kDefaultVision, "vision", geometry);
        vision_width = enc->width();
        cameras_->push_back(enc);
      }
      camera_proj_ = register_module("camera_proj", Linear(vision_width, w));
    }
    if (env_.state_dim > 0) {
      state_proj_.create(*this, "state_proj", embodiments(),
                         env_.state_dim * std::max<int64_t>(1, env_.state_history), w);
    }
    if (env_.max_prompt_length > 0) {
      if (env_.vocab_size <= 0)
        throw ConfigError("FlowMatchingPolicy: the prompt needs a tokenizer vocabulary size");
      language_ = build_slot(*this, "language", ctx, o_.language, kDefaultLanguage,
                             TextGeometry{env_.vocab_size, env_.max_prompt_length, w});
      if (language_->width() != w) text_proj_ = register_module("text_proj", Linear(language_->width(), w));
    }
    if (!cameras_ && !state_proj_ && !language_) {
      throw ConfigError("FlowMatchingPolicy: the batch has no cameras, state or prompt to condition on");
    }
    head_ = build_slot(*this, "head", ctx, o_.head, kDefaultHead,
                       FlowHeadGeometry{env_.action_horizon, env_.action_dim, w, embodiments()});
    freeze(o_.freeze);
    apply_lora(*this, o_.lora);
  }

  RtcSupport rtc_support() const override {
    return {.prefix = true, .guidance = true, .trained_max_delay = o_.flow.rtc_max_delay};
  }

  std::vector<std::string> freezable_modules() const override {
    std::vector<std::string> out;
    for (const auto& c : named_children()) out.push_back(c.key());
    return out;
  }
  std::vector<std::string> wrap_units() const override { return {"cameras.*", "head"}; }

  ForwardOutput forward(const Batch& batch) override {
    const torch::Tensor a = batch.at("action").to(torch::kFloat32);
    const int64_t h = a.size(1);
    if (h != env_.action_horizon || a.size(2) != env_.action_dim) {
      throw InvalidArgument(fmt::format("FlowMatchingPolicy: batch 'action' is [{}], built for [{}, {}]",
                                        fmt::join(a.sizes(), ", "), env_.action_horizon, env_.action_dim));
    }
    const torch::Tensor embodiment = embodiment_ids(batch);
    const auto [ctx, ctx_mask] = context(batch, embodiment);
    const FlowTrainingSample sample = flow_training_sample(a, o_.flow);
    return flow_matching_loss(head_->velocity(sample.x, sample.t, ctx, ctx_mask, embodiment), sample, batch);
  }

  torch::Tensor predict_action(const Batch& batch, const PredictOptions& options) override {
    torch::NoGradGuard no_grad;
    const torch::Tensor embodiment = embodiment_ids(batch);
    const auto [ctx, ctx_mask] = context(batch, embodiment);
    const VelocityFn v = [&](const torch::Tensor& x, const torch::Tensor& t) {
      return head_->velocity(x, t, ctx, ctx_mask, embodiment);
    };
    return flow_sample_actions(v, ctx.size(0), env_.action_horizon, env_.action_dim, o_.flow.num_steps,
                               o_.flow.convention, options, "FlowMatchingPolicy");
  }

 private:
  int64_t embodiments() const { return static_cast<int64_t>(o_.embodiments.size()); }

  // [B] int64 index into `embodiments` of each sample's `source`; undefined when shared.
  torch::Tensor embodiment_ids(const Batch& batch) const {
    if (embodiments() < 2) return {};
    auto it = batch.strings.find("source");
    if (it == batch.strings.end()) {
      throw InvalidArgument(
          "FlowMatchingPolicy: per-embodiment layers need each sample's 'source' (keep it in the collator's "
          "meta)");
    }
    std::vector<int64_t> ids;
    for (const std::string& source : it->second) {
      auto e = std::find(o_.embodiments.begin(), o_.embodiments.end(), source);
      if (e == o_.embodiments.end()) {
        throw InvalidArgument(
            fmt::format("FlowMatchingPolicy: sample source '{}' is not one of embodiments [{}]", source,
                        fmt::join(o_.embodiments, ", ")));
      }
      ids.push_back(e - o_.embodiments.begin());
    }
    return torch::tensor(ids, torch::kLong);
  }

  // Context tokens [B, N, W] and mask [B, N] (true = attend).
  std::pair<torch::Tensor, torch::Tensor> context(const Batch& batch, const torch::Tensor& embodiment) {
    std::vector<torch::Tensor> tokens, masks;
    int64_t b = -1;
    for (size_t i = 0; i < env_.cameras.size(); ++i) {
      const torch::Tensor img = batch.at(env_.cameras[i]).to(torch::kFloat32);  // [B, T, 3, H, W]
      b = img.size(0);
      const torch::Tensor f = cameras_[i]->as<VisionEncoder>()->forward(img.flatten(0, 1));  // [B*T, N, C]
      tokens.push_back(camera_proj_->forward(f).reshape({b, -1, o_.width}));
      masks.push_back(torch::ones({b, tokens.back().size(1)}, torch::kBool));
    }
    if (state_proj_) {
      const torch::Tensor s = batch.at("observation.state").to(torch::kFloat32);
      b = s.size(0);
      tokens.push_back(state_proj_(s.flatten(1), embodiment).unsqueeze(1));
      masks.push_back(torch::ones({b, 1}, torch::kBool));
    }
    if (language_) {
      const torch::Tensor ids = batch.at("lang.tokens").to(torch::kLong);
      const torch::Tensor mask = batch.has("lang.mask") ? batch.at("lang.mask").to(torch::kBool)
                                                        : torch::ones(ids.sizes(), torch::kBool);
      torch::Tensor text = language_->forward(ids, mask);
      if (text_proj_) text = text_proj_->forward(text);
      tokens.push_back(text);
      masks.push_back(mask);
    }
    return {torch::cat(tokens, 1), torch::cat(masks, 1)};
  }
  Options o_;
  ModelEnv env_;
  torch::nn::ModuleList cameras_{nullptr};
  Linear camera_proj_{nullptr};
  EmbodimentLinear state_proj_;
  std::shared_ptr<TextEncoder> language_;
  Linear text_proj_{nullptr};
  std::shared_ptr<FlowHead> head_;
};

}  // namespace

void register_flow_matching_policy(Registry& registry) {
  registry.declare_category<FlowHead>(
      "Flow heads of FlowMatchingPolicy: velocity of the noisy action chunk from the context tokens.",
      "models");
  registry.add<FlowHead, CrossAttentionFlowHead>(
      "CrossAttentionFlowHead",
      "Action tokens with self-attention, cross-attention to the context and an MLP per block; time added or "
      "adaLN-Zero (GR00T's DiT pattern).");
  registry.add<FlowHead, MlpFlowHead>("MlpFlowHead",
                                      "Per-token MLP over action, position, time and the pooled context.");
  registry.add<VLA, FlowMatchingPolicy>(
      "FlowMatchingPolicy",
      "Context tokens (cameras, state, prompt) + a cross-attending flow-matching head; pi0 or GR00T "
      "convention, Beta time sampling, Euler sampling, training-time RTC and prefix conditioning.");
}

}  // namespace fluxvla::models

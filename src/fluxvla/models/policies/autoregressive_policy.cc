#include "fluxvla/models/policies/autoregressive_policy.h"

#include <fmt/format.h>

#include <algorithm>

#include "fluxvla/core/error.h"
#include "fluxvla/models/attention_mask.h"
#include "fluxvla/models/decoder.h"
#include "fluxvla/models/encoders.h"
#include "fluxvla/models/kv_cache.h"
#include "fluxvla/models/linear.h"
#include "fluxvla/models/vision.h"
#include "fluxvla/models/vla.h"

namespace fluxvla {

template <>
struct EnumTraits<models::ActionTokenLayout> {
  static std::vector<std::pair<models::ActionTokenLayout, std::string_view>> names() {
    return {{models::ActionTokenLayout::kAppend, "append"},
            {models::ActionTokenLayout::kOverwriteLast, "overwrite_last"}};
  }
};

}  // namespace fluxvla

namespace fluxvla::models {

namespace {

torch::Tensor double_tensor(const std::vector<double>& v) {
  return torch::tensor(v, torch::TensorOptions().dtype(torch::kFloat64));
}

}  // namespace

torch::Tensor action_tokens_from_values(const data::ActionBinTokenizer& tokenizer,
                                        const torch::Tensor& actions) {
  // float32 -> float64 is exact, as the tokenizer's static_cast<double>; the edges are its own.
  const torch::Tensor x = actions.to(torch::kFloat64);
  if (!torch::isfinite(x).all().item<bool>()) {
    throw InvalidArgument("action tokens: the actions contain NaN or inf (batch 'action' or prefix_actions)");
  }
  const std::vector<double>& edges = tokenizer.edges();
  const torch::Tensor clipped = x.clamp(edges.front(), edges.back());  // [min_action, max_action]
  // #{edges <= x} - 1 (np.digitize); the clamp caps kUniform's top edge at the last bin.
  const torch::Tensor bins =
      (torch::bucketize(clipped, double_tensor(edges), /*out_int32=*/false, /*right=*/true) - 1)
          .clamp(0, tokenizer.num_bins() - 1);
  return (tokenizer.vocab_size() - 1) - bins;
}

torch::Tensor action_values_from_tokens(const data::ActionBinTokenizer& tokenizer, const torch::Tensor& ids) {
  const torch::Tensor i = ids.to(torch::kLong);
  if (i.numel() > 0 &&
      !((i >= tokenizer.first_token_id()) & (i < tokenizer.vocab_size())).all().item<bool>()) {
    throw InvalidArgument(fmt::format("action tokens: ids must lie in the action range [{}, {}]",
                                      tokenizer.first_token_id(), tokenizer.vocab_size() - 1));
  }
  const torch::Tensor bins = (tokenizer.vocab_size() - 1) - i;
  return double_tensor(tokenizer.bin_values())
      .to(torch::kFloat32)
      .index_select(0, bins.reshape({-1}))
      .view(i.sizes());
}

namespace {

constexpr const char* kDefaultVision =
    "{type: SiglipVision, patch_size: 4, width: 64, depth: 1, heads: 4, intermediate_size: 128}";

struct AutoregressivePolicyOptions {
  int64_t width = 64;
  int64_t depth = 2;
  int64_t heads = 4;
  int64_t kv_heads = 0;
  int64_t intermediate_size = 256;
  std::string family = "llama";
  double rope_theta = 10000.0;
  Component<VisionEncoder> vision{parse_yaml(kDefaultVision), ""};
  bool use_state = true;
  ActionTokenLayout action_tokens = ActionTokenLayout::kAppend;
  data::ActionBinOptions bins;
  bool use_kv_cache = true;
  std::vector<std::string> freeze;
  LoraOptions lora;

  template <class V>
  void visit(V& v) {
    v.field("width", &width, "Decoder hidden size W (a multiple of heads; W / heads even, for rotary).");
    v.field("depth", &depth, "Decoder layers.");
    v.field("heads", &heads, "Decoder attention heads.");
    v.field("kv_heads", &kv_heads, "Decoder key/value heads (0: = heads; fewer: grouped-query attention).");
    v.field("intermediate_size", &intermediate_size, "Decoder gated-MLP hidden size.");
    v.field("decoder_family", &family,
            "Decoder layer family: llama | gemma | qwen2 (norm, activation, biases).");
    v.field("rope_theta", &rope_theta, "Rotary base of the decoder.");
    v.field("vision", &vision,
            "Camera encoder shared by all cameras and frames (a VisionEncoder: SiglipVision, one token per "
            "patch; ConvEncoder with pooling: grid, one token per cell; ResNetVision), then `projector`.");
    v.field("use_state", &use_state, "Add one token for the flattened state window (OpenVLA: false).");
    v.field("action_tokens", &action_tokens,
            "append: num_bins new ids after the text vocabulary; overwrite_last: the action ids are the "
            "last num_bins text ids (OpenVLA).");
    v.field("bins", &bins, "Action discretization (ActionBinTokenizer).");
    v.field("use_kv_cache", &use_kv_cache,
            "Greedy decoding with a KV cache (false: recompute the whole sequence per token; validation).");
    v.field("freeze", &freeze, "Submodules to freeze: vision, projector, state_proj, decoder, lm_head.");
    v.field("lora", &lora, "LoRA adapters on linear layers (merged into the weights on artifact export).");
  }
  void validate() const {
    if (width < 1 || heads < 1 || width % heads != 0 || (width / heads) % 2 != 0) {
      throw ConfigError(
          fmt::format("width = {}: must be a positive multiple of heads = {} with an even head "
                      "size (rotary)",
                      width, heads));
    }
    if (kv_heads < 0 || (kv_heads > 0 && heads % kv_heads != 0)) {
      throw ConfigError(fmt::format("kv_heads = {}: must be 0 or divide heads = {}", kv_heads, heads));
    }
    if (depth < 1) throw ConfigError(fmt::format("depth = {}: must be >= 1", depth));
    if (intermediate_size < 1)
      throw ConfigError(fmt::format("intermediate_size = {}: must be >= 1", intermediate_size));
    decoder_family_option(family);
    if (!(rope_theta > 0)) throw ConfigError(fmt::format("rope_theta = {}: must be > 0", rope_theta));
  }
};

// Prismatic's "gelu-mlp" projector: Linear, GELU, Linear.
class ProjectorImpl : public torch::nn::Module {
 public:
  ProjectorImpl(int64_t in, int64_t out) {
    fc1 = register_module("fc1", Linear(in, out));
    fc2 = register_module("fc2", Linear(out, out));
  }
  torch::Tensor forward(const torch::Tensor& x) { return fc2->forward(torch::gelu(fc1->forward(x))); }
  Linear fc1{nullptr}, fc2{nullptr};
};
TORCH_MODULE(Projector);

int64_t text_vocab_size(const ModelEnv& env) { return env.max_prompt_length > 0 ? env.vocab_size : 0; }

data::ActionBinTokenizer make_tokenizer(const AutoregressivePolicyOptions& o, const ModelEnv& env) {
  const int64_t text = text_vocab_size(env), n = o.bins.num_bins;
  if (env.max_prompt_length > 0 && env.vocab_size <= 0) {
    throw ConfigError(
        "AutoregressivePolicy: the prompt needs a tokenizer vocabulary size (env vocab_size = 0)");
  }
  if (o.action_tokens == ActionTokenLayout::kOverwriteLast && text < n) {
    throw ConfigError(fmt::format(
        "action_tokens = overwrite_last: the {} action tokens would overwrite the last ids of a text "
        "vocabulary of {} ids{}; needs vocab_size >= bins.num_bins (or use action_tokens: append)",
        n, text, env.max_prompt_length > 0 ? "" : " (no prompt)"));
  }
  return data::ActionBinTokenizer(o.bins, o.action_tokens == ActionTokenLayout::kAppend ? text + n : text);
}

// The prefix (vision, state, prompt) of the decoder sequence.
struct Prefix {
  torch::Tensor embeddings;  // [B, P, W]
  torch::Tensor valid;       // [B, P] bool, false = padding
};

class AutoregressivePolicy final : public VLA {
 public:
  using Options = AutoregressivePolicyOptions;
  AutoregressivePolicy(Options o, const BuildContext& ctx, const ModelEnv& env)
      : o_(std::move(o)), env_(env), tokenizer_(make_tokenizer(o_, env_)) {
    if (env_.action_dim <= 0 || env_.action_horizon <= 0) {
      throw ConfigError("AutoregressivePolicy needs an action chunk (data: action_horizon > 0)");
    }
    const int64_t w = o_.width;
    if (!env_.cameras.empty()) {
      vision_ = build_slot(*this, "vision", ctx, o_.vision, kDefaultVision,
                           ImageGeometry{env_.image_height, env_.image_width, 3});
      tokens_per_frame_ = vision_->num_tokens();
      const int64_t features = vision_->width();
      projector_ = register_module("projector", Projector(features, w));
    }
    if (o_.use_state && env_.state_dim > 0) {
      state_proj_ =
          register_module("state_proj", Linear(env_.state_dim * std::max<int64_t>(1, env_.state_history), w));
    }
    if (!projector_ && !state_proj_ && env_.max_prompt_length == 0) {
      throw ConfigError(
          "AutoregressivePolicy: the batch has no cameras, state (use_state) or prompt to condition on");
    }
    DecoderModelOptions d;
    d.layer.hidden_size = w;
    d.layer.intermediate_size = o_.intermediate_size;
    d.layer.num_heads = o_.heads;
    d.layer.num_kv_heads = o_.kv_heads;
    d.layer.rope_theta = o_.rope_theta;
    d.vocab_size = tokenizer_.vocab_size();
    d.num_layers = o_.depth;
    d.apply_family(decoder_family_option(o_.family));
    decoder_ = register_module("decoder", DecoderModel(d));
    lm_head_ = register_module("lm_head", Linear(torch::nn::LinearOptions(w, d.vocab_size).bias(false)));
    fill_token_ = tokenizer_.token(0.0);
    freeze(o_.freeze);
    apply_lora(*this, o_.lora);
  }

  RtcSupport rtc_support() const override {
    return {.prefix = true, .guidance = false, .trained_max_delay = 0};
  }

  std::vector<std::string> freezable_modules() const override {
    std::vector<std::string> out;
    for (const auto& c : named_children()) out.push_back(c.key());
    return out;
  }
  std::vector<std::string> wrap_units() const override {
    std::vector<std::string> out = {"decoder.layers"};
    if (vision_ && o_.vision.type() == "SiglipVision") out.push_back("vision.tower.encoder.layers");
    return out;
  }

  ForwardOutput forward(const Batch& batch) override {
    const torch::Tensor a = batch.at("action").to(torch::kFloat32);
    check_action(a, "action");
    const int64_t b = a.size(0), n = env_.action_horizon * env_.action_dim;
    const torch::Tensor targets = action_tokens_from_values(tokenizer_, a).view({b, n});
    const torch::Tensor inputs = torch::where(valid_tokens(batch, b, /*training=*/true), targets,
                                              torch::full_like(targets, fill_token_));
    const Prefix p = prefix(batch);
    const int64_t plen = p.embeddings.size(1);
    // The last action token is only a target: the sequence stops before it.
    const torch::Tensor x = torch::cat({p.embeddings, decoder_->embed(inputs.narrow(1, 0, n - 1))}, 1);
    const torch::Tensor valid = torch::cat({p.valid, torch::ones({b, n - 1}, torch::kBool)}, 1);
    const torch::Tensor hidden = run(x, valid);
    // Hidden state predicting action token k: the last valid prefix position for k = 0, else the
    // position of token k - 1.
    const torch::Tensor src =
        torch::cat({last_valid_index(p.valid).unsqueeze(1),
                    torch::arange(plen, plen + n - 1, torch::kLong).unsqueeze(0).expand({b, n - 1})},
                   1);
    const torch::Tensor hs = hidden.gather(1, src.unsqueeze(-1).expand({b, n, o_.width}));
    const torch::Tensor logits = lm_head_->forward(hs);  // [B, n, V]
    const torch::Tensor ce = torch::nn::functional::cross_entropy(
                                 logits.reshape({b * n, -1}), targets.reshape({-1}),
                                 torch::nn::functional::CrossEntropyFuncOptions().reduction(torch::kNone))
                                 .view(a.sizes());
    const torch::Tensor per_sample = masked_action_mean(ce, batch);
    ForwardOutput out;
    out.loss = weighted_sample_mean(per_sample, batch);
    torch::NoGradGuard no_grad;
    const torch::Tensor pred = action_argmax(logits);
    const torch::Tensor correct = (pred == targets).to(torch::kFloat32).view(a.sizes());
    const torch::Tensor err = (action_values_from_tokens(tokenizer_, pred).view(a.sizes()) - a).abs();
    out.metrics = {{"ce", per_sample.mean().item<double>()},
                   {"token_accuracy", masked_action_mean(correct, batch).mean().item<double>()},
                   {"l1", masked_action_mean(err, batch).mean().item<double>()}};
    return out;
  }

  torch::Tensor predict_action(const Batch& batch, const PredictOptions& options) override {
    options.validate("AutoregressivePolicy");
    if (options.rtc_mode == RtcMode::kGuidanceDirect || options.rtc_mode == RtcMode::kGuidanceVjp) {
      throw InvalidArgument(
          "AutoregressivePolicy: RTC guidance needs a denoising model; this family supports rtc_mode none "
          "or prefix (prefix forcing of the first tokens)");
    }
    torch::NoGradGuard no_grad;
    const Prefix p = prefix(batch);
    const int64_t b = p.embeddings.size(0), plen = p.embeddings.size(1), h = env_.action_horizon,
                  d = env_.action_dim, n = h * d;
    int64_t forced_steps = 0;
    torch::Tensor forced;  // [B, forced_steps * D] ids
    if (options.rtc_mode == RtcMode::kPrefix && options.prefix_length > 0) {
      forced_steps = std::min(options.prefix_length, h);
      const torch::Tensor& pa = options.prefix_actions;
      if (!pa.defined() || pa.dim() != 3 || pa.size(0) != b || pa.size(1) < forced_steps || pa.size(2) != d) {
        throw InvalidArgument(fmt::format(
            "AutoregressivePolicy: rtc_mode prefix needs prefix_actions [{}, >= {}, {}] (model space){}", b,
            forced_steps, d, pa.defined() ? fmt::format(", got [{}]", fmt::join(pa.sizes(), ", ")) : ""));
      }
      forced = action_tokens_from_values(tokenizer_, pa.narrow(1, 0, forced_steps).to(torch::kFloat32))
                   .reshape({b, forced_steps * d});
    }
    const torch::Tensor keep = valid_tokens(batch, b, /*training=*/false);
    const torch::Tensor first_source = last_valid_index(p.valid);
    const torch::Tensor num_valid = p.valid.to(torch::kLong).sum(1);  // position of action token 0
    torch::Tensor tokens = torch::full({b, n}, fill_token_, torch::kLong);
    KVCache cache(o_.depth);
    torch::Tensor next;  // [B, W]: the hidden state that predicts the next token
    if (o_.use_kv_cache) next = gather_rows(run(p.embeddings, p.valid, &cache), first_source);
    for (int64_t k = 0; k < n; ++k) {
      if (!o_.use_kv_cache) {
        const torch::Tensor x = torch::cat({p.embeddings, decoder_->embed(tokens.narrow(1, 0, k))}, 1);
        const torch::Tensor valid = torch::cat({p.valid, torch::ones({b, k}, torch::kBool)}, 1);
        const torch::Tensor hidden = run(x, valid);
        next = k == 0 ? gather_rows(hidden, first_source) : hidden.select(1, plen + k - 1);
      }
      torch::Tensor token =
          k < forced_steps * d ? forced.select(1, k) : action_argmax(lm_head_->forward(next));
      token = torch::where(keep.select(1, k), token, torch::full_like(token, fill_token_));
      tokens.select(1, k).copy_(token);
      if (o_.use_kv_cache && k + 1 < n) {
        // Token k sits at sequence index plen + k and position num_valid + k; it attends to every
        // valid prefix key and to the action tokens before it (all in the cache).
        const torch::Tensor keys = torch::cat({p.valid, torch::ones({b, k + 1}, torch::kBool)}, 1);
        next = decoder_
                   ->forward(decoder_->embed(token.unsqueeze(1)), keys.unsqueeze(1),
                             (num_valid + k).unsqueeze(1), &cache)
                   .squeeze(1);
      }
    }
    torch::Tensor values = action_values_from_tokens(tokenizer_, tokens).view({b, h, d});
    if (forced_steps > 0) {
      values.narrow(1, 0, forced_steps)
          .copy_(options.prefix_actions.narrow(1, 0, forced_steps).to(torch::kFloat32));
    }
    return values;
  }

 private:
  void check_action(const torch::Tensor& a, const char* key) const {
    if (a.dim() != 3 || a.size(1) != env_.action_horizon || a.size(2) != env_.action_dim) {
      throw InvalidArgument(fmt::format("AutoregressivePolicy: batch '{}' is [{}], built for [B, {}, {}]",
                                        key, fmt::join(a.sizes(), ", "), env_.action_horizon,
                                        env_.action_dim));
    }
  }

  // [B, H * D_a] bool: the action tokens that count (training: not action_is_pad; both: the
  // dimension not masked by action_dim_mask). The others are fed the token of 0.0.
  torch::Tensor valid_tokens(const Batch& batch, int64_t b, bool training) const {
    const int64_t h = env_.action_horizon, d = env_.action_dim;
    torch::Tensor valid = torch::ones({b, h, d}, torch::kBool);
    if (training && batch.has("action_is_pad")) {
      valid = valid & (~batch.at("action_is_pad").to(torch::kBool)).reshape({b, h, 1});
    }
    if (batch.has("action_dim_mask"))
      valid = valid & batch.at("action_dim_mask").to(torch::kBool).reshape({b, 1, d});
    return valid.reshape({b, h * d});
  }

  // Greedy choice among the action-token ids: logits [..., V] -> ids [...].
  torch::Tensor action_argmax(const torch::Tensor& logits) const {
    const int64_t first = tokenizer_.first_token_id();
    return logits.narrow(-1, first, tokenizer_.num_bins()).argmax(-1) + first;
  }

  // Index of the last valid prefix position per sample [B] (prefix() guarantees one).
  static torch::Tensor last_valid_index(const torch::Tensor& valid) {
    const torch::Tensor idx = torch::arange(valid.size(1), torch::kLong).unsqueeze(0);
    return (idx * valid.to(torch::kLong)).amax(1);
  }
  static torch::Tensor gather_rows(const torch::Tensor& hidden, const torch::Tensor& index) {
    return hidden.gather(1, index.view({-1, 1, 1}).expand({hidden.size(0), 1, hidden.size(2)})).squeeze(1);
  }

  // Causal decoder pass over x [B, S, W] with padding valid [B, S] (keys masked, positions
  // cumsum(valid) - 1). With a cache, x is the first chunk (the cache must be empty).
  torch::Tensor run(const torch::Tensor& x, const torch::Tensor& valid, KVCache* cache = nullptr) {
    const int64_t s = x.size(1);
    const torch::Tensor positions = positions_from_valid(valid);
    const torch::Tensor mask = make_attention_mask(valid, x.size(0), s, s, {AttentionPattern::kCausal});
    return decoder_->forward(x, mask, positions, cache);
  }

  Prefix prefix(const Batch& batch) {
    std::vector<torch::Tensor> tokens, valid;
    int64_t b = -1;
    for (const std::string& cam : env_.cameras) {
      const torch::Tensor img = batch.at(cam).to(torch::kFloat32);
      if (img.dim() != 5 || img.size(1) != env_.camera_frames || img.size(2) != 3 ||
          img.size(3) != env_.image_height || img.size(4) != env_.image_width) {
        throw InvalidArgument(fmt::format(
            "AutoregressivePolicy: batch '{}' is [{}], built for [B, {}, 3, {}, {}]", cam,
            fmt::join(img.sizes(), ", "), env_.camera_frames, env_.image_height, env_.image_width));
      }
      b = img.size(0);
      const torch::Tensor frames = img.flatten(0, 1);    // [B*T, 3, H, W]
      const torch::Tensor f = vision_->forward(frames);  // [B*T, N, F]
      tokens.push_back(projector_->forward(f).reshape({b, env_.camera_frames * tokens_per_frame_, o_.width}));
      valid.push_back(torch::ones({b, tokens.back().size(1)}, torch::kBool));
    }
    if (state_proj_) {
      const torch::Tensor s = batch.at("observation.state").to(torch::kFloat32);
      b = s.size(0);
      tokens.push_back(state_proj_->forward(s.flatten(1)).unsqueeze(1));
      valid.push_back(torch::ones({b, 1}, torch::kBool));
    }
    if (env_.max_prompt_length > 0) {
      const torch::Tensor ids = batch.at("lang.tokens").to(torch::kLong);
      b = ids.size(0);
      const int64_t text = text_vocab_size(env_);
      if (ids.numel() > 0 && (ids.min().item<int64_t>() < 0 || ids.max().item<int64_t>() >= text)) {
        throw InvalidArgument(
            fmt::format("AutoregressivePolicy: batch 'lang.tokens' has ids outside [0, {})", text));
      }
      tokens.push_back(decoder_->embed(ids));
      valid.push_back(batch.has("lang.mask") ? batch.at("lang.mask").to(torch::kBool)
                                             : torch::ones(ids.sizes(), torch::kBool));
    }
    Prefix p{torch::cat(tokens, 1), torch::cat(valid, 1)};
    // A prompt-only sample with an all-padding prompt: let its first position act as a start token
    // rather than predict from a query with no key at all.
    p.valid.select(1, 0).logical_or_(~p.valid.any(1));
    return p;
  }

  Options o_;
  ModelEnv env_;
  data::ActionBinTokenizer tokenizer_;
  int64_t tokens_per_frame_ = 0;
  int64_t fill_token_ = 0;
  std::shared_ptr<VisionEncoder> vision_;
  Projector projector_{nullptr};
  Linear state_proj_{nullptr};
  DecoderModel decoder_{nullptr};
  Linear lm_head_{nullptr};
};

}  // namespace

void register_autoregressive_policy(Registry& registry) {
  registry.add<VLA, AutoregressivePolicy>(
      "AutoregressivePolicy",
      "Autoregressive action tokens (OpenVLA pattern): vision / state / prompt prefix and binned action "
      "tokens in one causal decoder (llama | gemma | qwen2 layers), next-token cross-entropy on the action "
      "tokens, greedy KV-cached decoding restricted to the action ids.");
}

}  // namespace fluxvla::models

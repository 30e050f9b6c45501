#include "fluxvla/models/policies/flow_matching_policy.h"

#include <cmath>

#include <fmt/format.h>

#include "fluxvla/core/error.h"
#include "fluxvla/models/flow_matching.h"
#include "fluxvla/models/linear.h"
#include "fluxvla/models/policies/camera_encoder.h"
#include "fluxvla/models/time_embedding.h"
#include "fluxvla/models/vla.h"

namespace fluxvla {

template <>
struct EnumTraits<models::FlowConvention> {
  static std::vector<std::pair<models::FlowConvention, std::string_view>> names() {
    return {{models::FlowConvention::kPi0, "pi0"}, {models::FlowConvention::kGroot, "groot"}};
  }
};
template <>
struct EnumTraits<models::DelayDistribution> {
  static std::vector<std::pair<models::DelayDistribution, std::string_view>> names() {
    return {{models::DelayDistribution::kUniform, "uniform"},
            {models::DelayDistribution::kExponential, "exponential"}};
  }
};

}  // namespace fluxvla

namespace fluxvla::models {

// ---- conventions (flow_matching.h) -------------------------------------------------------------

double flow_clean_time(FlowConvention c) { return c == FlowConvention::kPi0 ? 0.0 : 1.0; }
double flow_noise_time(FlowConvention c) { return c == FlowConvention::kPi0 ? 1.0 : 0.0; }

std::pair<torch::Tensor, torch::Tensor> flow_interpolate(const torch::Tensor& a, const torch::Tensor& eps,
                                                         const torch::Tensor& t, FlowConvention c) {
  const torch::Tensor tt = t.unsqueeze(-1).to(a.scalar_type());
  if (c == FlowConvention::kPi0) return {(1 - tt) * a + tt * eps, eps - a};
  return {tt * a + (1 - tt) * eps, a - eps};
}

torch::Tensor flow_sample_time(int64_t batch, double alpha, double beta, FlowConvention c) {
  const torch::Tensor x = torch::_standard_gamma(torch::full({batch}, alpha, torch::kFloat64));
  const torch::Tensor y = torch::_standard_gamma(torch::full({batch}, beta, torch::kFloat64));
  const torch::Tensor s = (0.999 * x / (x + y) + 0.001).to(torch::kFloat32);
  return c == FlowConvention::kPi0 ? s : 1 - s;
}

torch::Tensor rtc_sample_delays(int64_t batch, int64_t max_delay, DelayDistribution d, double temperature) {
  if (max_delay <= 1) return torch::zeros({batch}, torch::kLong);
  if (d == DelayDistribution::kUniform) return torch::randint(0, max_delay, {batch}, torch::kLong);
  const torch::Tensor k = torch::arange(max_delay, torch::kFloat64);
  const torch::Tensor w = torch::exp(-k / std::max(1e-6, temperature));
  return torch::multinomial(w, batch, /*replacement=*/true).to(torch::kLong);
}

std::pair<torch::Tensor, torch::Tensor> rtc_apply_delays(const torch::Tensor& t, const torch::Tensor& delays,
                                                         FlowConvention c) {
  const int64_t h = t.size(1);
  const torch::Tensor prefix = torch::arange(h, torch::kLong).unsqueeze(0) < delays.unsqueeze(1);  // [B, H]
  const torch::Tensor times = torch::where(prefix, torch::full_like(t, flow_clean_time(c)), t);
  return {times, (~prefix).to(torch::kFloat32)};
}

torch::Tensor guidance_weights(int64_t horizon, int64_t p, GuidanceWeights schedule) {
  torch::Tensor w = torch::zeros({horizon});
  if (schedule == GuidanceWeights::kZeros) return w;
  p = std::clamp<int64_t>(p, 0, horizon);
  const int64_t end = std::min(horizon, 2 * p);
  for (int64_t i = 0; i < horizon; ++i) {
    double v = 0;
    if (i < p) {
      v = 1;
    } else if (i < end) {
      const double frac = static_cast<double>(i - p) / static_cast<double>(end - p);
      v = schedule == GuidanceWeights::kExp      ? std::exp(-3 * frac)
          : schedule == GuidanceWeights::kLinear ? 1 - frac
                                                 : 1;
    }
    w[i] = v;
  }
  return w;
}

torch::Tensor guided_velocity(const std::function<torch::Tensor(const torch::Tensor&)>& velocity_fn,
                              const torch::Tensor& x, double t, const torch::Tensor& prev,
                              const torch::Tensor& weights, double max_weight, FlowConvention c, bool vjp) {
  const double t_clean = flow_clean_time(c), t_noise = flow_noise_time(c);
  const double sign = t_clean > t_noise ? 1.0 : -1.0;
  const double tau = std::clamp(std::abs(t - t_noise), 1e-6, 1.0);
  const double ratio =
      tau >= 1.0 ? 0.0 : ((1 - tau) / tau) * (tau * tau + (1 - tau) * (1 - tau)) / ((1 - tau) * (1 - tau));
  const double weight = std::min(max_weight, ratio);
  const torch::Tensor w = weights.view({1, -1, 1}).to(x.scalar_type());
  if (!vjp) {
    torch::NoGradGuard no_grad;
    const torch::Tensor v = velocity_fn(x);
    const torch::Tensor x_hat = x + (t_clean - t) * v;
    return v + sign * weight * w * (prev - x_hat);
  }
  torch::AutoGradMode enable(true);
  const torch::Tensor xg = x.detach().requires_grad_(true);
  const torch::Tensor v = velocity_fn(xg);
  const torch::Tensor x_hat = xg + (t_clean - t) * v;
  const torch::Tensor err = (w * (prev - x_hat)).detach();
  const torch::Tensor jt_err = torch::autograd::grad({x_hat}, {xg}, {err})[0];
  return (v + sign * weight * jt_err).detach();
}

namespace {

struct FlowMatchingPolicyOptions {
  int64_t width = 64;
  int64_t depth = 2;
  int64_t heads = 4;
  std::vector<int64_t> conv_channels = {16, 32};
  FlowConvention convention = FlowConvention::kPi0;
  int64_t num_steps = 10;
  double time_beta_alpha = 1.5;
  double time_beta_beta = 1.0;
  int64_t rtc_max_delay = 0;
  DelayDistribution rtc_delay_distribution = DelayDistribution::kUniform;
  double rtc_delay_temperature = 1.0;
  std::vector<std::string> freeze;
  LoraOptions lora;
  template <class V>
  void visit(V& v) {
    v.field("width", &width, "Token width of context and flow head.");
    v.field("depth", &depth, "Flow-head blocks (self-attention, cross-attention, MLP).");
    v.field("heads", &heads, "Attention heads (width must divide).");
    v.field("conv_channels", &conv_channels, "Per-camera conv encoder channels (3x3, stride 2 each).");
    v.field("convention", &convention,
            "pi0 (clean at t=0, integrate 1->0) or groot (clean at t=1, integrate 0->1).");
    v.field("num_steps", &num_steps, "Euler steps at inference.");
    v.field("time_beta_alpha", &time_beta_alpha,
            "Noise level s = 0.999 Beta(alpha, beta) + 0.001 (pi0: 1.5).");
    v.field("time_beta_beta", &time_beta_beta, "Beta's second parameter (pi0: 1.0).");
    v.field("rtc_max_delay", &rtc_max_delay, "Training-time RTC: delays in [0, D) (0 or 1: off).");
    v.field("rtc_delay_distribution", &rtc_delay_distribution, "uniform | exponential.");
    v.field("rtc_delay_temperature", &rtc_delay_temperature,
            "Exponential delays: P(d) ~ exp(-d / temperature).");
    v.field("freeze", &freeze,
            "Submodules to freeze: cameras, camera_proj, state_proj, token_embedding, head.");
    v.field("lora", &lora, "LoRA adapters on linear layers (merged into the weights on artifact export).");
  }
  void validate() const {
    if (width < 1 || depth < 1 || heads < 1 || width % heads != 0) {
      throw ConfigError(
          fmt::format("width {} must be a positive multiple of heads {}; depth >= 1", width, heads));
    }
    if (num_steps < 1) throw ConfigError("num_steps: must be >= 1");
    if (!(time_beta_alpha > 0) || !(time_beta_beta > 0)) throw ConfigError("time_beta_*: must be > 0");
    if (rtc_max_delay < 0) throw ConfigError("rtc_max_delay: must be >= 0");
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

class FlowBlockImpl : public torch::nn::Module {
 public:
  FlowBlockImpl(int64_t width, int64_t heads) {
    norm1 = register_module("norm1", torch::nn::LayerNorm(torch::nn::LayerNormOptions({width})));
    self_attn = register_module("self_attn", CrossAttention(width, heads));
    norm2 = register_module("norm2", torch::nn::LayerNorm(torch::nn::LayerNormOptions({width})));
    cross_attn = register_module("cross_attn", CrossAttention(width, heads));
    norm3 = register_module("norm3", torch::nn::LayerNorm(torch::nn::LayerNormOptions({width})));
    fc1 = register_module("fc1", Linear(width, 4 * width));
    fc2 = register_module("fc2", Linear(4 * width, width));
  }
  torch::Tensor forward(torch::Tensor x, const torch::Tensor& ctx, const torch::Tensor& ctx_mask) {
    const torch::Tensor n1 = norm1->forward(x);
    x = x + self_attn->forward(n1, n1, {});
    x = x + cross_attn->forward(norm2->forward(x), ctx, ctx_mask);
    return x + fc2->forward(torch::gelu(fc1->forward(norm3->forward(x))));
  }
  torch::nn::LayerNorm norm1{nullptr}, norm2{nullptr}, norm3{nullptr};
  CrossAttention self_attn{nullptr}, cross_attn{nullptr};
  Linear fc1{nullptr}, fc2{nullptr};
};
TORCH_MODULE(FlowBlock);

// The flow head: noisy chunk tokens (+ position, + time embedding) -> blocks -> velocity.
class FlowHeadImpl : public torch::nn::Module {
 public:
  FlowHeadImpl(int64_t width, int64_t depth, int64_t heads, int64_t horizon, int64_t action_dim)
      : width_(width) {
    action_in = register_module("action_in", Linear(action_dim, width));
    action_position = register_parameter("action_position", torch::randn({horizon, width}) * 0.02);
    time_mlp1 = register_module("time_mlp1", Linear(width, width));
    time_mlp2 = register_module("time_mlp2", Linear(width, width));
    blocks = register_module("blocks", torch::nn::ModuleList());
    for (int64_t k = 0; k < depth; ++k) blocks->push_back(FlowBlock(width, heads));
    final_norm = register_module("final_norm", torch::nn::LayerNorm(torch::nn::LayerNormOptions({width})));
    velocity_out = register_module("velocity_out", Linear(width, action_dim));
  }
  // x [B, H, D], t [B, H], ctx [B, N, W], ctx_mask [B, N] -> velocity [B, H, D]
  torch::Tensor forward(const torch::Tensor& x, const torch::Tensor& t, const torch::Tensor& ctx,
                        const torch::Tensor& ctx_mask) {
    const int64_t b = x.size(0), h = x.size(1);
    const torch::Tensor te =
        sinusoidal_embedding(t.reshape({-1}), SinusoidalEmbeddingOptions::pi0(width_)).view({b, h, width_});
    torch::Tensor z = action_in->forward(x) + action_position.unsqueeze(0) +
                      time_mlp2->forward(torch::silu(time_mlp1->forward(te)));
    for (const auto& blk : *blocks) z = blk->as<FlowBlock>()->forward(z, ctx, ctx_mask);
    return velocity_out->forward(final_norm->forward(z));
  }
  Linear action_in{nullptr}, time_mlp1{nullptr}, time_mlp2{nullptr}, velocity_out{nullptr};
  torch::Tensor action_position;
  torch::nn::ModuleList blocks{nullptr};
  torch::nn::LayerNorm final_norm{nullptr};

 private:
  int64_t width_;
};
TORCH_MODULE(FlowHead);

class FlowMatchingPolicy final : public VLA {
 public:
  using Options = FlowMatchingPolicyOptions;
  FlowMatchingPolicy(Options o, const ModelEnv& env) : o_(std::move(o)), env_(env) {
    if (env_.action_dim <= 0 || env_.action_horizon <= 0) {
      throw ConfigError("FlowMatchingPolicy needs an action chunk (data: action_horizon > 0)");
    }
    const int64_t w = o_.width;
    if (!env_.cameras.empty()) {
      cameras_ = register_module("cameras", torch::nn::ModuleList());
      for (size_t i = 0; i < env_.cameras.size(); ++i) cameras_->push_back(CameraEncoder(o_.conv_channels));
      camera_proj_ = register_module(
          "camera_proj", Linear(o_.conv_channels.empty() ? 3 : o_.conv_channels.back(), w));
    }
    if (env_.state_dim > 0) {
      state_proj_ = register_module(
          "state_proj", Linear(env_.state_dim * std::max<int64_t>(1, env_.state_history), w));
    }
    if (env_.max_prompt_length > 0) {
      if (env_.vocab_size <= 0)
        throw ConfigError("FlowMatchingPolicy: the prompt needs a tokenizer vocabulary size");
      token_embedding_ = register_module("token_embedding", torch::nn::Embedding(env_.vocab_size, w));
      token_position_ =
          register_parameter("token_position", torch::randn({env_.max_prompt_length, w}) * 0.02);
    }
    if (!cameras_ && !state_proj_ && !token_embedding_) {
      throw ConfigError("FlowMatchingPolicy: the batch has no cameras, state or prompt to condition on");
    }
    head_ = register_module("head", FlowHead(w, o_.depth, o_.heads, env_.action_horizon, env_.action_dim));
    freeze(o_.freeze);
    apply_lora(*this, o_.lora);
  }

  std::vector<std::string> freezable_modules() const override {
    std::vector<std::string> out;
    for (const auto& c : named_children()) out.push_back(c.key());
    return out;
  }

  ForwardOutput forward(const Batch& batch) override {
    const torch::Tensor a = batch.at("action").to(torch::kFloat32);
    const int64_t b = a.size(0), h = a.size(1);
    if (h != env_.action_horizon || a.size(2) != env_.action_dim) {
      throw InvalidArgument(fmt::format("FlowMatchingPolicy: batch 'action' is [{}], built for [{}, {}]",
                                        fmt::join(a.sizes(), ", "), env_.action_horizon, env_.action_dim));
    }
    const auto [ctx, ctx_mask] = context(batch);
    torch::Tensor t =
        flow_sample_time(b, o_.time_beta_alpha, o_.time_beta_beta, o_.convention).unsqueeze(1).expand({b, h});
    torch::Tensor keep = torch::ones({b, h});
    if (o_.rtc_max_delay > 1) {
      const torch::Tensor d = rtc_sample_delays(b, std::min(o_.rtc_max_delay, h), o_.rtc_delay_distribution,
                                                o_.rtc_delay_temperature);
      std::tie(t, keep) = rtc_apply_delays(t, d, o_.convention);
    }
    const torch::Tensor eps = torch::randn_like(a);
    const auto [x, u] = flow_interpolate(a, eps, t, o_.convention);
    const torch::Tensor v = velocity(x, t, ctx, ctx_mask);
    const torch::Tensor err = (v - u) * (v - u) * keep.unsqueeze(-1);
    Batch masked = batch;
    if (batch.has("action_is_pad")) {
      masked.tensors["action_is_pad"] = batch.at("action_is_pad").to(torch::kBool) | (keep < 0.5);
    } else {
      masked.tensors["action_is_pad"] = keep < 0.5;
    }
    const torch::Tensor per_sample = masked_action_mean(err, masked);
    ForwardOutput out;
    out.loss = weighted_sample_mean(per_sample, batch);
    out.metrics = {{"flow_mse", per_sample.mean().item<double>()}, {"time_mean", t.mean().item<double>()}};
    return out;
  }

  torch::Tensor predict_action(const Batch& batch, const PredictOptions& options) override {
    const bool guidance =
        options.rtc_mode == RtcMode::kGuidanceDirect || options.rtc_mode == RtcMode::kGuidanceVjp;
    torch::NoGradGuard no_grad;
    const auto [ctx, ctx_mask] = context(batch);
    const int64_t b = ctx.size(0), h = env_.action_horizon,
                  steps = options.denoising_steps > 0 ? options.denoising_steps : o_.num_steps;
    auto gen = at::detail::createCPUGenerator(options.noise_seed);
    torch::Tensor x = at::randn({b, h, env_.action_dim}, gen, torch::TensorOptions().dtype(torch::kFloat32));
    const bool prefix = options.rtc_mode == RtcMode::kPrefix && options.prefix_length > 0;
    const int64_t p = (prefix || guidance) ? std::min<int64_t>(options.prefix_length, h) : 0;
    if (prefix || guidance) {
      const bool ok = options.prefix_actions.defined() && options.prefix_actions.dim() == 3 &&
                      options.prefix_actions.size(1) >= (guidance ? h : p);
      if (!ok) {
        throw InvalidArgument(fmt::format(
            "FlowMatchingPolicy: RTC mode needs prefix_actions [B, {}, D] (the previous chunk, model space)",
            guidance ? h : p));
      }
    }
    torch::Tensor weights;
    if (guidance) {
      const GuidanceWeights schedule =
          options.schedule == GuidanceSchedule::kExp      ? GuidanceWeights::kExp
          : options.schedule == GuidanceSchedule::kLinear ? GuidanceWeights::kLinear
          : options.schedule == GuidanceSchedule::kOnes   ? GuidanceWeights::kOnes
                                                          : GuidanceWeights::kZeros;
      weights = guidance_weights(h, p, schedule);
    }
    auto restore = [&](torch::Tensor& xs) {
      if (prefix) {
        xs.narrow(1, 0, p).copy_(options.prefix_actions.narrow(1, 0, p).to(torch::kFloat32));
      }
    };
    const double t0 = flow_noise_time(o_.convention), t1 = flow_clean_time(o_.convention);
    const double dt = (t1 - t0) / static_cast<double>(steps);
    restore(x);
    for (int64_t k = 0; k < steps; ++k) {
      const double tk = t0 + dt * static_cast<double>(k);
      torch::Tensor t = torch::full({b, h}, tk);
      if (prefix) t.narrow(1, 0, p).fill_(t1);
      if (guidance) {
        const auto fn = [&](const torch::Tensor& xs) { return velocity(xs, t, ctx, ctx_mask); };
        x = x + dt * guided_velocity(fn, x, tk, options.prefix_actions.to(torch::kFloat32), weights,
                                     options.max_guidance_weight, o_.convention,
                                     options.rtc_mode == RtcMode::kGuidanceVjp);
      } else {
        x = x + dt * velocity(x, t, ctx, ctx_mask);
      }
      restore(x);
    }
    return x;
  }

 private:
  // Context tokens [B, N, W] and mask [B, N] (true = attend).
  std::pair<torch::Tensor, torch::Tensor> context(const Batch& batch) {
    std::vector<torch::Tensor> tokens, masks;
    int64_t b = -1;
    for (size_t i = 0; i < env_.cameras.size(); ++i) {
      const torch::Tensor img = batch.at(env_.cameras[i]).to(torch::kFloat32);  // [B, T, 3, H, W]
      b = img.size(0);
      const torch::Tensor f = cameras_[i]->as<CameraEncoder>()->forward(img.flatten(0, 1));
      tokens.push_back(camera_proj_->forward(f).view({b, img.size(1), -1}));
      masks.push_back(torch::ones({b, img.size(1)}, torch::kBool));
    }
    if (state_proj_) {
      const torch::Tensor s = batch.at("observation.state").to(torch::kFloat32);
      b = s.size(0);
      tokens.push_back(state_proj_->forward(s.flatten(1)).unsqueeze(1));
      masks.push_back(torch::ones({b, 1}, torch::kBool));
    }
    if (token_embedding_) {
      const torch::Tensor ids = batch.at("lang.tokens").to(torch::kLong);
      b = ids.size(0);
      tokens.push_back(token_embedding_->forward(ids) + token_position_.unsqueeze(0));
      masks.push_back(batch.has("lang.mask") ? batch.at("lang.mask").to(torch::kBool)
                                             : torch::ones(ids.sizes(), torch::kBool));
    }
    return {torch::cat(tokens, 1), torch::cat(masks, 1)};
  }

  torch::Tensor velocity(const torch::Tensor& x, const torch::Tensor& t, const torch::Tensor& ctx,
                         const torch::Tensor& ctx_mask) {
    return head_->forward(x, t, ctx, ctx_mask);
  }

  Options o_;
  ModelEnv env_;
  torch::nn::ModuleList cameras_{nullptr};
  Linear camera_proj_{nullptr}, state_proj_{nullptr};
  torch::nn::Embedding token_embedding_{nullptr};
  torch::Tensor token_position_;
  FlowHead head_{nullptr};
};

}  // namespace

void register_flow_matching_policy(Registry& registry) {
  registry.add<VLA, FlowMatchingPolicy>(
      "FlowMatchingPolicy",
      "Context tokens (cameras, state, prompt) + a cross-attending flow-matching head; pi0 or GR00T "
      "convention, Beta time sampling, Euler sampling, training-time RTC and prefix conditioning.");
}

}  // namespace fluxvla::models

// Transformer building blocks: activations, norms, masks, rotary, KV cache, attention, MLPs,
// decoder layers / models, time embeddings. One translation unit on purpose (each unit that
// includes libtorch costs ~12-18 s to compile); the headers stay one concept each.
#include <cmath>
#include <limits>
#include <numbers>
#include <string>

#include "fluxvla/core/array.h"
#include "fluxvla/core/check.h"
#include "fluxvla/models/activation.h"
#include "fluxvla/models/attention.h"
#include "fluxvla/models/attention_mask.h"
#include "fluxvla/models/decoder.h"
#include "fluxvla/models/kv_cache.h"
#include "fluxvla/models/mlp.h"
#include "fluxvla/models/norm.h"
#include "fluxvla/models/rotary.h"
#include "fluxvla/models/time_embedding.h"

namespace fluxvla::models {
namespace {

std::string sizes_str(const torch::Tensor& t) {
  if (!t.defined()) return "<undefined>";
  const auto sizes = t.sizes();
  return shape_to_string(Shape(sizes.begin(), sizes.end()));
}

// The lowest finite value of a float dtype (torch.finfo(dtype).min).
double lowest_finite(torch::Dtype dtype) {
  switch (dtype) {
    case torch::kFloat64: return std::numeric_limits<double>::lowest();
    case torch::kFloat32: return std::numeric_limits<float>::lowest();
    case torch::kBFloat16: return static_cast<double>(std::numeric_limits<c10::BFloat16>::lowest());
    case torch::kFloat16: return static_cast<double>(std::numeric_limits<c10::Half>::lowest());
    default:
      throw InvalidArgument(fmt::format("attention bias: dtype {} is not floating", c10::toString(dtype)));
  }
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Activations

torch::Tensor apply_activation(Activation activation, const torch::Tensor& x) {
  switch (activation) {
    case Activation::kSilu: return torch::silu(x);
    case Activation::kGeluTanh: return torch::gelu(x, "tanh");
    case Activation::kGelu: return torch::gelu(x);
    case Activation::kRelu: return torch::relu(x);
    case Activation::kIdentity: return x;
  }
  return x;
}

Activation activation_from_name(std::string_view name) {
  if (name == "silu" || name == "swish") return Activation::kSilu;
  if (name == "gelu_pytorch_tanh" || name == "gelu_tanh" || name == "gelu_new") return Activation::kGeluTanh;
  if (name == "gelu") return Activation::kGelu;
  if (name == "relu") return Activation::kRelu;
  if (name == "identity" || name == "linear") return Activation::kIdentity;
  throw InvalidArgument(fmt::format(
      "unknown activation '{}' (valid: silu, swish, gelu_pytorch_tanh, gelu_tanh, gelu_new, gelu, relu, "
      "identity, linear)",
      name));
}

std::string_view activation_name(Activation activation) {
  switch (activation) {
    case Activation::kSilu: return "silu";
    case Activation::kGeluTanh: return "gelu_pytorch_tanh";
    case Activation::kGelu: return "gelu";
    case Activation::kRelu: return "relu";
    case Activation::kIdentity: return "identity";
  }
  return "?";
}

// ---------------------------------------------------------------------------------------------
// Norms

// Statistics dtype: float32 for 16-bit and float32 inputs (as HF), float64 for float64.
torch::Dtype compute_dtype(const torch::Tensor& x) {
  return x.scalar_type() == torch::kFloat64 ? torch::kFloat64 : torch::kFloat32;
}

torch::Tensor rms_normalize(const torch::Tensor& x, double eps) {
  const auto xf = x.to(compute_dtype(x));
  const auto variance = xf.pow(2).mean(-1, /*keepdim=*/true);
  return (xf * torch::rsqrt(variance + eps)).to(x.scalar_type());
}

RMSNormImpl::RMSNormImpl(const RMSNormOptions& options) : options_(options) {
  FLUXVLA_THROW_UNLESS(options.dim > 0, InvalidArgument, "RMSNorm: dim = {}: must be > 0", options.dim);
  const bool gemma = options.scale == RMSNormScale::kOnePlusWeight;
  weight = register_parameter("weight", gemma ? torch::zeros({options.dim}) : torch::ones({options.dim}));
}

torch::Tensor RMSNormImpl::forward(const torch::Tensor& x) {
  FLUXVLA_THROW_UNLESS(x.dim() >= 1 && x.size(-1) == options_.dim, InvalidArgument,
                       "RMSNorm: input {} does not end in dim {}", sizes_str(x), options_.dim);
  const auto xf = x.to(compute_dtype(x));
  const auto normed = xf * torch::rsqrt(xf.pow(2).mean(-1, true) + options_.eps);
  if (options_.scale == RMSNormScale::kOnePlusWeight) {
    // GemmaRMSNorm: multiply in float32, then cast.
    return (normed * (1.0 + weight.to(compute_dtype(x)))).to(x.scalar_type());
  }
  // LlamaRMSNorm: cast to the input dtype, then multiply by the weight.
  return weight * normed.to(x.scalar_type());
}

AdaptiveNormImpl::AdaptiveNormImpl(const AdaptiveNormOptions& options) : options_(options) {
  FLUXVLA_THROW_UNLESS(options.dim > 0 && options.cond_dim > 0, InvalidArgument,
                       "AdaptiveNorm: dim = {}, cond_dim = {}: both must be > 0", options.dim,
                       options.cond_dim);
  const int64_t k = options.with_gate ? 3 : 2;
  linear = register_module("linear", Linear(options.cond_dim, k * options.dim));
  if (options.zero_init) {
    torch::NoGradGuard no_grad;
    linear->weight.zero_();
    linear->bias.zero_();
  }
}

AdaptiveNormOutput AdaptiveNormImpl::forward(const torch::Tensor& x, const torch::Tensor& cond) {
  FLUXVLA_THROW_UNLESS((x.dim() == 2 || x.dim() == 3) && x.size(-1) == options_.dim, InvalidArgument,
                       "AdaptiveNorm: x {} must be [B, L, {}] or [B, {}]", sizes_str(x), options_.dim,
                       options_.dim);
  const bool per_token = cond.dim() == 3 && x.dim() == 3 && cond.size(1) == x.size(1);
  FLUXVLA_THROW_UNLESS(
      (cond.dim() == 2 || per_token) && cond.size(0) == x.size(0) && cond.size(-1) == options_.cond_dim,
      InvalidArgument, "AdaptiveNorm: cond {} must be [{}, {}] or [{}, L, {}] (x {})", sizes_str(cond),
      x.size(0), options_.cond_dim, x.size(0), options_.cond_dim, sizes_str(x));
  auto modulation = linear(apply_activation(options_.cond_activation, cond));
  if (x.dim() == 3 && !per_token) modulation = modulation.unsqueeze(1);  // [B, 1, kD]
  const auto parts = modulation.chunk(options_.with_gate ? 3 : 2, -1);
  torch::Tensor normed;
  if (options_.norm == NormKind::kRMSNorm) {
    normed = rms_normalize(x, options_.eps);
  } else {
    const auto xf = x.to(compute_dtype(x));
    normed = torch::layer_norm(xf, {options_.dim}, {}, {}, options_.eps).to(x.scalar_type());
  }
  AdaptiveNormOutput out;
  out.x = normed * (1 + parts[0]) + parts[1];
  if (options_.with_gate) out.gate = parts[2];
  return out;
}

// ---------------------------------------------------------------------------------------------
// Masks

torch::Tensor positions_from_valid(const torch::Tensor& valid) {
  return (valid.to(torch::kLong).cumsum(1) - 1).clamp_min(0);
}

torch::Tensor make_block_attention_mask(const torch::Tensor& padding, const torch::Tensor& block_starts,
                                        int64_t query_length) {
  FLUXVLA_THROW_UNLESS(block_starts.dim() == 1 || block_starts.dim() == 2, InvalidArgument,
                       "attention mask: block_starts {} must be [S] or [B, S]", sizes_str(block_starts));
  auto starts = block_starts.dim() == 1 ? block_starts.unsqueeze(0) : block_starts;
  const int64_t key_length = starts.size(1);
  int64_t batch = starts.size(0);
  if (padding.defined()) {
    FLUXVLA_THROW_UNLESS(
        padding.dim() == 2 && padding.size(1) == key_length && (batch == 1 || padding.size(0) == batch),
        InvalidArgument, "attention mask: padding {} does not match block_starts {}", sizes_str(padding),
        sizes_str(block_starts));
    batch = padding.size(0);
  }
  FLUXVLA_THROW_UNLESS(query_length >= 0 && query_length <= key_length, InvalidArgument,
                       "attention mask: query_length {} outside [0, key_length {}]", query_length,
                       key_length);
  const auto ids = starts.to(torch::kInt64).ne(0).to(torch::kInt64).cumsum(1).expand({batch, key_length});
  const auto query_ids = ids.slice(1, key_length - query_length, key_length);  // [B, Lq]
  auto mask = ids.unsqueeze(1).le(query_ids.unsqueeze(2));                     // [B, Lq, S]
  if (padding.defined()) mask = mask.logical_and(padding.ne(0).unsqueeze(1));
  return mask.contiguous();
}

torch::Tensor make_attention_mask(const torch::Tensor& padding, int64_t batch, int64_t key_length,
                                  int64_t query_length, const AttentionMaskOptions& options) {
  FLUXVLA_THROW_UNLESS(key_length >= 0, InvalidArgument, "attention mask: key_length {} < 0", key_length);
  if (padding.defined()) {
    FLUXVLA_THROW_UNLESS(padding.dim() == 2 && padding.size(1) == key_length, InvalidArgument,
                         "attention mask: padding {} must be [B, {}]", sizes_str(padding), key_length);
    batch = padding.size(0);
  }
  FLUXVLA_THROW_UNLESS(batch > 0, InvalidArgument, "attention mask: batch {} must be > 0", batch);
  auto starts = torch::zeros({key_length}, torch::kInt64);
  switch (options.pattern) {
    case AttentionPattern::kBidirectional: break;
    case AttentionPattern::kCausal: starts.fill_(1); break;
    case AttentionPattern::kPrefix: {
      const int64_t p = options.prefix_length;
      FLUXVLA_THROW_UNLESS(p >= 0 && p <= key_length, InvalidArgument,
                           "attention mask: prefix_length {} outside [0, key_length {}]", p, key_length);
      if (p < key_length) {
        if (options.suffix_causal) {
          starts.slice(0, p, key_length).fill_(1);
        } else {
          starts[p] = 1;
        }
      }
      break;
    }
  }
  auto mask = make_block_attention_mask(padding, starts, query_length);
  if (!padding.defined() && mask.size(0) != batch) mask = mask.expand({batch, -1, -1}).contiguous();
  return mask;
}

torch::Tensor attention_bias_from_mask(const torch::Tensor& mask, torch::Dtype dtype) {
  FLUXVLA_THROW_UNLESS(mask.dim() == 3, InvalidArgument, "attention bias: mask {} must be [B, Lq, S]",
                       sizes_str(mask));
  const auto options = torch::TensorOptions().dtype(dtype).device(mask.device());
  const double lowest = lowest_finite(dtype);
  auto bias = torch::zeros(mask.sizes(), options).masked_fill(mask.logical_not(), lowest);
  return bias.unsqueeze(1);
}

// ---------------------------------------------------------------------------------------------
// Rotary

RotaryEmbedding::RotaryEmbedding(const RotaryOptions& options) : options_(options) {
  FLUXVLA_THROW_UNLESS(options.head_dim > 0 && options.head_dim % 2 == 0, InvalidArgument,
                       "rotary: head_dim = {}: must be even and > 0", options.head_dim);
  FLUXVLA_THROW_UNLESS(options.theta > 0, InvalidArgument, "rotary: theta = {}: must be > 0", options.theta);
  // As HF: arange(0, dim, 2) / dim in float32, theta^that, reciprocal.
  const auto exponents = torch::arange(0, options.head_dim, 2, torch::kInt64).to(torch::kFloat32) /
                         static_cast<float>(options.head_dim);
  inv_freq_ = 1.0 / torch::pow(static_cast<float>(options.theta), exponents);
}

std::pair<torch::Tensor, torch::Tensor> RotaryEmbedding::cos_sin(const torch::Tensor& positions,
                                                                 torch::Dtype dtype) const {
  FLUXVLA_THROW_UNLESS(positions.dim() == 2, InvalidArgument, "rotary: positions {} must be [B, L]",
                       sizes_str(positions));
  const auto freqs = positions.to(torch::kFloat32).unsqueeze(-1) * inv_freq_.to(positions.device());
  const auto emb = torch::cat({freqs, freqs}, -1);  // [B, L, Dh]
  return {emb.cos().to(dtype), emb.sin().to(dtype)};
}

torch::Tensor rotate_half(const torch::Tensor& x) {
  const int64_t half = x.size(-1) / 2;
  return torch::cat({-x.slice(-1, half, x.size(-1)), x.slice(-1, 0, half)}, -1);
}

torch::Tensor apply_rotary(const torch::Tensor& x, const torch::Tensor& cos, const torch::Tensor& sin) {
  const auto c = cos.unsqueeze(1);  // [B, 1, L, Dh]
  const auto s = sin.unsqueeze(1);
  return x * c + rotate_half(x) * s;
}

// ---------------------------------------------------------------------------------------------
// KV cache

KVCache::KVCache(int64_t num_layers) {
  FLUXVLA_THROW_UNLESS(num_layers > 0, InvalidArgument, "KVCache: num_layers = {}: must be > 0", num_layers);
  keys_.resize(static_cast<size_t>(num_layers));
  values_.resize(static_cast<size_t>(num_layers));
}

void KVCache::check_layer(int64_t layer) const {
  FLUXVLA_THROW_UNLESS(layer >= 0 && layer < num_layers(), InvalidArgument,
                       "KVCache: layer {} outside [0, {})", layer, num_layers());
}

int64_t KVCache::length(int64_t layer) const {
  check_layer(layer);
  const auto& k = keys_[static_cast<size_t>(layer)];
  return k.defined() ? k.size(2) : 0;
}

const torch::Tensor& KVCache::keys(int64_t layer) const {
  check_layer(layer);
  return keys_[static_cast<size_t>(layer)];
}

const torch::Tensor& KVCache::values(int64_t layer) const {
  check_layer(layer);
  return values_[static_cast<size_t>(layer)];
}

void KVCache::clear() {
  for (auto& k : keys_) k = torch::Tensor();
  for (auto& v : values_) v = torch::Tensor();
}

std::pair<torch::Tensor, torch::Tensor> KVCache::update(int64_t layer, const torch::Tensor& k,
                                                        const torch::Tensor& v) {
  check_layer(layer);
  auto& ck = keys_[static_cast<size_t>(layer)];
  auto& cv = values_[static_cast<size_t>(layer)];
  torch::Tensor all_k = k, all_v = v;
  if (ck.defined()) {
    FLUXVLA_THROW_UNLESS(k.size(0) == ck.size(0) && k.size(1) == ck.size(1) && k.size(3) == ck.size(3),
                         InvalidArgument, "KVCache layer {}: new keys {} do not match cached {}", layer,
                         sizes_str(k), sizes_str(ck));
    all_k = torch::cat({ck, k}, 2);
    all_v = torch::cat({cv, v}, 2);
  }
  if (mode_ == KVCacheMode::kAppend) {
    ck = all_k;
    cv = all_v;
  }
  return {all_k, all_v};
}

// ---------------------------------------------------------------------------------------------
// Attention

AttentionOptions AttentionOptions::resolved() const {
  AttentionOptions o = *this;
  FLUXVLA_THROW_UNLESS(o.hidden_size > 0 && o.num_heads > 0, InvalidArgument,
                       "attention: hidden_size = {}, num_heads = {}: both must be > 0", o.hidden_size,
                       o.num_heads);
  if (o.num_kv_heads == 0) o.num_kv_heads = o.num_heads;
  if (o.head_dim == 0) {
    FLUXVLA_THROW_UNLESS(o.hidden_size % o.num_heads == 0, InvalidArgument,
                         "attention: hidden_size {} is not a multiple of num_heads {} (set head_dim)",
                         o.hidden_size, o.num_heads);
    o.head_dim = o.hidden_size / o.num_heads;
  }
  FLUXVLA_THROW_UNLESS(o.num_kv_heads > 0 && o.num_heads % o.num_kv_heads == 0, InvalidArgument,
                       "attention: num_heads {} is not a multiple of num_kv_heads {}", o.num_heads,
                       o.num_kv_heads);
  return o;
}

AttentionImpl::AttentionImpl(const AttentionOptions& options) : options_(options.resolved()) {
  const auto& o = options_;
  const auto linear = [](int64_t in, int64_t out, bool bias) {
    return Linear(torch::nn::LinearOptions(in, out).bias(bias));
  };
  q_proj = register_module("q_proj", linear(o.hidden_size, o.num_heads * o.head_dim, o.qkv_bias));
  k_proj = register_module("k_proj", linear(o.hidden_size, o.num_kv_heads * o.head_dim, o.qkv_bias));
  v_proj = register_module("v_proj", linear(o.hidden_size, o.num_kv_heads * o.head_dim, o.qkv_bias));
  out_proj = register_module(o.out_proj_name, linear(o.num_heads * o.head_dim, o.hidden_size, o.out_bias));
  if (o.use_rotary) rotary_.emplace(RotaryOptions{o.head_dim, o.rope_theta});
}

torch::Tensor dot_product_attention(const torch::Tensor& q, const torch::Tensor& k, const torch::Tensor& v,
                                    const torch::Tensor& bias, double scale) {
  const int64_t batch = q.size(0), heads = q.size(1), length = q.size(2), head_dim = q.size(3);
  const int64_t kv_heads = k.size(1), kv_length = k.size(2);
  FLUXVLA_THROW_UNLESS(kv_heads > 0 && heads % kv_heads == 0, InvalidArgument,
                       "attention: {} query heads are not a multiple of {} kv heads", heads, kv_heads);
  torch::Tensor kr = k, vr = v;
  if (kv_heads != heads) {
    // HF repeat_kv: kv head h serves query heads h*n .. h*n + n - 1.
    const int64_t n = heads / kv_heads;
    kr = k.unsqueeze(2)
             .expand({batch, kv_heads, n, kv_length, head_dim})
             .reshape({batch, heads, kv_length, head_dim});
    vr = v.unsqueeze(2)
             .expand({batch, kv_heads, n, kv_length, head_dim})
             .reshape({batch, heads, kv_length, head_dim});
  }
  auto scores = torch::matmul(q, kr.transpose(2, 3)) * scale;  // [B, H, L, S]
  if (bias.defined()) {
    FLUXVLA_THROW_UNLESS(bias.size(-1) == kv_length && bias.size(-2) == length, InvalidArgument,
                         "attention: mask covers {} queries x {} keys, attention has {} x {}", bias.size(-2),
                         bias.size(-1), length, kv_length);
    scores = scores + bias;
  }
  // HF: softmax in float32 (float64 stays float64), then back to the input dtype.
  const auto softmax_dtype = q.scalar_type() == torch::kFloat64 ? torch::kFloat64 : torch::kFloat32;
  const auto weights = torch::softmax(scores, -1, softmax_dtype).to(q.scalar_type());
  return torch::matmul(weights, vr);
}

torch::Tensor AttentionImpl::forward(const torch::Tensor& x, const torch::Tensor& mask,
                                     const torch::Tensor& positions, KVCache* cache, int64_t layer) {
  const auto& o = options_;
  FLUXVLA_THROW_UNLESS(x.dim() == 3 && x.size(2) == o.hidden_size, InvalidArgument,
                       "attention: input {} must be [B, L, {}]", sizes_str(x), o.hidden_size);
  const int64_t batch = x.size(0), length = x.size(1);
  auto q = q_proj(x).view({batch, length, o.num_heads, o.head_dim}).transpose(1, 2);
  auto k = k_proj(x).view({batch, length, o.num_kv_heads, o.head_dim}).transpose(1, 2);
  auto v = v_proj(x).view({batch, length, o.num_kv_heads, o.head_dim}).transpose(1, 2);
  const int64_t past = cache ? cache->length(layer) : 0;
  if (rotary_) {
    torch::Tensor pos = positions;
    if (!pos.defined()) {
      pos = torch::arange(past, past + length, torch::TensorOptions().dtype(torch::kInt64).device(x.device()))
                .unsqueeze(0)
                .expand({batch, length});
    }
    FLUXVLA_THROW_UNLESS(pos.dim() == 2 && pos.size(0) == batch && pos.size(1) == length, InvalidArgument,
                         "attention: positions {} must be [{}, {}]", sizes_str(pos), batch, length);
    const auto [cos, sin] = rotary_->cos_sin(pos, x.scalar_type());
    q = apply_rotary(q, cos, sin);
    k = apply_rotary(k, cos, sin);
  }
  if (cache) std::tie(k, v) = cache->update(layer, k, v);
  torch::Tensor bias;
  if (mask.defined()) {
    FLUXVLA_THROW_UNLESS(mask.dim() == 3 && (mask.size(0) == batch || mask.size(0) == 1) &&
                             mask.size(1) == length && mask.size(2) == k.size(2),
                         InvalidArgument, "attention: mask {} must be [{}, {}, {}] ({} cached + {} new keys)",
                         sizes_str(mask), batch, length, k.size(2), past, length);
    bias = attention_bias_from_mask(mask, x.scalar_type());
  }
  const double scale = o.scale.value_or(1.0 / std::sqrt(static_cast<double>(o.head_dim)));
  auto out = dot_product_attention(q, k, v, bias, scale);  // [B, H, L, Dh]
  out = out.transpose(1, 2).reshape({batch, length, o.num_heads * o.head_dim});
  return out_proj(out);
}

// ---------------------------------------------------------------------------------------------
// MLPs

MlpImpl::MlpImpl(const MlpOptions& options) : options_(options) {
  if (options_.out_features == 0) options_.out_features = options_.in_features;
  FLUXVLA_THROW_UNLESS(options_.in_features > 0 && options_.hidden_features > 0, InvalidArgument,
                       "Mlp: in_features = {}, hidden_features = {}: both must be > 0", options_.in_features,
                       options_.hidden_features);
  fc1 = register_module(
      "fc1",
      Linear(torch::nn::LinearOptions(options_.in_features, options_.hidden_features).bias(options_.bias)));
  fc2 = register_module(
      "fc2",
      Linear(torch::nn::LinearOptions(options_.hidden_features, options_.out_features).bias(options_.bias)));
}

torch::Tensor MlpImpl::forward(const torch::Tensor& x) {
  return fc2(apply_activation(options_.activation, fc1(x)));
}

GatedMlpImpl::GatedMlpImpl(const GatedMlpOptions& options) : options_(options) {
  FLUXVLA_THROW_UNLESS(options.hidden_size > 0 && options.intermediate_size > 0, InvalidArgument,
                       "GatedMlp: hidden_size = {}, intermediate_size = {}: both must be > 0",
                       options.hidden_size, options.intermediate_size);
  const auto linear = [&](int64_t in, int64_t out) {
    return Linear(torch::nn::LinearOptions(in, out).bias(options.bias));
  };
  gate_proj = register_module("gate_proj", linear(options.hidden_size, options.intermediate_size));
  up_proj = register_module("up_proj", linear(options.hidden_size, options.intermediate_size));
  down_proj = register_module("down_proj", linear(options.intermediate_size, options.hidden_size));
}

torch::Tensor GatedMlpImpl::forward(const torch::Tensor& x) {
  return down_proj(apply_activation(options_.activation, gate_proj(x)) * up_proj(x));
}

// ---------------------------------------------------------------------------------------------
// Decoder

DecoderFamily decoder_family_from_name(std::string_view name) {
  if (name == "llama") return DecoderFamily::kLlama;
  if (name == "gemma") return DecoderFamily::kGemma;
  if (name == "qwen2") return DecoderFamily::kQwen2;
  throw InvalidArgument(fmt::format("unknown decoder family '{}' (valid: gemma, llama, qwen2)", name));
}

DecoderFamily decoder_family_option(std::string_view name) {
  try {
    return decoder_family_from_name(name);
  } catch (const InvalidArgument&) {
    throw ConfigError(
        fmt::format("decoder_family = '{}': unknown decoder family (valid: gemma, llama, qwen2)", name));
  }
}

DecoderLayerOptions& DecoderLayerOptions::apply_family(DecoderFamily family) {
  norm_scale = family == DecoderFamily::kGemma ? RMSNormScale::kOnePlusWeight : RMSNormScale::kWeight;
  activation = family == DecoderFamily::kGemma ? Activation::kGeluTanh : Activation::kSilu;
  qkv_bias = family == DecoderFamily::kQwen2;
  return *this;
}

DecoderModelOptions& DecoderModelOptions::apply_family(DecoderFamily family) {
  layer.apply_family(family);
  scale_embeddings = family == DecoderFamily::kGemma;
  return *this;
}

DecoderLayerImpl::DecoderLayerImpl(const DecoderLayerOptions& options) : options_(options) {
  AttentionOptions attention;
  attention.hidden_size = options.hidden_size;
  attention.num_heads = options.num_heads;
  attention.num_kv_heads = options.num_kv_heads;
  attention.head_dim = options.head_dim;
  attention.qkv_bias = options.qkv_bias;
  attention.rope_theta = options.rope_theta;
  self_attn = register_module("self_attn", Attention(attention));
  mlp = register_module("mlp", GatedMlp(GatedMlpOptions{options.hidden_size, options.intermediate_size,
                                                        options.activation, false}));
  const RMSNormOptions norm{options.hidden_size, options.rms_norm_eps, options.norm_scale};
  input_layernorm = register_module("input_layernorm", RMSNorm(norm));
  post_attention_layernorm = register_module("post_attention_layernorm", RMSNorm(norm));
}

torch::Tensor DecoderLayerImpl::forward(const torch::Tensor& x, const torch::Tensor& mask,
                                        const torch::Tensor& positions, KVCache* cache, int64_t layer) {
  const auto h = x + self_attn(input_layernorm(x), mask, positions, cache, layer);
  return h + mlp(post_attention_layernorm(h));
}

DecoderModelImpl::DecoderModelImpl(const DecoderModelOptions& options) : options_(options) {
  FLUXVLA_THROW_UNLESS(options.vocab_size > 0 && options.num_layers > 0, InvalidArgument,
                       "DecoderModel: vocab_size = {}, num_layers = {}: both must be > 0", options.vocab_size,
                       options.num_layers);
  embed_tokens =
      register_module("embed_tokens", torch::nn::Embedding(options.vocab_size, options.layer.hidden_size));
  layers = register_module("layers", torch::nn::ModuleList());
  for (int64_t i = 0; i < options.num_layers; ++i) layers->push_back(DecoderLayer(options.layer));
  norm = register_module("norm", RMSNorm(RMSNormOptions{options.layer.hidden_size, options.layer.rms_norm_eps,
                                                        options.layer.norm_scale}));
}

torch::Tensor DecoderModelImpl::embed(const torch::Tensor& ids) {
  auto e = embed_tokens(ids);
  if (options_.scale_embeddings) {
    // GemmaModel: normalizer = tensor(hidden_size ** 0.5, dtype=hidden_states.dtype).
    const auto normalizer =
        torch::tensor(std::sqrt(static_cast<double>(options_.layer.hidden_size)), torch::kFloat64)
            .to(e.dtype());
    e = e * normalizer;
  }
  return e;
}

torch::Tensor DecoderModelImpl::forward(const torch::Tensor& embeddings, const torch::Tensor& mask,
                                        const torch::Tensor& positions, KVCache* cache) {
  FLUXVLA_THROW_UNLESS(embeddings.dim() == 3 && embeddings.size(2) == options_.layer.hidden_size,
                       InvalidArgument, "DecoderModel: embeddings {} must be [B, L, {}]",
                       sizes_str(embeddings), options_.layer.hidden_size);
  FLUXVLA_THROW_UNLESS(!cache || cache->num_layers() == options_.num_layers, InvalidArgument,
                       "DecoderModel: cache has {} layers, model {}", cache ? cache->num_layers() : 0,
                       options_.num_layers);
  const int64_t batch = embeddings.size(0), length = embeddings.size(1);
  const int64_t past = cache ? cache->length(0) : 0;
  torch::Tensor m = mask;
  if (!m.defined()) m = make_attention_mask({}, batch, past + length, length, {AttentionPattern::kCausal});
  torch::Tensor pos = positions;
  if (!pos.defined()) {
    pos = torch::arange(past, past + length,
                        torch::TensorOptions().dtype(torch::kInt64).device(embeddings.device()))
              .unsqueeze(0)
              .expand({batch, length});
  }
  auto h = embeddings;
  for (int64_t i = 0; i < options_.num_layers; ++i) {
    h = layers[static_cast<size_t>(i)]->as<DecoderLayer>()->forward(h, m, pos, cache, i);
  }
  return norm(h);
}

// ---------------------------------------------------------------------------------------------
// Time embedding

SinusoidalEmbeddingOptions SinusoidalEmbeddingOptions::pi0(int64_t dim, double min_period,
                                                           double max_period) {
  SinusoidalEmbeddingOptions o;
  o.dim = dim;
  o.base_frequency = 2.0 * std::numbers::pi / min_period;
  o.frequency_ratio = min_period / max_period;
  o.denominator_shift = 1.0;
  o.cos_first = false;
  return o;
}

SinusoidalEmbeddingOptions SinusoidalEmbeddingOptions::diffusers(int64_t dim, bool flip_sin_to_cos,
                                                                 double downscale_freq_shift,
                                                                 double max_period, double scale) {
  SinusoidalEmbeddingOptions o;
  o.dim = dim;
  o.base_frequency = scale;
  o.frequency_ratio = 1.0 / max_period;
  o.denominator_shift = downscale_freq_shift;
  o.cos_first = flip_sin_to_cos;
  return o;
}

torch::Tensor sinusoidal_embedding(const torch::Tensor& t, const SinusoidalEmbeddingOptions& options) {
  FLUXVLA_THROW_UNLESS(options.dim > 0 && options.dim % 2 == 0, InvalidArgument,
                       "sinusoidal embedding: dim = {}: must be even and > 0", options.dim);
  const int64_t half = options.dim / 2;
  const double denominator = static_cast<double>(half) - options.denominator_shift;
  FLUXVLA_THROW_UNLESS(denominator > 0 || half == 1, InvalidArgument,
                       "sinusoidal embedding: half dim {} - denominator_shift {} must be > 0", half,
                       options.denominator_shift);
  FLUXVLA_THROW_UNLESS(t.dim() == 1, InvalidArgument, "sinusoidal embedding: t {} must be [B]", sizes_str(t));
  const auto k = torch::arange(half, torch::TensorOptions().dtype(torch::kFloat64).device(t.device()));
  const auto exponent = denominator > 0 ? k / denominator : torch::zeros_like(k);
  const auto omega = options.base_frequency * torch::pow(options.frequency_ratio, exponent);  // [half]
  const auto arg = t.to(torch::kFloat64).unsqueeze(1) * omega.unsqueeze(0);                   // [B, half]
  const auto out =
      options.cos_first ? torch::cat({arg.cos(), arg.sin()}, 1) : torch::cat({arg.sin(), arg.cos()}, 1);
  return out.to(torch::kFloat32);
}

}  // namespace fluxvla::models

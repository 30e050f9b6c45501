// MixtureTransformer and ExpertLayer (action_expert.h): the pi0 / pi0.5 VLM + action-expert
// transformer with per-layer shared attention, its cached prefix / suffix path and the joint pass.
#include "fluxvla/models/action_expert.h"

#include <cmath>

#include "fluxvla/core/check.h"
#include "fluxvla/core/error.h"
#include "fluxvla/models/attention_mask.h"
#include "fluxvla/models/rotary.h"

namespace fluxvla::models {

ExpertLayerImpl::ExpertLayerImpl(const DecoderLayerOptions& vlm, const ActionExpertOptions& expert) {
  AttentionOptions attention;
  attention.hidden_size = expert.hidden_size;
  attention.num_heads = vlm.num_heads;
  attention.num_kv_heads = vlm.num_kv_heads;
  attention.head_dim = vlm.head_dim > 0 ? vlm.head_dim : vlm.hidden_size / vlm.num_heads;
  attention.qkv_bias = vlm.qkv_bias;
  attention.rope_theta = vlm.rope_theta;
  self_attn = register_module("self_attn", Attention(attention));
  mlp = register_module(
      "mlp", GatedMlp(GatedMlpOptions{expert.hidden_size, expert.intermediate_size, vlm.activation, false}));
  if (expert.cond_dim > 0) {
    AdaptiveNormOptions o;
    o.dim = expert.hidden_size;
    o.cond_dim = expert.cond_dim;
    o.norm = NormKind::kRMSNorm;
    o.eps = vlm.rms_norm_eps;
    o.with_gate = true;
    input_adaptive_norm = register_module("input_layernorm", AdaptiveNorm(o));
    post_attention_adaptive_norm = register_module("post_attention_layernorm", AdaptiveNorm(o));
  } else {
    const RMSNormOptions norm{expert.hidden_size, vlm.rms_norm_eps, vlm.norm_scale};
    input_layernorm = register_module("input_layernorm", RMSNorm(norm));
    post_attention_layernorm = register_module("post_attention_layernorm", RMSNorm(norm));
  }
}

std::pair<torch::Tensor, torch::Tensor> ExpertLayerImpl::norm(bool second, const torch::Tensor& x,
                                                              const torch::Tensor& cond) {
  if (input_adaptive_norm) {
    FLUXVLA_THROW_UNLESS(cond.defined(), InvalidArgument, "expert layer: adaptive norms need a condition");
    AdaptiveNormOutput n = (second ? post_attention_adaptive_norm : input_adaptive_norm)->forward(x, cond);
    return {n.x, n.gate};
  }
  return {(second ? post_attention_layernorm : input_layernorm)->forward(x), torch::Tensor()};
}

std::pair<torch::Tensor, torch::Tensor> ExpertLayerImpl::pre_attention(const torch::Tensor& x,
                                                                       const torch::Tensor& cond) {
  return norm(false, x, cond);
}

torch::Tensor ExpertLayerImpl::post_attention(const torch::Tensor& x, const torch::Tensor& attention_out,
                                              const torch::Tensor& attention_gate,
                                              const torch::Tensor& cond) {
  const torch::Tensor h = x + (attention_gate.defined() ? attention_gate * attention_out : attention_out);
  const auto [n, gate] = norm(true, h, cond);
  const torch::Tensor m = mlp(n);
  return h + (gate.defined() ? gate * m : m);
}

torch::Tensor ExpertLayerImpl::forward(const torch::Tensor& x, const torch::Tensor& cond,
                                       const torch::Tensor& mask, const torch::Tensor& positions,
                                       KVCache* cache, int64_t layer) {
  const auto [n, gate] = pre_attention(x, cond);
  return post_attention(x, self_attn(n, mask, positions, cache, layer), gate, cond);
}

MixtureTransformerImpl::MixtureTransformerImpl(const DecoderModelOptions& vlm_options,
                                               const ActionExpertOptions& expert_options)
    : vlm_options_(vlm_options), expert_options_(expert_options) {
  FLUXVLA_THROW_UNLESS(expert_options.hidden_size > 0 && expert_options.intermediate_size > 0,
                       InvalidArgument, "action expert: hidden_size {} and intermediate_size {} must be > 0",
                       expert_options.hidden_size, expert_options.intermediate_size);
  vlm = register_module("vlm", DecoderModel(vlm_options));
  expert_holder_ = register_module("expert", std::make_shared<torch::nn::Module>());
  expert = expert_holder_->register_module("layers", torch::nn::ModuleList());
  for (int64_t i = 0; i < vlm_options.num_layers; ++i)
    expert->push_back(ExpertLayer(vlm_options.layer, expert_options));
  if (expert_options.cond_dim > 0) {
    AdaptiveNormOptions o;
    o.dim = expert_options.hidden_size;
    o.cond_dim = expert_options.cond_dim;
    o.norm = NormKind::kRMSNorm;
    o.eps = vlm_options.layer.rms_norm_eps;
    expert_adaptive_norm = expert_holder_->register_module("norm", AdaptiveNorm(o));
  } else {
    expert_norm = expert_holder_->register_module(
        "norm", RMSNorm(RMSNormOptions{expert_options.hidden_size, vlm_options.layer.rms_norm_eps,
                                       vlm_options.layer.norm_scale}));
  }
}

KVCache MixtureTransformerImpl::encode_prefix(const torch::Tensor& prefix,
                                              const torch::Tensor& prefix_valid) {
  const int64_t b = prefix.size(0), p = prefix.size(1);
  KVCache cache(vlm_options_.num_layers);
  const torch::Tensor mask =
      make_attention_mask(prefix_valid, b, p, p, AttentionMaskOptions{AttentionPattern::kBidirectional});
  vlm->forward(prefix, mask, positions_from_valid(prefix_valid), &cache);
  return cache;
}

SuffixAttention MixtureTransformerImpl::suffix_attention(const torch::Tensor& prefix_valid,
                                                         const torch::Tensor& suffix_block_starts) const {
  FLUXVLA_THROW_UNLESS(
      suffix_block_starts.dim() == 1 && suffix_block_starts.size(0) > 0 &&
          suffix_block_starts[0].item<int64_t>() != 0,
      InvalidArgument,
      "action expert: suffix_block_starts must be [S] and open a block at 0 (the prefix never "
      "attends to the suffix)");
  const int64_t b = prefix_valid.size(0), p = prefix_valid.size(1), s = suffix_block_starts.size(0);
  const torch::Tensor padding =
      torch::cat({prefix_valid.to(torch::kBool), torch::ones({b, s}, torch::kBool)}, 1);
  const torch::Tensor starts =
      torch::cat({torch::zeros({p}, torch::kLong), suffix_block_starts.to(torch::kLong)});
  SuffixAttention out;
  out.mask = make_block_attention_mask(padding, starts, s);
  out.positions =
      prefix_valid.to(torch::kLong).sum(1, /*keepdim=*/true) + torch::arange(s, torch::kLong).unsqueeze(0);
  out.prefix_length = p;
  return out;
}

torch::Tensor MixtureTransformerImpl::final_norm(const torch::Tensor& x, const torch::Tensor& cond) {
  return expert_adaptive_norm ? expert_adaptive_norm->forward(x, cond).x : expert_norm->forward(x);
}

torch::Tensor MixtureTransformerImpl::decode_suffix(const torch::Tensor& suffix, const torch::Tensor& cond,
                                                    const torch::Tensor& prefix_valid,
                                                    const torch::Tensor& suffix_block_starts,
                                                    KVCache& cache) {
  return decode_suffix(suffix, cond, suffix_attention(prefix_valid, suffix_block_starts), cache);
}

torch::Tensor MixtureTransformerImpl::decode_suffix(const torch::Tensor& suffix, const torch::Tensor& cond,
                                                    const SuffixAttention& attention, KVCache& cache) {
  const int64_t s = suffix.size(1);
  FLUXVLA_THROW_UNLESS(
      attention.mask.defined() && attention.mask.size(-2) == s && attention.mask.size(0) == suffix.size(0),
      InvalidArgument, "action expert: the suffix is [{}, {}] tokens, its attention was built for [{}, {}]",
      suffix.size(0), s, attention.mask.defined() ? attention.mask.size(0) : 0,
      attention.mask.defined() ? attention.mask.size(-2) : 0);
  FLUXVLA_THROW_UNLESS(
      cache.num_layers() == vlm_options_.num_layers && cache.length(0) == attention.prefix_length,
      InvalidArgument, "action expert: the cache holds {} positions of {} layers, the prefix {} of {}",
      cache.length(0), cache.num_layers(), attention.prefix_length, vlm_options_.num_layers);
  const KVCacheMode mode = cache.mode();
  cache.set_mode(KVCacheMode::kReadOnly);
  torch::Tensor h = suffix;
  for (int64_t i = 0; i < vlm_options_.num_layers; ++i) {
    h = expert[static_cast<size_t>(i)]->as<ExpertLayer>()->forward(h, cond, attention.mask,
                                                                   attention.positions, &cache, i);
  }
  cache.set_mode(mode);
  return final_norm(h, cond);
}

torch::Tensor MixtureTransformerImpl::forward_joint(const torch::Tensor& prefix,
                                                    const torch::Tensor& prefix_valid,
                                                    const torch::Tensor& suffix, const torch::Tensor& cond,
                                                    const torch::Tensor& suffix_block_starts) {
  const int64_t b = prefix.size(0), p = prefix.size(1), s = suffix.size(1);
  const DecoderLayerOptions& lo = vlm_options_.layer;
  const int64_t heads = lo.num_heads, kv_heads = lo.num_kv_heads > 0 ? lo.num_kv_heads : lo.num_heads;
  const int64_t head_dim = lo.head_dim > 0 ? lo.head_dim : lo.hidden_size / lo.num_heads;
  // Full mask [B, P + S, P + S]: the prefix rows from the block form too (all prefix flags 0).
  const torch::Tensor padding =
      torch::cat({prefix_valid.to(torch::kBool), torch::ones({b, s}, torch::kBool)}, 1);
  const torch::Tensor starts =
      torch::cat({torch::zeros({p}, torch::kLong), suffix_block_starts.to(torch::kLong)});
  const torch::Tensor bias =
      attention_bias_from_mask(make_block_attention_mask(padding, starts, p + s), prefix.scalar_type());
  const torch::Tensor positions = positions_from_valid(padding);
  const RotaryEmbedding rotary(RotaryOptions{head_dim, lo.rope_theta});
  const auto [cos, sin] = rotary.cos_sin(positions, prefix.scalar_type());
  auto heads_of = [&](const torch::Tensor& t, int64_t n) {
    return t.view({b, t.size(1), n, head_dim}).transpose(1, 2);
  };
  torch::Tensor hp = prefix, hs = suffix;
  for (int64_t i = 0; i < vlm_options_.num_layers; ++i) {
    auto vl = vlm->layers[static_cast<size_t>(i)]->as<DecoderLayer>();
    auto el = expert[static_cast<size_t>(i)]->as<ExpertLayer>();
    const torch::Tensor np = vl->input_layernorm(hp);
    const auto [ns, gate] = el->pre_attention(hs, cond);
    torch::Tensor q = torch::cat(
        {heads_of(vl->self_attn->q_proj(np), heads), heads_of(el->self_attn->q_proj(ns), heads)}, 2);
    torch::Tensor k = torch::cat(
        {heads_of(vl->self_attn->k_proj(np), kv_heads), heads_of(el->self_attn->k_proj(ns), kv_heads)}, 2);
    const torch::Tensor v = torch::cat(
        {heads_of(vl->self_attn->v_proj(np), kv_heads), heads_of(el->self_attn->v_proj(ns), kv_heads)}, 2);
    q = apply_rotary(q, cos, sin);
    k = apply_rotary(k, cos, sin);
    const double scale =
        vl->self_attn->options().scale.value_or(1.0 / std::sqrt(static_cast<double>(head_dim)));
    const torch::Tensor out =
        dot_product_attention(q, k, v, bias, scale).transpose(1, 2).reshape({b, p + s, heads * head_dim});
    const torch::Tensor hp_mid = hp + vl->self_attn->out_proj(out.narrow(1, 0, p));
    hp = hp_mid + vl->mlp(vl->post_attention_layernorm(hp_mid));
    hs = el->post_attention(hs, el->self_attn->out_proj(out.narrow(1, p, s)), gate, cond);
  }
  return final_norm(hs, cond);
}

}  // namespace fluxvla::models

// MixtureTransformer: a VLM decoder and an action expert of equal depth that share attention in
// every layer (the pi0 / pi0.5 "mixture of transformers", seed section 3.3 family 2).
//
// Tokens: a prefix [B, P, D_vlm] (image and language tokens) runs through the VLM's decoder layers;
// a suffix [B, S, D_exp] (state, noisy actions) runs through the expert's layers. In layer l both
// project their own q / k / v (same heads, kv heads and head_dim, so the keys live in one space),
// attention runs over the concatenation under one block mask, and each part continues with its own
// o_proj, MLP and norms. Mask (block form of attention_mask.h): the prefix is one bidirectional
// block that never sees the suffix; the suffix sees every valid prefix token and, among itself,
// the blocks that `suffix_block_starts` opens (pi0: [state: 1, first action: 1, other actions: 0];
// pi0.5: [first action: 1, others: 0]). Rotary positions: cumsum(valid) - 1 over prefix then
// suffix (padding does not advance the position).
//
// Because the prefix never attends to the suffix, its keys and values do not depend on the suffix:
// encode_prefix() computes them once into a KVCache and decode_suffix() runs the expert against
// that cache (read-only) — for every denoising step at inference, and for the training step too
// (gradients flow through the cached tensors into the VLM). forward_joint() is the uncached joint
// computation (the form openpi trains with); tests check both agree.
//
// Expert normalization: RMSNorm (pi0), or adaptive RMSNorm with a gated residual conditioned on a
// per-token vector `cond` [B, S, C] (pi0.5's adaRMS on the time embedding):
//   n, gate = adaRMS(x, cond); x = x + gate * attn(n); n, gate = adaRMS(x, cond); x = x + gate * mlp(n)
// and the expert's final norm is adaptive without a gate.
// Parameter names: vlm.{embed_tokens, layers.N.*, norm} (decoder.h; the VLM's final norm and its
// last MLP are unused by the suffix), expert.layers.N.{self_attn.*, mlp.*, input_layernorm.*,
// post_attention_layernorm.*}, expert.norm.*.
// Thread-safety: a torch module; one thread at a time. A KVCache belongs to one call sequence.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <utility>

#include "fluxvla/models/attention.h"
#include "fluxvla/models/decoder.h"
#include "fluxvla/models/kv_cache.h"
#include "fluxvla/models/mlp.h"
#include "fluxvla/models/norm.h"

namespace fluxvla::models {

struct ActionExpertOptions {
  int64_t hidden_size = 0;        // D_exp
  int64_t intermediate_size = 0;  // of the expert's gated MLP
  int64_t cond_dim = 0;           // > 0: adaptive RMSNorm on cond [B, S, cond_dim] (pi0.5)
};

class ExpertLayerImpl : public torch::nn::Module {
 public:
  // Attention geometry (heads, kv heads, head_dim, rope_theta), norm convention and activation
  // come from the VLM layer, sizes from `expert`.
  ExpertLayerImpl(const DecoderLayerOptions& vlm_layer, const ActionExpertOptions& expert);
  // x [B, S, D_exp]; cond [B, S, C] or undefined; mask / positions / cache / layer as Attention.
  torch::Tensor forward(const torch::Tensor& x, const torch::Tensor& cond, const torch::Tensor& mask,
                        const torch::Tensor& positions, KVCache* cache, int64_t layer);
  // The two halves of forward, for the joint computation: (normalized x, gate or undefined).
  std::pair<torch::Tensor, torch::Tensor> pre_attention(const torch::Tensor& x, const torch::Tensor& cond);
  torch::Tensor post_attention(const torch::Tensor& x, const torch::Tensor& attention_out,
                               const torch::Tensor& attention_gate, const torch::Tensor& cond);

  Attention self_attn{nullptr};
  GatedMlp mlp{nullptr};
  RMSNorm input_layernorm{nullptr}, post_attention_layernorm{nullptr};               // pi0
  AdaptiveNorm input_adaptive_norm{nullptr}, post_attention_adaptive_norm{nullptr};  // pi0.5

 private:
  std::pair<torch::Tensor, torch::Tensor> norm(bool second, const torch::Tensor& x,
                                               const torch::Tensor& cond);
};
TORCH_MODULE(ExpertLayer);

// The suffix's attention inputs for one prefix: the block mask [B, S, P + S] bool and the rotary
// positions [B, S] int64 (they depend on the prefix padding and the block layout only, not on the
// suffix values). Built once per prefix by suffix_attention() and reused by every decode_suffix()
// call against that prefix's cache (every denoising step).
struct SuffixAttention {
  torch::Tensor mask;
  torch::Tensor positions;
  int64_t prefix_length = 0;  // P
};

class MixtureTransformerImpl : public torch::nn::Module {
 public:
  // Throws InvalidArgument when a size is not positive.
  MixtureTransformerImpl(const DecoderModelOptions& vlm, const ActionExpertOptions& expert);

  // prefix [B, P, D_vlm] (already embedded: vlm->embed() for language), prefix_valid [B, P] bool.
  // Returns the per-layer keys / values of the prefix (KVCache, append mode while filling).
  KVCache encode_prefix(const torch::Tensor& prefix, const torch::Tensor& prefix_valid);
  // prefix_valid [B, P] bool; suffix_block_starts [S] int64 (see the file comment; a block must
  // open at 0). Throws InvalidArgument otherwise.
  SuffixAttention suffix_attention(const torch::Tensor& prefix_valid,
                                   const torch::Tensor& suffix_block_starts) const;
  // suffix [B, S, D_exp]; cond [B, S, C] (adaptive expert) or undefined; `attention` from
  // suffix_attention() for this prefix; `cache` from encode_prefix (used read-only; its mode is
  // restored on return). Returns the expert's final hidden states [B, S, D_exp]. Throws
  // InvalidArgument when the suffix, attention and cache do not fit together.
  torch::Tensor decode_suffix(const torch::Tensor& suffix, const torch::Tensor& cond,
                              const SuffixAttention& attention, KVCache& cache);
  // The same, building the attention inputs for this one call.
  torch::Tensor decode_suffix(const torch::Tensor& suffix, const torch::Tensor& cond,
                              const torch::Tensor& prefix_valid, const torch::Tensor& suffix_block_starts,
                              KVCache& cache);
  // Joint, uncached: both parts through all layers at once. Returns the expert's final hidden
  // states [B, S, D_exp] (equal to decode_suffix(encode_prefix(...)) up to float rounding).
  torch::Tensor forward_joint(const torch::Tensor& prefix, const torch::Tensor& prefix_valid,
                              const torch::Tensor& suffix, const torch::Tensor& cond,
                              const torch::Tensor& suffix_block_starts);

  DecoderModel vlm{nullptr};
  torch::nn::ModuleList expert{nullptr};  // ExpertLayer x num_layers, registered as expert.layers
  RMSNorm expert_norm{nullptr};
  AdaptiveNorm expert_adaptive_norm{nullptr};

 private:
  torch::Tensor final_norm(const torch::Tensor& x, const torch::Tensor& cond);

  DecoderModelOptions vlm_options_;
  ActionExpertOptions expert_options_;
  std::shared_ptr<torch::nn::Module> expert_holder_;
};
TORCH_MODULE(MixtureTransformer);

}  // namespace fluxvla::models

// Multi-head / grouped-query self-attention with optional rotary embeddings and KV cache.
//
// Mirrors HF's LlamaAttention / GemmaAttention / Qwen2Attention (q_proj, k_proj, v_proj, o_proj;
// rotary on q and k; num_key_value_heads < num_attention_heads = GQA, 1 = MQA) and
// SiglipAttention (q_proj, k_proj, v_proj, out_proj, all with bias, no rotary): set
// out_proj_name = "out_proj", qkv_bias = out_bias = true, use_rotary = false.
// Math as HF's eager path: scores = q k^T * scale + bias(mask); softmax in float32 (float64 inputs: float64),
// cast back to the input dtype; no dropout (inference and deterministic training).
//
// Parameters ([out, in] like nn.Linear):
//   q_proj.weight [H*Dh, D]   k_proj.weight [Hkv*Dh, D]   v_proj.weight [Hkv*Dh, D]
//   <out_proj_name>.weight [D, H*Dh]   (+ .bias when qkv_bias / out_bias)
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <optional>
#include <string>

#include "fluxvla/models/kv_cache.h"
#include "fluxvla/models/linear.h"
#include "fluxvla/models/rotary.h"

namespace fluxvla::models {

struct AttentionOptions {
  int64_t hidden_size = 0;               // D
  int64_t num_heads = 0;                 // H
  int64_t num_kv_heads = 0;              // Hkv; 0 = num_heads. num_heads must be a multiple.
  int64_t head_dim = 0;                  // Dh; 0 = hidden_size / num_heads (Gemma sets it explicitly)
  bool qkv_bias = false;                 // Qwen2, SigLIP: true
  bool out_bias = false;                 // SigLIP: true
  std::string out_proj_name = "o_proj";  // SigLIP: "out_proj"
  bool use_rotary = true;
  double rope_theta = 10000.0;
  std::optional<double> scale;  // score scale; default 1/sqrt(head_dim)

  // Resolved values (num_kv_heads / head_dim defaults applied). Throws InvalidArgument on
  // inconsistent sizes.
  AttentionOptions resolved() const;
};

class AttentionImpl : public torch::nn::Module {
 public:
  explicit AttentionImpl(const AttentionOptions& options);

  // x [B, L, D] float. mask: bool [B, L, S] (make_attention_mask; S = cached + L) or undefined
  // (everyone attends everyone). positions: [B, L] integer for rotary, or undefined
  // (cache->length(layer) + arange(L)). cache: optional, see KVCache; layer indexes it.
  // Returns [B, L, D]. Throws InvalidArgument on shape mismatches.
  torch::Tensor forward(const torch::Tensor& x, const torch::Tensor& mask = {},
                        const torch::Tensor& positions = {}, KVCache* cache = nullptr, int64_t layer = 0);
  const AttentionOptions& options() const { return options_; }

  Linear q_proj{nullptr}, k_proj{nullptr}, v_proj{nullptr}, out_proj{nullptr};

 private:
  AttentionOptions options_;
  std::optional<RotaryEmbedding> rotary_;
};
TORCH_MODULE(Attention);

// Scaled dot-product attention on already projected heads, HF eager semantics.
// q [B, H, L, Dh], k / v [B, Hkv, S, Dh] (H a multiple of Hkv; kv heads repeated as HF's
// repeat_kv), bias [B, 1, L, S] additive or undefined. Returns [B, H, L, Dh].
torch::Tensor dot_product_attention(const torch::Tensor& q, const torch::Tensor& k, const torch::Tensor& v,
                                    const torch::Tensor& bias, double scale);

}  // namespace fluxvla::models

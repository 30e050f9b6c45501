// Pre-norm decoder-only transformer: HF LlamaDecoderLayer / GemmaDecoderLayer / Qwen2DecoderLayer
// and LlamaModel / GemmaModel / Qwen2Model (embed_tokens, layers.N, norm; no lm_head).
//
// Layer: h = x + self_attn(input_layernorm(x)); out = h + mlp(post_attention_layernorm(h)).
// Parameter names (per layer, under "layers.N."):
//   self_attn.{q_proj,k_proj,v_proj,o_proj}.weight (+ q/k/v .bias for Qwen2)
//   mlp.{gate_proj,up_proj,down_proj}.weight
//   input_layernorm.weight, post_attention_layernorm.weight
// Model: embed_tokens.weight [V, D], norm.weight [D].
// Family differences (DecoderFamily): Gemma uses (1 + w) RMSNorm, gelu_pytorch_tanh and scales
// token embeddings by sqrt(D) (in the embedding dtype); Llama / Qwen2 use w RMSNorm and SiLU;
// Qwen2 has q/k/v biases. No sliding window (Qwen2 use_sliding_window, Gemma 2) and no
// attention-logit soft-capping yet.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <string_view>

#include "fluxvla/models/attention.h"
#include "fluxvla/models/kv_cache.h"
#include "fluxvla/models/mlp.h"
#include "fluxvla/models/norm.h"

namespace fluxvla::models {

enum class DecoderFamily { kLlama, kGemma, kQwen2 };
// "llama" | "gemma" | "qwen2"; throws InvalidArgument otherwise.
DecoderFamily decoder_family_from_name(std::string_view name);
// The same for a config option named `decoder_family`: throws ConfigError
// "decoder_family = '<name>': unknown decoder family (valid: gemma, llama, qwen2)".
DecoderFamily decoder_family_option(std::string_view name);

struct DecoderLayerOptions {
  int64_t hidden_size = 0;
  int64_t intermediate_size = 0;
  int64_t num_heads = 0;
  int64_t num_kv_heads = 0;  // 0 = num_heads
  int64_t head_dim = 0;      // 0 = hidden_size / num_heads
  double rms_norm_eps = 1e-6;
  double rope_theta = 10000.0;
  RMSNormScale norm_scale = RMSNormScale::kWeight;
  Activation activation = Activation::kSilu;
  bool qkv_bias = false;

  // Family defaults for norm_scale, activation and qkv_bias (sizes left as they are).
  DecoderLayerOptions& apply_family(DecoderFamily family);
};

class DecoderLayerImpl : public torch::nn::Module {
 public:
  explicit DecoderLayerImpl(const DecoderLayerOptions& options);
  // x [B, L, D]; mask, positions, cache, layer as Attention::forward. Returns [B, L, D].
  torch::Tensor forward(const torch::Tensor& x, const torch::Tensor& mask = {},
                        const torch::Tensor& positions = {}, KVCache* cache = nullptr, int64_t layer = 0);
  const DecoderLayerOptions& options() const { return options_; }

  Attention self_attn{nullptr};
  GatedMlp mlp{nullptr};
  RMSNorm input_layernorm{nullptr}, post_attention_layernorm{nullptr};

 private:
  DecoderLayerOptions options_;
};
TORCH_MODULE(DecoderLayer);

struct DecoderModelOptions {
  DecoderLayerOptions layer;
  int64_t vocab_size = 0;
  int64_t num_layers = 0;
  bool scale_embeddings = false;  // Gemma: embed(ids) * sqrt(hidden_size)

  DecoderModelOptions& apply_family(DecoderFamily family);
};

class DecoderModelImpl : public torch::nn::Module {
 public:
  explicit DecoderModelImpl(const DecoderModelOptions& options);
  // ids [B, L] int64 -> [B, L, D] (scaled for Gemma, like HF GemmaModel's inputs_embeds path).
  torch::Tensor embed(const torch::Tensor& ids);
  // embeddings [B, L, D] (from embed(), or any other tokens: image features, actions) through all
  // layers and the final norm. mask bool [B, L, S] (S = cache length + L) or undefined = causal
  // without padding. positions [B, L] or undefined (cache length + arange(L)).
  // cache: KVCache with num_layers layers or null. Returns the last hidden state [B, L, D].
  torch::Tensor forward(const torch::Tensor& embeddings, const torch::Tensor& mask = {},
                        const torch::Tensor& positions = {}, KVCache* cache = nullptr);
  const DecoderModelOptions& options() const { return options_; }

  torch::nn::Embedding embed_tokens{nullptr};
  torch::nn::ModuleList layers{nullptr};
  RMSNorm norm{nullptr};

 private:
  DecoderModelOptions options_;
};
TORCH_MODULE(DecoderModel);

}  // namespace fluxvla::models

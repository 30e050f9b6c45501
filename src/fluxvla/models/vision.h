// Vision transformer blocks, SigLIP layout (HF SiglipVisionTransformer, as used by PaliGemma /
// pi0 / SmolVLA): patch embedding conv + learned position embedding, pre-norm encoder layers,
// final post_layernorm. No attention-pooling head (PaliGemma and pi0 use the token sequence; load
// HF checkpoints with the "vision_model.head." names ignored) and no position interpolation.
//
// Parameter names (HF SiglipVisionModel prefixes all of them with "vision_model."):
//   embeddings.patch_embedding.{weight [D, C, P, P], bias [D]}
//   embeddings.position_embedding.weight [N, D]        N = (image_size / patch_size)^2
//   encoder.layers.N.{layer_norm1, layer_norm2}.{weight, bias}
//   encoder.layers.N.self_attn.{q_proj, k_proj, v_proj, out_proj}.{weight, bias}
//   encoder.layers.N.mlp.{fc1, fc2}.{weight, bias}
//   post_layernorm.{weight, bias}
#pragma once

#include <torch/torch.h>

#include <cstdint>

#include "fluxvla/models/activation.h"
#include "fluxvla/models/attention.h"
#include "fluxvla/models/mlp.h"

namespace fluxvla::models {

struct PatchEmbeddingOptions {
  int64_t in_channels = 3;
  int64_t patch_size = 16;
  int64_t embed_dim = 0;
  bool bias = true;
};

// ViT patch embedding: a stride = kernel = patch_size conv (parameters `weight`, `bias` directly,
// so it names like HF's nn.Conv2d `patch_embedding`). pixels [B, C, H, W] float (H, W multiples of
// patch_size) -> tokens [B, (H/P)*(W/P), D], row-major over patches.
class PatchEmbeddingImpl : public torch::nn::Module {
 public:
  explicit PatchEmbeddingImpl(const PatchEmbeddingOptions& options);
  torch::Tensor forward(const torch::Tensor& pixels);
  const PatchEmbeddingOptions& options() const { return options_; }

  torch::Tensor weight, bias;

 private:
  PatchEmbeddingOptions options_;
};
TORCH_MODULE(PatchEmbedding);

struct VisionTransformerOptions {
  int64_t hidden_size = 768;
  int64_t intermediate_size = 3072;
  int64_t num_layers = 12;
  int64_t num_heads = 12;
  int64_t num_channels = 3;
  int64_t image_size = 224;
  int64_t patch_size = 16;
  double layer_norm_eps = 1e-6;
  Activation activation = Activation::kGeluTanh;  // SiglipVisionConfig hidden_act
  int64_t num_patches() const { return (image_size / patch_size) * (image_size / patch_size); }
};

// SiglipVisionEmbeddings.
class VisionEmbeddingsImpl : public torch::nn::Module {
 public:
  explicit VisionEmbeddingsImpl(const VisionTransformerOptions& options);
  // pixels [B, C, image_size, image_size] -> [B, N, D].
  torch::Tensor forward(const torch::Tensor& pixels);

  PatchEmbedding patch_embedding{nullptr};
  torch::nn::Embedding position_embedding{nullptr};
};
TORCH_MODULE(VisionEmbeddings);

// SiglipEncoderLayer: h = x + self_attn(layer_norm1(x)); out = h + mlp(layer_norm2(h)).
class VisionEncoderLayerImpl : public torch::nn::Module {
 public:
  explicit VisionEncoderLayerImpl(const VisionTransformerOptions& options);
  // x [B, N, D]; mask bool [B, N, N] or undefined (bidirectional).
  torch::Tensor forward(const torch::Tensor& x, const torch::Tensor& mask = {});

  torch::nn::LayerNorm layer_norm1{nullptr}, layer_norm2{nullptr};
  Attention self_attn{nullptr};
  Mlp mlp{nullptr};
};
TORCH_MODULE(VisionEncoderLayer);

// SiglipVisionTransformer without head.
class VisionTransformerImpl : public torch::nn::Module {
 public:
  explicit VisionTransformerImpl(const VisionTransformerOptions& options);
  // pixels [B, C, image_size, image_size] float32 (normalized as the checkpoint expects; SigLIP:
  // (x/255 - 0.5) / 0.5) -> last_hidden_state [B, N, D] after post_layernorm.
  torch::Tensor forward(const torch::Tensor& pixels);
  const VisionTransformerOptions& options() const { return options_; }

  VisionEmbeddings embeddings{nullptr};
  std::shared_ptr<torch::nn::Module> encoder;  // holds `layers`
  torch::nn::ModuleList layers{nullptr};       // == encoder->layers
  torch::nn::LayerNorm post_layernorm{nullptr};

 private:
  VisionTransformerOptions options_;
};
TORCH_MODULE(VisionTransformer);

}  // namespace fluxvla::models

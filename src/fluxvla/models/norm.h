// Normalization blocks: RMSNorm (Llama / Qwen2 / Gemma conventions) and adaptive (time-
// conditioned) RMSNorm / LayerNorm. Plain LayerNorm is torch::nn::LayerNorm (parameters `weight`,
// `bias`, as HF's nn.LayerNorm).
//
// All take x [..., D] of any float dtype; statistics are computed in float32 (float64 for float64
// inputs) and the result is cast back to x's dtype (as HF does for bfloat16 / float16 weights).
#pragma once

#include <torch/torch.h>

#include <cstdint>

#include "fluxvla/models/activation.h"
#include "fluxvla/models/linear.h"

namespace fluxvla::models {

// How the learned scale is applied after x / rms(x).
enum class RMSNormScale {
  kWeight,         // w * x_hat, w initialized to 1: LlamaRMSNorm, Qwen2RMSNorm (cast to x's dtype, then * w)
  kOnePlusWeight,  // (1 + w) * x_hat, w initialized to 0: GemmaRMSNorm (multiplied in float32, then cast)
};

struct RMSNormOptions {
  int64_t dim = 0;
  double eps = 1e-6;  // LlamaConfig / GemmaConfig rms_norm_eps default
  RMSNormScale scale = RMSNormScale::kWeight;
};

// Parameter: `weight` [dim]. Mirrors LlamaRMSNorm / Qwen2RMSNorm / GemmaRMSNorm.
class RMSNormImpl : public torch::nn::Module {
 public:
  explicit RMSNormImpl(const RMSNormOptions& options);
  // x [..., dim] -> same shape and dtype.
  torch::Tensor forward(const torch::Tensor& x);
  const RMSNormOptions& options() const { return options_; }

  torch::Tensor weight;

 private:
  RMSNormOptions options_;
};
TORCH_MODULE(RMSNorm);

// x / sqrt(mean(x^2, -1) + eps) in float32, cast back to x's dtype. No learned scale.
torch::Tensor rms_normalize(const torch::Tensor& x, double eps);

enum class NormKind { kRMSNorm, kLayerNorm };

struct AdaptiveNormOptions {
  int64_t dim = 0;       // D of x
  int64_t cond_dim = 0;  // C of the conditioning vector (e.g. a time embedding)
  NormKind norm = NormKind::kRMSNorm;
  double eps = 1e-6;
  bool with_gate = false;  // also produce a residual gate (adaLN-Zero / pi0.5 adaRMS)
  // Applied to the conditioning vector before the modulation linear: diffusers' AdaLayerNorm
  // (GR00T's DiT) uses SiLU; openpi's pi0.5 adaRMS feeds the (already activated) time MLP output
  // directly (kIdentity).
  Activation cond_activation = Activation::kIdentity;
  // Zero-initialize the modulation linear, so the block starts as the plain norm (and gate 0).
  bool zero_init = true;
};

struct AdaptiveNormOutput {
  torch::Tensor x;     // norm(x) * (1 + scale) + shift, shape and dtype of the input
  torch::Tensor gate;  // [B, 1, D] ([B, L, D] per token, [B, D] for 2-d x) when with_gate, else undefined
};

// Adaptive normalization: a linear `linear` maps cond [B, C] to (scale, shift[, gate]), each
// [B, D], in that order along the last dimension ([B, 2D] or [B, 3D]); x is normalized without
// affine parameters and modulated as norm(x) * (1 + scale) + shift. Mirrors diffusers'
// AdaLayerNorm (GR00T action head, order scale, shift) and openpi pi0.5's adaptive RMSNorm
// (scale, shift, gate). Parameters: `linear.weight` [k*D, C], `linear.bias` [k*D].
class AdaptiveNormImpl : public torch::nn::Module {
 public:
  explicit AdaptiveNormImpl(const AdaptiveNormOptions& options);
  // x [B, L, D] or [B, D]; cond [B, C], or [B, L, C] for per-token conditioning of x [B, L, D]
  // (e.g. per-position flow times). Throws InvalidArgument on shape mismatch.
  AdaptiveNormOutput forward(const torch::Tensor& x, const torch::Tensor& cond);
  const AdaptiveNormOptions& options() const { return options_; }

  Linear linear{nullptr};

 private:
  AdaptiveNormOptions options_;
};
TORCH_MODULE(AdaptiveNorm);

}  // namespace fluxvla::models

// Rotary position embeddings, HF's convention (LlamaRotaryEmbedding, default rope_type):
//   inv_freq[k] = 1 / theta^(2k / head_dim), k = 0 .. head_dim/2 - 1   (float32)
//   angle[p, k] = position[p] * inv_freq[k];  emb = cat(angle, angle)   [.., head_dim]
//   rotate_half(x) = cat(-x[..., d/2:], x[..., :d/2])
//   x_rot = x * cos(emb) + rotate_half(x) * sin(emb)
// The "half split" pairing (dimension k with k + d/2), not the interleaved pairing of the original
// RoFormer / Meta Llama checkpoints (HF's conversion script permutes q/k weights for that).
// Used by Llama, Gemma, Qwen2 (and PaliGemma's / pi0's Gemma). No scaling variants (linear,
// dynamic NTK, llama3, yarn) yet.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <utility>

namespace fluxvla::models {

struct RotaryOptions {
  int64_t head_dim = 0;    // even
  double theta = 10000.0;  // rope_theta (Llama 2 / Gemma 10000, Qwen2 1e6 in released checkpoints)
};

// Stateless (HF's inv_freq is a non-persistent buffer, absent from checkpoints).
class RotaryEmbedding {
 public:
  explicit RotaryEmbedding(const RotaryOptions& options);
  // positions [B, L] integer -> (cos, sin), each [B, L, head_dim] of `dtype` (computed in float32).
  std::pair<torch::Tensor, torch::Tensor> cos_sin(const torch::Tensor& positions, torch::Dtype dtype) const;
  const RotaryOptions& options() const { return options_; }
  const torch::Tensor& inv_freq() const { return inv_freq_; }  // [head_dim / 2] float32

 private:
  RotaryOptions options_;
  torch::Tensor inv_freq_;
};

torch::Tensor rotate_half(const torch::Tensor& x);
// x [B, H, L, Dh]; cos, sin [B, L, Dh] -> [B, H, L, Dh].
torch::Tensor apply_rotary(const torch::Tensor& x, const torch::Tensor& cos, const torch::Tensor& sin);

}  // namespace fluxvla::models

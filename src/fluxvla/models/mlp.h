// Feed-forward blocks.
//   Mlp       fc1 -> act -> fc2 (with bias): SiglipMLP, ViT / DiT MLPs.
//   GatedMlp  down_proj(act(gate_proj(x)) * up_proj(x)) (no bias): LlamaMLP, GemmaMLP, Qwen2MLP.
// x [..., D] -> [..., D_out].
#pragma once

#include <torch/torch.h>

#include <cstdint>

#include "fluxvla/models/activation.h"
#include "fluxvla/models/linear.h"

namespace fluxvla::models {

struct MlpOptions {
  int64_t in_features = 0;
  int64_t hidden_features = 0;
  int64_t out_features = 0;  // 0 = in_features
  Activation activation = Activation::kGeluTanh;
  bool bias = true;
};

// Parameters: fc1.{weight [hidden, in], bias}, fc2.{weight [out, hidden], bias}.
class MlpImpl : public torch::nn::Module {
 public:
  explicit MlpImpl(const MlpOptions& options);
  torch::Tensor forward(const torch::Tensor& x);
  const MlpOptions& options() const { return options_; }

  Linear fc1{nullptr}, fc2{nullptr};

 private:
  MlpOptions options_;
};
TORCH_MODULE(Mlp);

struct GatedMlpOptions {
  int64_t hidden_size = 0;
  int64_t intermediate_size = 0;
  Activation activation = Activation::kSilu;  // Gemma: kGeluTanh
  bool bias = false;
};

// Parameters: gate_proj.weight [I, D], up_proj.weight [I, D], down_proj.weight [D, I].
class GatedMlpImpl : public torch::nn::Module {
 public:
  explicit GatedMlpImpl(const GatedMlpOptions& options);
  torch::Tensor forward(const torch::Tensor& x);
  const GatedMlpOptions& options() const { return options_; }

  Linear gate_proj{nullptr}, up_proj{nullptr}, down_proj{nullptr};

 private:
  GatedMlpOptions options_;
};
TORCH_MODULE(GatedMlp);

}  // namespace fluxvla::models

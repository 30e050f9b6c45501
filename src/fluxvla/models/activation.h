// Elementwise activations by name, as HF configs spell them (`hidden_act`, `hidden_activation`).
//   kSilu      "silu" / "swish"           Llama, Qwen2 gated MLP
//   kGeluTanh  "gelu_pytorch_tanh"        Gemma gated MLP, SigLIP MLP (tanh approximation)
//   kGelu      "gelu"                     exact erf GELU
//   kRelu      "relu"
//   kIdentity  "identity" / "linear"
#pragma once

#include <torch/torch.h>

#include <string>
#include <string_view>

namespace fluxvla::models {

enum class Activation { kSilu, kGeluTanh, kGelu, kRelu, kIdentity };

torch::Tensor apply_activation(Activation activation, const torch::Tensor& x);
// Throws InvalidArgument listing the valid names.
Activation activation_from_name(std::string_view name);
std::string_view activation_name(Activation activation);

}  // namespace fluxvla::models

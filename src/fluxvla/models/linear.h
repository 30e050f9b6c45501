// models::Linear: torch::nn::Linear (same parameters `weight` [out, in] / `bias` [out], same
// initialization and forward) plus an optional LoRA adapter, so every block built on it can be
// adapted by name without a parallel "LoRA version" of the block.
//
// LoRA (Hu et al. 2021; the names and scaling of HF peft's LoraLayer, so adapters map onto peft
// checkpoints):
//   y = x W^T + b + (alpha / r) * B(A(dropout(x)))
//   lora_A.weight [r, in]   Kaiming-uniform (a = sqrt(5)), as nn.Linear and peft
//   lora_B.weight [out, r]  zeros, so an adapted model starts equal to the base model
// Enabling an adapter freezes `weight` and `bias`; only lora_A / lora_B train. merge() folds
// the adapter into `weight` (W + (alpha / r) B A, computed in float64) and removes it; the merged
// layer computes the same function up to float rounding (dropout aside: it is identity in eval).
//
// Thread-safety: a torch module; adapt / merge before sharing across threads.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <string>
#include <vector>

#include "fluxvla/models/weights.h"

namespace fluxvla::models {

struct LoraOptions {
  // Which linear layers get an adapter. A target without '.' or wildcard matches every layer whose
  // own name (the last path component) equals it, like peft's target_modules ("q_proj"); otherwise
  // it is a whole-path pattern of the module names (weights.h wildcards: `*` one path component,
  // `**` anything), e.g. "decoder.layers.*.self_attn.q_proj".
  std::vector<std::string> targets;
  int64_t rank = 0;  // r; 0 = no LoRA
  double alpha = 16.0;
  double dropout = 0.0;  // on the adapter's input, training mode only

  bool enabled() const { return rank > 0; }
  double scale() const { return alpha / static_cast<double>(rank); }
  template <class V>
  void visit(V& v) {
    v.field("targets", &targets,
            "Linear layers to adapt: a layer name ('q_proj': every layer so named) or a path pattern "
            "('decoder.layers.*.mlp.up_proj').");
    v.field("rank", &rank, "LoRA rank r (0: no LoRA).");
    v.field("alpha", &alpha, "LoRA alpha; the adapter output is scaled by alpha / r.");
    v.field("dropout", &dropout, "Dropout on the adapter input during training.");
  }
  // ConfigError: rank < 0, rank > 0 without targets, alpha not finite, dropout outside [0, 1).
  void validate() const;
};

class LinearImpl : public torch::nn::LinearImpl {
 public:
  using torch::nn::LinearImpl::LinearImpl;

  // x [..., in] -> [..., out].
  torch::Tensor forward(const torch::Tensor& x);

  // Registers lora_A / lora_B (see the file comment) and freezes weight / bias. Throws
  // InvalidArgument when rank < 1 or an adapter is already present.
  void enable_lora(int64_t rank, double alpha, double dropout);
  // Folds the adapter into weight and unregisters lora_A / lora_B; weight / bias get back the
  // requires_grad they had before enable_lora. No-op without an adapter.
  void merge_lora();
  bool has_lora() const { return static_cast<bool>(lora_A); }

  torch::nn::Linear lora_A{nullptr}, lora_B{nullptr};

 private:
  double lora_scale_ = 0;
  double lora_dropout_ = 0;
  bool weight_was_trainable_ = true;
  bool bias_was_trainable_ = true;
};
TORCH_MODULE(Linear);

// Per-category linear layer (GR00T's CategorySpecificLinear: one weight set per embodiment):
//   y[b] = x[b] W[c_b] + bias[c_b]
// Parameters: weight [E, in, out] (note: input-major, as GR00T), bias [E, out]; initialized as
// GR00T: weight 0.02 * N(0, 1), bias 0. forward(x [B, ..., in], categories [B] int64 in [0, E))
// -> [B, ..., out]; throws InvalidArgument on a category out of range (naming it) or a shape
// mismatch.
class CategoryLinearImpl : public torch::nn::Module {
 public:
  CategoryLinearImpl(int64_t categories, int64_t in_features, int64_t out_features);
  torch::Tensor forward(const torch::Tensor& x, const torch::Tensor& categories);
  int64_t num_categories() const { return weight.size(0); }

  torch::Tensor weight, bias;
};
TORCH_MODULE(CategoryLinear);

// Adds an adapter to every models::Linear under `root` that a target selects. Returns the adapted
// module names (sorted as named_modules()). Throws ConfigError when a target selects no linear
// layer (listing some of the module's linear layer names) or selects a module that is not a
// models::Linear. No-op (returns {}) when !options.enabled().
std::vector<std::string> apply_lora(torch::nn::Module& root, const LoraOptions& options);

// merge_lora() on every adapted layer under `root`; returns how many were merged.
int64_t merge_lora(torch::nn::Module& root);

// The same merge on saved tensors (a checkpoint of an adapted model): for every
// "<p>.lora_A.weight" / "<p>.lora_B.weight" pair, "<p>.weight" += scale * B A (float64, cast back
// to the weight's dtype) and the pair is dropped. Returns the merged state (other tensors shared,
// not copied). Throws InvalidArgument naming the tensor when a pair is incomplete, the base weight
// is missing, or the shapes disagree.
StateDict merge_lora_state_dict(const StateDict& state, double scale);

}  // namespace fluxvla::models

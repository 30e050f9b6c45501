// FlowHead: the replaceable action head of FlowMatchingPolicy (issue 6 family 1, "VLM features +
// replaceable flow head"), its own registry category. A head predicts the flow velocity of a noisy
// action chunk given the policy's context tokens:
//
//   velocity(x [B, H, D_a], t [B, H], ctx [B, N, W], ctx_mask [B, N] bool (true = attend),
//            embodiment [B] int64 or undefined) -> [B, H, D_a]
//
// BuildArgs: FlowHeadGeometry (chunk size, context width W, number of embodiments; with two or
// more, the head's action encoder and velocity decoder are per-embodiment CategoryLinear layers).
// Registered heads (flow_matching_policy.cc):
//   CrossAttentionFlowHead  H action tokens (+ position, + per-token time embedding or adaLN-Zero
//                           on it), `depth` pre-norm blocks of self-attention, cross-attention to
//                           the context and an MLP (GR00T's DiT pattern).
//   MlpFlowHead             per action token: action + position + time + the masked mean of the
//                           context, through an MLP (no attention; a small baseline head).
// Thread-safety: torch modules; one thread at a time.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <string_view>
#include <tuple>

namespace fluxvla::models {

struct FlowHeadGeometry {
  int64_t horizon = 0;
  int64_t action_dim = 0;
  int64_t context_width = 0;
  int64_t embodiments = 0;  // < 2: shared encoder / decoder
};

class FlowHead : public torch::nn::Module {
 public:
  static constexpr std::string_view kRegistryCategory = "FlowHead";
  using BuildArgs = std::tuple<const FlowHeadGeometry&>;

  virtual torch::Tensor velocity(const torch::Tensor& x, const torch::Tensor& t, const torch::Tensor& ctx,
                                 const torch::Tensor& ctx_mask, const torch::Tensor& embodiment) = 0;
};

}  // namespace fluxvla::models

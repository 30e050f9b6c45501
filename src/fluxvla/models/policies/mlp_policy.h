// MlpPolicy ("MlpPolicy"): the direct-regression family — the smallest complete VLA. Each
// camera through a small strided conv encoder (global average pooled), the state window
// flattened, the prompt as the masked mean of token embeddings; concatenated, an MLP predicts
// the whole action chunk [B, H, D_a]. Loss: squared error over valid positions (action_is_pad
// and action_dim_mask excluded) per sample, weighted mean over the batch; metrics mse and l1
// (normalized space). predict_action ignores denoising / RTC options (a regression head has no
// sampling to condition). Parameter names: cameras.<i>.conv<k>.{weight,bias}, state_proj,
// token_embedding.weight, trunk.<k>, head.
#pragma once

#include "fluxvla/core/registry.h"

namespace fluxvla::models {

void register_mlp_policy(Registry& registry);

}  // namespace fluxvla::models

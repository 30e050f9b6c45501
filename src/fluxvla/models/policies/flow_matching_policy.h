// FlowMatchingPolicy ("FlowMatchingPolicy"): features + replaceable flow head (the LLaVA / GR00T
// pattern of issue 6, family 1, at CPU scale).
//
// Features (context tokens, width W): each camera frame's tokens from the `vision` slot (a
// VisionEncoder per camera, default ConvEncoder with one pooled token) through camera_proj, one
// state token (the state window flattened -> Linear, per embodiment when `embodiments` lists two
// or more), the prompt's tokens from the `language` slot (a TextEncoder, default TokenEmbedding
// with learned positions; padding masked), through text_proj when its width differs.
// Flow head: the `head` slot (flow_head.h: CrossAttentionFlowHead, default, GR00T's DiT pattern with
// `time_conditioning` add or adaLN-Zero; MlpFlowHead), velocity [B, H, D_a] of the noisy chunk.
// Training: flow_interpolate with times from flow_sample_time, training-time RTC when
// rtc_max_delay > 1, loss = squared velocity error over valid positions (not padded, not RTC
// prefix), per-sample mean, weighted batch mean. Inference: `num_steps` Euler steps from noise
// (PredictOptions::noise_seed seeds it; denoising_steps overrides num_steps); RTC prefix mode
// keeps positions < prefix_length equal to prefix_actions at clean time through every step and at
// the end; guidance modes (direct, VJP through the head with autograd) steer every Euler step
// toward prefix_actions with the schedule's per-position weights (flow_matching.h).
#pragma once

#include "fluxvla/core/registry.h"

namespace fluxvla::models {

void register_flow_matching_policy(Registry& registry);

}  // namespace fluxvla::models

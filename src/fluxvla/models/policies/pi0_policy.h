// Pi0Policy ("Pi0Policy"): VLM + action expert, the pi0 / pi0.5 pattern (issue 6, family 2) at
// CPU scale, on MixtureTransformer (action_expert.h).
//
// Prefix: every camera frame through one camera encoder (the `vision` slot, a VisionEncoder;
// default SiglipVision, the SigLIP tower of pi0) and a Linear projector to the VLM width, then the prompt
// tokens (vlm.embed_tokens, Gemma-scaled; lang.mask padding). It is bidirectional and computed ONCE per call
// into a KV cache. Suffix (action expert, expert_width):
//   pi0   [state token: state_proj(flattened state window)] + H action tokens
//         action_time_mlp_out(swish(action_time_mlp_in([action_in_proj(x_t), time_emb(t)])));
//         blocks [state | actions]: the state token sees the prefix and itself, the actions see
//         everything.
//   pi05  H action tokens action_in_proj(x_t); the time drives adaptive RMSNorm in every expert
//         layer (cond = swish(time_mlp_out(swish(time_mlp_in(time_emb(t)))))), gated residuals;
//         no state token — pi0.5 reads the state as discretized prompt tokens (data transform
//         PromptTemplate, style task_state); observation.state is not an input of this variant.
// time_emb: sinusoidal, openpi's periods 4e-3 .. 4 (time_embedding.h), per action position.
// Output: action_out_proj of the action tokens' final hidden states = velocity [B, H, D_a].
// Flow: the pi0 convention (x_t = (1 - t) a + t eps, u = eps - a, clean at t = 0, Euler from 1 to 0),
// Beta time sampling, training-time RTC and PredictOptions' RTC modes — flow_matching.h, shared with
// FlowMatchingPolicy. Training runs the same cached path (prefix cache with gradients, then the
// suffix), equal to the joint pass (MixtureTransformer::forward_joint; tested).
// Unused by the loss, as in pi0 (only the prefix's keys and values are read): the VLM's final norm
// and its last layer's q_proj, o_proj, post-attention norm and MLP get no gradient.
#pragma once

#include "fluxvla/core/registry.h"

namespace fluxvla::models {

void register_pi0_policy(Registry& registry);

}  // namespace fluxvla::models

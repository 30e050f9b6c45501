// AutoregressivePolicy ("AutoregressivePolicy"): autoregressive action tokens, the OpenVLA / RT-2
// pattern (issue 6, family "autoregressive action tokens") at CPU scale.
//
// Sequence, one causal decoder (DecoderModel, family llama | gemma | qwen2):
//   [vision tokens] [state token] [prompt tokens] [action tokens a_0 ... a_{H*D_a - 1}]
//   vision  per camera (env order), per frame: the tokens of the `vision` slot (a VisionEncoder,
//           encoders.h; default SiglipVision, one token per patch; ConvEncoder with pooling: grid
//           keeps a token per cell) through a projector (Linear, GELU, Linear — Prismatic's
//           gelu-mlp) to width W. All cameras share one encoder.
//   state   one token: the state window [T, D_s] flattened -> Linear (use_state; OpenVLA has none).
//   prompt  lang.tokens [B, L] through the decoder's embedding; lang.mask [B, L] marks padding.
//   actions the chunk [B, H, D_a] tokenized row-major over (h, d) with data::ActionBinTokenizer.
// Padding: padded prompt positions are masked as keys everywhere, and positions (rotary) are
// cumsum(valid) - 1, so padding, left or right, shifts nothing (HF's convention). The first action
// token is predicted from the LAST VALID prefix position (not from a right-padding position), and
// action token k >= 1 from the position of token k - 1.
//
// Vocabulary (action_tokens): the decoder vocabulary V and the action-token ids are those of an
// ActionBinTokenizer(bins, V): ids [V - N, V - 1], id = V - 1 - bin (N = bins.num_bins).
//   append          V = V_text + N: N new ids after the text vocabulary (V_text = env.vocab_size, 0
//                   without a prompt), so text and action tokens never share an embedding row.
//   overwrite_last  V = V_text: the action ids ARE the last N text ids (OpenVLA on Llama 2's 32000-
//                   token vocabulary); needs env.vocab_size >= N and a prompt.
// lm_head: Linear(W, V), no bias, not tied to the embeddings (Llama 2).
//
// Training (forward): teacher forcing. Actions (normalized floats) are clipped to
// [bins.min_action, bins.max_action] and binned exactly as ActionBinTokenizer::encode
// (action_tokens_from_values below shares its edges). Loss = next-token cross-entropy over the
// full vocabulary (OpenVLA) on the action-token targets only; positions with action_is_pad [B, H]
// or action_dim_mask [B, D_a] == false get no loss, and their INPUT token is replaced by the token
// of 0.0, so their targets cannot influence any other prediction either. Per-sample mean over the
// valid tokens, then weighted_sample_mean (per-sample `weight`).
// Metrics (no gradient): ce (the unweighted mean of the per-sample cross-entropy), token_accuracy
// (teacher-forced argmax == target over the valid action tokens), l1 (the de-tokenized teacher-
// forced argmax vs the continuous, unclipped target actions over the valid positions, normalized
// space). Both argmaxes are taken over the action-token ids only, like predict_action.
//
// Inference (predict_action): greedy decoding of the H * D_a tokens. The prefix is prefilled once
// into a KVCache, then one token per step (use_kv_cache: false recomputes the whole sequence each
// step instead — the same result, for validation). The argmax is RESTRICTED to the action-token
// ids (OpenVLA argmaxes over the whole vocabulary and maps any id; restricting guarantees a
// decodable chunk). Tokens are de-tokenized to bin centres: [B, H, D_a] float32, normalized space.
// Dimensions masked by a batch's action_dim_mask are fed the token of 0.0 (as in training) and
// returned as the centre of the bin containing 0.0. Deterministic (noise_seed and denoising_steps are
// ignored). RTC: rtc_mode kPrefix teacher-forces the tokens of prefix_actions[:, :prefix_length]
// (prefix forcing) and returns those steps exactly as given; guidance modes throw InvalidArgument
// (this family has no denoising to guide).
//
// Parameter names: vision.* (the encoder's: SiglipVision vision.tower.{embeddings, encoder.layers.N,
// post_layernorm}.*, ConvEncoder vision.conv<k>.*); projector.{fc1, fc2}.*; state_proj.*;
// decoder.{embed_tokens, layers.N, norm}.* (DecoderModel's names); lm_head.weight.
// freezable_modules: the named children above; wrap_units: decoder.layers (+ vision.tower.encoder.layers).
// Thread-safety: as VLA (one thread at a time).
#pragma once

#include <torch/torch.h>

#include "fluxvla/core/registry.h"
#include "fluxvla/data/tokenizers/action_bins.h"

namespace fluxvla::models {

enum class ActionTokenLayout { kAppend, kOverwriteLast };

// Torch-side ActionBinTokenizer::encode: actions (any shape, float) -> int64 ids of the same shape,
// bit-identical to the tokenizer (clip, then the tokenizer's own float64 edges). Throws
// InvalidArgument when an action is not finite.
torch::Tensor action_tokens_from_values(const data::ActionBinTokenizer& tokenizer,
                                        const torch::Tensor& actions);
// Torch-side ActionBinTokenizer::decode: int64 action ids -> float32 bin centres (bin_values()).
// Throws InvalidArgument for an id outside the action-token range.
torch::Tensor action_values_from_tokens(const data::ActionBinTokenizer& tokenizer, const torch::Tensor& ids);

void register_autoregressive_policy(Registry& registry);

}  // namespace fluxvla::models

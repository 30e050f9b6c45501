// Attention masks: one construction for padding, causal, bidirectional and block-causal
// (prefix / suffix) attention.
//
// The core is the block form used by big_vision / openpi (`make_attn_mask(input_mask, mask_ar)`):
// every key position j carries a flag block_starts[j] (1 = a new causal block begins here); with
// ids = cumsum(block_starts), query i may attend key j iff ids[j] <= ids[i] and key j is not
// padding. Hence all-zero flags = bidirectional, all-one = causal, and pi0's layout
// [image + language: 0 ..., state: 1, first action: 1, other actions: 0 ...] = prefix
// bidirectional, suffix attends to the prefix and bidirectionally inside its blocks.
//
// Queries are the LAST query_length of the key_length positions (query i sits at position
// key_length - query_length + i): with a KV cache holding P positions and L new tokens,
// key_length = P + L and query_length = L.
//
// Result: bool [B, Lq, S], true = may attend. Padded queries are not masked (their rows still
// attend the real keys, as in HF); a row with no allowed key (e.g. a padded query under
// left-padding + causal) gets uniform weights from attention_bias_from_mask instead of NaN —
// ignore those outputs.
#pragma once

#include <torch/torch.h>

#include <cstdint>

namespace fluxvla::models {

enum class AttentionPattern {
  kBidirectional,  // every query sees every (non-padded) key: SigLIP, prefix-only encoders
  kCausal,         // key j <= query position i: Llama / Gemma / Qwen2 decoding
  kPrefix,         // block-causal: the first prefix_length positions are one bidirectional block;
                   // the suffix attends to the prefix and, among itself, causally
                   // (suffix_causal) or bidirectionally (one block)
};

struct AttentionMaskOptions {
  AttentionPattern pattern = AttentionPattern::kCausal;
  int64_t prefix_length = 0;  // kPrefix only; 0 <= prefix_length <= key_length
  bool suffix_causal = true;  // kPrefix only
};

// padding: [B, S] bool or integer (nonzero = real token), or undefined (no padding; `batch` gives
// B). Throws InvalidArgument on inconsistent shapes or a prefix_length outside [0, S].
torch::Tensor make_attention_mask(const torch::Tensor& padding, int64_t batch, int64_t key_length,
                                  int64_t query_length, const AttentionMaskOptions& options);

// Block form. block_starts: [B, S] or [S], bool or integer (nonzero = new block). padding as above.
torch::Tensor make_block_attention_mask(const torch::Tensor& padding, const torch::Tensor& block_starts,
                                        int64_t query_length);

// Rotary positions of a padded sequence: cumsum(valid) - 1, clamped at 0, so padding does not
// advance the position (HF's convention for left or right padding). valid [B, L] -> [B, L] int64.
torch::Tensor positions_from_valid(const torch::Tensor& valid);

// Additive bias [B, 1, Lq, S] for attention scores: 0 where mask is true, the lowest finite value of
// `dtype` where false (HF's eager convention; a fully masked row becomes uniform, not NaN).
torch::Tensor attention_bias_from_mask(const torch::Tensor& mask, torch::Dtype dtype);

}  // namespace fluxvla::models

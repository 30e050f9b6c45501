// KVCache: per-layer keys and values of already processed positions, [B, H_kv, S, Dh] each
// (after rotary, before GQA head repetition — the layout of HF's DynamicCache).
//
// Modes:
//   kAppend   attention concatenates the new K/V to the cache, stores the result and attends to it:
//             autoregressive decoding, or computing a prefix once.
//   kReadOnly attention attends to cache ++ new K/V but leaves the cache unchanged: pi0's pattern,
//             where the prefix (images + language) is cached once and every denoising step runs
//             the action suffix against it.
// A KVCache is per-sequence state (STYLE.md 3): one per request / episode, not shared across
// threads. Tensors are kept as given (no preallocation); each append reallocates.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <utility>
#include <vector>

namespace fluxvla::models {

enum class KVCacheMode { kAppend, kReadOnly };

class KVCache {
 public:
  explicit KVCache(int64_t num_layers);

  KVCacheMode mode() const { return mode_; }
  void set_mode(KVCacheMode mode) { mode_ = mode; }
  int64_t num_layers() const { return static_cast<int64_t>(keys_.size()); }
  // Cached positions of `layer` (0 when empty).
  int64_t length(int64_t layer = 0) const;
  const torch::Tensor& keys(int64_t layer) const;
  const torch::Tensor& values(int64_t layer) const;
  void clear();

  // Used by Attention: returns the K/V to attend to (cache ++ new along dim 2) and, in kAppend
  // mode, stores them. k, v [B, H_kv, L, Dh]. Throws InvalidArgument on a layer out of range or
  // a batch / head / head_dim mismatch with the cached tensors.
  std::pair<torch::Tensor, torch::Tensor> update(int64_t layer, const torch::Tensor& k,
                                                 const torch::Tensor& v);

 private:
  void check_layer(int64_t layer) const;
  std::vector<torch::Tensor> keys_;
  std::vector<torch::Tensor> values_;
  KVCacheMode mode_ = KVCacheMode::kAppend;
};

}  // namespace fluxvla::models

#include "fluxvla/data/pipeline/sampler.h"

#include <numeric>

#include <fmt/format.h>

#include "fluxvla/core/error.h"
#include "fluxvla/core/rng.h"

namespace fluxvla::data {

ShardedSampler::ShardedSampler(int64_t dataset_size, bool shuffle, bool drop_last, uint64_t seed,
                               ShardSpec shard)
    : n_(dataset_size), shuffle_(shuffle), drop_last_(drop_last), seed_(seed), shard_(shard) {
  if (n_ <= 0) throw InvalidArgument("sampler: the dataset is empty");
  if (shard_.world_size < 1 || shard_.rank < 0 || shard_.rank >= shard_.world_size) {
    throw InvalidArgument(
        fmt::format("sampler: rank {} outside world size {}", shard_.rank, shard_.world_size));
  }
  if (shard_.num_workers < 1 || shard_.worker < 0 || shard_.worker >= shard_.num_workers) {
    throw InvalidArgument(
        fmt::format("sampler: worker {} outside {} workers", shard_.worker, shard_.num_workers));
  }
  if (drop_last_ && n_ < shard_.world_size) {
    throw InvalidArgument(fmt::format("sampler: {} samples cannot give each of {} ranks one with drop_last",
                                      n_, shard_.world_size));
  }
}

int64_t ShardedSampler::shard_size() const {
  const int64_t W = shard_.world_size;
  const int64_t per_rank = drop_last_ ? n_ / W : (n_ + W - 1) / W;
  const int64_t K = shard_.num_workers;
  return per_rank / K + (shard_.worker < per_rank % K ? 1 : 0);
}

std::vector<int64_t> ShardedSampler::epoch_indices(int64_t epoch) const {
  std::vector<int64_t> perm(static_cast<size_t>(n_));
  std::iota(perm.begin(), perm.end(), 0);
  if (shuffle_) {
    Rng rng = Rng(seed_).fork(static_cast<uint64_t>(epoch));
    for (size_t i = perm.size(); i > 1; --i)
      std::swap(perm[i - 1], perm[static_cast<size_t>(rng.uniform_int(0, i - 1))]);
  }
  const int64_t W = shard_.world_size, K = shard_.num_workers;
  const int64_t per_rank = drop_last_ ? n_ / W : (n_ + W - 1) / W;
  std::vector<int64_t> out;
  out.reserve(static_cast<size_t>(shard_size()));
  for (int64_t p = shard_.worker; p < per_rank; p += K) {
    const int64_t pos = shard_.rank + p * W;  // position in the padded permutation
    out.push_back(perm[static_cast<size_t>(pos % n_)]);
  }
  return out;
}

}  // namespace fluxvla::data

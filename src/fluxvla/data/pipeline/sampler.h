// ShardedSampler: which dataset indices one (rank, worker) visits in an epoch (issue 5
// "sharding"). Deterministic in (seed, epoch); every (rank, worker) computes its share without
// communication.
//
// Epoch e: a permutation of [0, N) drawn from Rng(seed).fork(e) (identity when !shuffle).
// Ranks: the permutation is padded by wrapping around (torch DistributedSampler) to a multiple
// of world_size, or cut to one (drop_last); rank r takes positions r, r + W, r + 2W, ...
// Workers: a rank's list is split round-robin, worker w taking positions w, w + K, ...
// So within an epoch the shards are disjoint and their union is every index (plus at most W - 1
// wrapped duplicates without drop_last; minus at most W - 1 indices with it). The original
// FluxVLA gave every worker the same shard; tests/data/pipeline/sampler_test.cc checks ours.
#pragma once

#include <cstdint>
#include <vector>

namespace fluxvla::data {

struct ShardSpec {
  int64_t rank = 0;
  int64_t world_size = 1;
  int64_t worker = 0;
  int64_t num_workers = 1;
};

class ShardedSampler {
 public:
  // Throws InvalidArgument on an empty dataset or a shard outside its world.
  ShardedSampler(int64_t dataset_size, bool shuffle, bool drop_last, uint64_t seed, ShardSpec shard);

  std::vector<int64_t> epoch_indices(int64_t epoch) const;
  // Length of epoch_indices() (the same every epoch).
  int64_t shard_size() const;
  int64_t dataset_size() const { return n_; }

 private:
  int64_t n_;
  bool shuffle_, drop_last_;
  uint64_t seed_;
  ShardSpec shard_;
};

}  // namespace fluxvla::data

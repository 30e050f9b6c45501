// Rng: seeded pseudo-random numbers with independent streams, bit-identical on every platform
// and compiler (the generators and distributions are written here, not taken from <random>,
// whose distributions are implementation-defined).
//
// Generator: xoshiro256** seeded through SplitMix64. Streams: Rng(seed).fork(k) gives a
// generator for sub-stream k that does not depend on how much the parent was used, so
// per-sample augmentation can use Rng(seed).fork(epoch).fork(index) and always get the same
// numbers for the same (seed, epoch, index).
// Thread-safety: an Rng is a value; give each thread its own (fork one per worker).
#pragma once

#include <array>
#include <cstdint>

namespace fluxvla {

class Rng {
 public:
  using State = std::array<uint64_t, 4>;

  explicit Rng(uint64_t seed = 0);

  // Independent generator for sub-stream `stream`, derived from this generator's seed key only.
  Rng fork(uint64_t stream) const;

  uint64_t next_u64();
  // Uniform in [0, 1) with 53 random bits.
  double uniform();
  double uniform(double low, double high);
  // Uniform integer in [low, high] (inclusive), unbiased. Requires low <= high.
  int64_t uniform_int(int64_t low, int64_t high);
  // Standard normal (Box-Muller, one value per call; no hidden cached state).
  double normal();
  double normal(double mean, double stddev) { return mean + stddev * normal(); }
  bool bernoulli(double p) { return uniform() < p; }

  // Full generator state, for checkpoints; restoring it continues the same sequence.
  State state() const { return state_; }
  void set_state(const State& state) { state_ = state; }
  uint64_t key() const { return key_; }

 private:
  Rng(uint64_t key, bool);
  uint64_t key_;  // identifies the stream; forks derive from it
  State state_;
};

}  // namespace fluxvla

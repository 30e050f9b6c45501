#include "fluxvla/core/rng.h"

#include <cmath>
#include <numbers>

#include "fluxvla/core/check.h"

namespace fluxvla {
namespace {

uint64_t splitmix64(uint64_t* x) {
  uint64_t z = (*x += 0x9e3779b97f4a7c15ull);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
  return z ^ (z >> 31);
}

uint64_t rotl(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }

}  // namespace

Rng::Rng(uint64_t seed) : Rng(seed, true) {}

Rng::Rng(uint64_t key, bool) : key_(key) {
  uint64_t x = key;
  for (auto& s : state_) s = splitmix64(&x);
}

Rng Rng::fork(uint64_t stream) const {
  // Mix the parent key and the stream id so that fork(a).fork(b) != fork(b).fork(a).
  uint64_t x = key_ ^ 0x5851f42d4c957f2dull;
  const uint64_t a = splitmix64(&x);
  uint64_t y = stream + a;
  return Rng(splitmix64(&y) ^ rotl(a, 17), true);
}

uint64_t Rng::next_u64() {
  const uint64_t result = rotl(state_[1] * 5, 7) * 9;
  const uint64_t t = state_[1] << 17;
  state_[2] ^= state_[0];
  state_[3] ^= state_[1];
  state_[1] ^= state_[2];
  state_[0] ^= state_[3];
  state_[2] ^= t;
  state_[3] = rotl(state_[3], 45);
  return result;
}

double Rng::uniform() { return static_cast<double>(next_u64() >> 11) * 0x1.0p-53; }

double Rng::uniform(double low, double high) { return low + (high - low) * uniform(); }

int64_t Rng::uniform_int(int64_t low, int64_t high) {
  FLUXVLA_THROW_UNLESS(low <= high, InvalidArgument, "Rng::uniform_int: low {} > high {}", low, high);
  const uint64_t range = static_cast<uint64_t>(high) - static_cast<uint64_t>(low);
  if (range == UINT64_MAX) return static_cast<int64_t>(next_u64());
  const uint64_t n = range + 1;
  // Rejection sampling on the top of the range keeps the result unbiased.
  const uint64_t limit = UINT64_MAX - (UINT64_MAX % n) - 1;
  uint64_t x;
  do {
    x = next_u64();
  } while (x > limit);
  return static_cast<int64_t>(static_cast<uint64_t>(low) + x % n);
}

double Rng::normal() {
  double u1 = uniform();
  while (u1 <= 0.0) u1 = uniform();
  const double u2 = uniform();
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * std::numbers::pi * u2);
}

}  // namespace fluxvla

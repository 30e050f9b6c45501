// Sinusoidal embedding of a scalar (flow-matching time, diffusion timestep), one parameterized
// function for the conventions in use:
//
//   omega_k = base_frequency * frequency_ratio^(k / (half - denominator_shift)),  k = 0 .. half-1
//   emb     = [sin(t * omega), cos(t * omega)]   (or [cos, sin] when cos_first)
//
// pi0 / pi0.5 (openpi `posemb_sincos`, time in [0, 1]): periods geometric from min_period = 4e-3
//   to max_period = 4.0 over linspace(0, 1, half), omega = 2 pi / period:
//   base_frequency = 2 pi / min_period, frequency_ratio = min_period / max_period,
//   denominator_shift = 1, order [sin, cos]. -> SinusoidalEmbeddingOptions::pi0(dim)
// diffusers `get_timestep_embedding` (GR00T's DiT action head: Timesteps(256,
//   flip_sin_to_cos=True, downscale_freq_shift=1) on t in [0, 1000); DiT: shift 0, [cos, sin]):
//   omega_k = scale * exp(-ln(max_period) k / (half - downscale_freq_shift)):
//   base_frequency = scale, frequency_ratio = 1 / max_period, denominator_shift = shift,
//   cos_first = flip_sin_to_cos. -> SinusoidalEmbeddingOptions::diffusers(...)
//
// Computed in float64 and returned as float32 (openpi and diffusers compute in float32: at
// pi0's highest frequency, 1571 rad per unit time, their float32 argument differs from ours by up
// to ~1e-4 rad for t near 1).
#pragma once

#include <torch/torch.h>

#include <cstdint>

namespace fluxvla::models {

struct SinusoidalEmbeddingOptions {
  int64_t dim = 0;  // even
  double base_frequency = 1.0;
  double frequency_ratio = 1e-4;
  double denominator_shift = 0.0;
  bool cos_first = false;

  static SinusoidalEmbeddingOptions pi0(int64_t dim, double min_period = 4e-3, double max_period = 4.0);
  static SinusoidalEmbeddingOptions diffusers(int64_t dim, bool flip_sin_to_cos, double downscale_freq_shift,
                                              double max_period = 10000.0, double scale = 1.0);
};

// t [B] (any float or integer dtype) -> [B, dim] float32. Throws InvalidArgument for odd or
// non-positive dim, half - denominator_shift <= 0, or t not 1-d.
torch::Tensor sinusoidal_embedding(const torch::Tensor& t, const SinusoidalEmbeddingOptions& options);

}  // namespace fluxvla::models

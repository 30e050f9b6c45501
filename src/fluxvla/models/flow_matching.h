// Flow-matching conventions (DESIGN.md section 6; seed "Continuous flow-matching policies") and
// training-time RTC, as functions so every flow family shares one tested implementation.
//
//   pi0    x_t = (1 - t) a + t eps,  u = dx/dt = eps - a,  clean at t = 0, sampling integrates 1 -> 0
//   GR00T  x_t = t a + (1 - t) eps,  u = dx/dt = a - eps,  clean at t = 1, sampling integrates 0 -> 1
// Time sampling: a noise level s = 0.999 * Beta(alpha, beta) + 0.001 (pi0's Beta(1.5, 1)),
// t = s for pi0, t = 1 - s for GR00T. Euler: x_{t + dt} = x_t + dt * v(x_t, t).
// Training-time RTC: per element a delay d in [0, max_delay) (uniform, or exponential with
// `temperature`: P(d) proportional to exp(-d / temperature)); the first d action positions get the
// clean time and the clean actions and are excluded from the loss (they stand for the already
// executed prefix the model will be conditioned on at inference).
// Shapes: actions / noise [B, H, D]; times [B, H] (per position, so a prefix can be clean).
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <functional>
#include <utility>

namespace fluxvla::models {

enum class FlowConvention { kPi0, kGroot };
enum class DelayDistribution { kUniform, kExponential };

double flow_clean_time(FlowConvention convention);
double flow_noise_time(FlowConvention convention);

// (x_t, target velocity u) for times t [B, H].
std::pair<torch::Tensor, torch::Tensor> flow_interpolate(const torch::Tensor& actions,
                                                         const torch::Tensor& noise, const torch::Tensor& t,
                                                         FlowConvention convention);

// [B] times from the convention's Beta noise-level distribution.
torch::Tensor flow_sample_time(int64_t batch, double alpha, double beta, FlowConvention convention);

// [B] int64 delays in [0, max_delay); zeros when max_delay <= 1.
torch::Tensor rtc_sample_delays(int64_t batch, int64_t max_delay, DelayDistribution distribution,
                                double temperature);

// Applies training-time RTC to per-position times t [B, H] (in place semantics: returns the new
// times) and returns the loss mask [B, H] (1 = counts): positions h < delay[b] get the clean time
// and mask 0.
std::pair<torch::Tensor, torch::Tensor> rtc_apply_delays(const torch::Tensor& t, const torch::Tensor& delays,
                                                         FlowConvention convention);

// Test-time RTC guidance (the original FluxVLA's, in the convention-free form used here):
//   clean estimate   x_hat = x + (t_clean - t) v          (GR00T: x + (1 - t) v; pi0: x - t v)
//   progress         tau = |t - t_noise|  (0 at noise, 1 at clean)
//   weight           c = min(max_weight, ((1 - tau) / tau) (tau^2 + (1 - tau)^2) / (1 - tau)^2)
//   direct           v' = v + sign(t_clean - t_noise) c W (prev - x_hat)
//   VJP              v' = v + sign(t_clean - t_noise) c J^T (W (prev - x_hat)),  J = d x_hat / d x
//                    (autograd through the denoiser `velocity_fn`)
// W [H] per-position weights (guidance_weights). prev [B, H, D] is the previous chunk in model space.
torch::Tensor guided_velocity(const std::function<torch::Tensor(const torch::Tensor&)>& velocity_fn,
                              const torch::Tensor& x, double t, const torch::Tensor& prev,
                              const torch::Tensor& weights, double max_weight, FlowConvention convention,
                              bool vjp);

// Per-position guidance weights [H]: 1 for i < prefix_length; over [prefix_length, decay_end)
// (decay_end = 2 prefix_length, clipped to H) exp(-3 frac) (kExp), 1 - frac (kLinear) or 1
// (kOnes), frac = (i - p) / (decay_end - p); 0 after. kZeros: all zero (no guidance).
enum class GuidanceWeights { kExp, kLinear, kOnes, kZeros };
torch::Tensor guidance_weights(int64_t horizon, int64_t prefix_length, GuidanceWeights schedule);

}  // namespace fluxvla::models

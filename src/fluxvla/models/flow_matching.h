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
#include <string_view>
#include <utility>

#include "fluxvla/core/options.h"
#include "fluxvla/models/vla.h"

namespace fluxvla::models {

enum class FlowConvention { kPi0, kGroot };
enum class DelayDistribution { kUniform, kExponential };

}  // namespace fluxvla::models

namespace fluxvla {
template <>
struct EnumTraits<models::FlowConvention> {
  static std::vector<std::pair<models::FlowConvention, std::string_view>> names() {
    return {{models::FlowConvention::kPi0, "pi0"}, {models::FlowConvention::kGroot, "groot"}};
  }
};
template <>
struct EnumTraits<models::DelayDistribution> {
  static std::vector<std::pair<models::DelayDistribution, std::string_view>> names() {
    return {{models::DelayDistribution::kUniform, "uniform"},
            {models::DelayDistribution::kExponential, "exponential"}};
  }
};
}  // namespace fluxvla

namespace fluxvla::models {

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

// ---- the shared training and sampling procedure of every flow family --------------------------

// The flow options every flow family exposes, as flat keys of its model section
// (visit_fields from the family's visit()).
struct FlowOptions {
  FlowConvention convention = FlowConvention::kPi0;
  int64_t num_steps = 10;
  double time_beta_alpha = 1.5;
  double time_beta_beta = 1.0;
  int64_t rtc_max_delay = 0;
  DelayDistribution rtc_delay_distribution = DelayDistribution::kUniform;
  double rtc_delay_temperature = 1.0;

  template <class V>
  void visit_fields(V& v, bool with_convention = true) {
    if (with_convention) {
      v.field("convention", &convention,
              "pi0 (clean at t=0, integrate 1->0) or groot (clean at t=1, integrate 0->1).");
    }
    v.field("num_steps", &num_steps, "Euler steps at inference.");
    v.field("time_beta_alpha", &time_beta_alpha,
            "Noise level s = 0.999 Beta(alpha, beta) + 0.001 (pi0: 1.5).");
    v.field("time_beta_beta", &time_beta_beta, "Beta's second parameter (pi0: 1.0).");
    v.field("rtc_max_delay", &rtc_max_delay, "Training-time RTC: delays in [0, D) (0 or 1: off).");
    v.field("rtc_delay_distribution", &rtc_delay_distribution, "uniform | exponential.");
    v.field("rtc_delay_temperature", &rtc_delay_temperature,
            "Exponential delays: P(d) ~ exp(-d / temperature).");
  }
  // ConfigError: num_steps >= 1, Beta parameters > 0, rtc_max_delay >= 0.
  void validate() const;
};

// One training draw for actions [B, H, D]: times from flow_sample_time, training-time RTC when
// rtc_max_delay > 1, fresh Gaussian noise, then flow_interpolate.
struct FlowTrainingSample {
  torch::Tensor x;       // x_t [B, H, D]
  torch::Tensor target;  // u [B, H, D]
  torch::Tensor t;       // [B, H]
  torch::Tensor keep;    // [B, H] float, 1 = in the loss (0 on the RTC prefix)
};
FlowTrainingSample flow_training_sample(const torch::Tensor& actions, const FlowOptions& options);

// loss = weighted_sample_mean of the per-sample mean squared velocity error over positions that
// are kept, not padded (action_is_pad) and not masked dimensions (action_dim_mask); metrics
// flow_mse (unweighted) and time_mean.
ForwardOutput flow_matching_loss(const torch::Tensor& velocity, const FlowTrainingSample& sample,
                                 const Batch& batch);

// velocity(x [B, H, D], t [B, H]) -> v [B, H, D] (the model's denoiser with its context bound).
using VelocityFn = std::function<torch::Tensor(const torch::Tensor&, const torch::Tensor&)>;

// Euler sampling from noise (seeded by options.noise_seed) in `options.denoising_steps` steps
// (0: default_steps), with PredictOptions' RTC modes: kPrefix keeps positions < prefix_length
// equal to prefix_actions at the clean time through every step and at the end; the guidance modes
// steer every step toward prefix_actions (guided_velocity, guidance_weights). Runs under
// NoGradGuard (guidance VJP enables autograd locally). Throws InvalidArgument, naming `model`,
// when an RTC mode lacks prefix_actions [B, H or prefix_length, D]. Returns [B, H, D] float32.
torch::Tensor flow_sample_actions(const VelocityFn& velocity, int64_t batch, int64_t horizon,
                                  int64_t action_dim, int64_t default_steps, FlowConvention convention,
                                  const PredictOptions& options, std::string_view model);

}  // namespace fluxvla::models

#include "fluxvla/models/flow_matching.h"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>

#include "fluxvla/core/error.h"

namespace fluxvla::models {

double flow_clean_time(FlowConvention c) { return c == FlowConvention::kPi0 ? 0.0 : 1.0; }
double flow_noise_time(FlowConvention c) { return c == FlowConvention::kPi0 ? 1.0 : 0.0; }

std::pair<torch::Tensor, torch::Tensor> flow_interpolate(const torch::Tensor& a, const torch::Tensor& eps,
                                                         const torch::Tensor& t, FlowConvention c) {
  const torch::Tensor tt = t.unsqueeze(-1).to(a.scalar_type());
  if (c == FlowConvention::kPi0) return {(1 - tt) * a + tt * eps, eps - a};
  return {tt * a + (1 - tt) * eps, a - eps};
}

torch::Tensor flow_sample_time(int64_t batch, double alpha, double beta, FlowConvention c) {
  const torch::Tensor x = torch::_standard_gamma(torch::full({batch}, alpha, torch::kFloat64));
  const torch::Tensor y = torch::_standard_gamma(torch::full({batch}, beta, torch::kFloat64));
  const torch::Tensor s = (0.999 * x / (x + y) + 0.001).to(torch::kFloat32);
  return c == FlowConvention::kPi0 ? s : 1 - s;
}

torch::Tensor rtc_sample_delays(int64_t batch, int64_t max_delay, DelayDistribution d, double temperature) {
  if (max_delay <= 1) return torch::zeros({batch}, torch::kLong);
  if (d == DelayDistribution::kUniform) return torch::randint(0, max_delay, {batch}, torch::kLong);
  const torch::Tensor k = torch::arange(max_delay, torch::kFloat64);
  const torch::Tensor w = torch::exp(-k / std::max(1e-6, temperature));
  return torch::multinomial(w, batch, /*replacement=*/true).to(torch::kLong);
}

std::pair<torch::Tensor, torch::Tensor> rtc_apply_delays(const torch::Tensor& t, const torch::Tensor& delays,
                                                         FlowConvention c) {
  const int64_t h = t.size(1);
  const torch::Tensor prefix = torch::arange(h, torch::kLong).unsqueeze(0) < delays.unsqueeze(1);  // [B, H]
  const torch::Tensor times = torch::where(prefix, torch::full_like(t, flow_clean_time(c)), t);
  return {times, (~prefix).to(torch::kFloat32)};
}

torch::Tensor guidance_weights(int64_t horizon, int64_t p, GuidanceWeights schedule) {
  torch::Tensor w = torch::zeros({horizon});
  if (schedule == GuidanceWeights::kZeros) return w;
  p = std::clamp<int64_t>(p, 0, horizon);
  const int64_t end = std::min(horizon, 2 * p);
  for (int64_t i = 0; i < horizon; ++i) {
    double v = 0;
    if (i < p) {
      v = 1;
    } else if (i < end) {
      const double frac = static_cast<double>(i - p) / static_cast<double>(end - p);
      v = schedule == GuidanceWeights::kExp      ? std::exp(-3 * frac)
          : schedule == GuidanceWeights::kLinear ? 1 - frac
                                                 : 1;
    }
    w[i] = v;
  }
  return w;
}

torch::Tensor guided_velocity(const std::function<torch::Tensor(const torch::Tensor&)>& velocity_fn,
                              const torch::Tensor& x, double t, const torch::Tensor& prev,
                              const torch::Tensor& weights, double max_weight, FlowConvention c, bool vjp) {
  const double t_clean = flow_clean_time(c), t_noise = flow_noise_time(c);
  const double sign = t_clean > t_noise ? 1.0 : -1.0;
  const double tau = std::clamp(std::abs(t - t_noise), 1e-6, 1.0);
  const double ratio =
      tau >= 1.0 ? 0.0 : ((1 - tau) / tau) * (tau * tau + (1 - tau) * (1 - tau)) / ((1 - tau) * (1 - tau));
  const double weight = std::min(max_weight, ratio);
  const torch::Tensor w = weights.view({1, -1, 1}).to(x.scalar_type());
  if (!vjp) {
    torch::NoGradGuard no_grad;
    const torch::Tensor v = velocity_fn(x);
    const torch::Tensor x_hat = x + (t_clean - t) * v;
    return v + sign * weight * w * (prev - x_hat);
  }
  torch::AutoGradMode enable(true);
  const torch::Tensor xg = x.detach().requires_grad_(true);
  const torch::Tensor v = velocity_fn(xg);
  const torch::Tensor x_hat = xg + (t_clean - t) * v;
  const torch::Tensor err = (w * (prev - x_hat)).detach();
  const torch::Tensor jt_err = torch::autograd::grad({x_hat}, {xg}, {err})[0];
  return (v + sign * weight * jt_err).detach();
}

void FlowOptions::validate() const {
  if (num_steps < 1) throw ConfigError("num_steps: must be >= 1");
  if (!(time_beta_alpha > 0) || !(time_beta_beta > 0)) throw ConfigError("time_beta_*: must be > 0");
  if (rtc_max_delay < 0) throw ConfigError("rtc_max_delay: must be >= 0");
}

FlowTrainingSample flow_training_sample(const torch::Tensor& actions, const FlowOptions& o) {
  const int64_t b = actions.size(0), h = actions.size(1);
  FlowTrainingSample s;
  s.t = flow_sample_time(b, o.time_beta_alpha, o.time_beta_beta, o.convention).unsqueeze(1).expand({b, h});
  s.keep = torch::ones({b, h});
  if (o.rtc_max_delay > 1) {
    const torch::Tensor d =
        rtc_sample_delays(b, std::min(o.rtc_max_delay, h), o.rtc_delay_distribution, o.rtc_delay_temperature);
    std::tie(s.t, s.keep) = rtc_apply_delays(s.t, d, o.convention);
  }
  const torch::Tensor eps = torch::randn_like(actions);
  std::tie(s.x, s.target) = flow_interpolate(actions, eps, s.t, o.convention);
  return s;
}

ForwardOutput flow_matching_loss(const torch::Tensor& v, const FlowTrainingSample& s, const Batch& batch) {
  const torch::Tensor err = (v - s.target) * (v - s.target) * s.keep.unsqueeze(-1);
  Batch masked = batch;
  const torch::Tensor dropped = s.keep < 0.5;
  masked.tensors["action_is_pad"] =
      batch.has("action_is_pad") ? batch.at("action_is_pad").to(torch::kBool) | dropped : dropped;
  const torch::Tensor per_sample = masked_action_mean(err, masked);
  ForwardOutput out;
  out.loss = weighted_sample_mean(per_sample, batch);
  torch::NoGradGuard no_grad;
  out.metrics = {{"flow_mse", per_sample.mean().item<double>()}, {"time_mean", s.t.mean().item<double>()}};
  return out;
}

torch::Tensor flow_sample_actions(const VelocityFn& velocity, int64_t b, int64_t h, int64_t d,
                                  int64_t default_steps, FlowConvention convention,
                                  const PredictOptions& options, std::string_view model) {
  options.validate(model);
  const bool guidance =
      options.rtc_mode == RtcMode::kGuidanceDirect || options.rtc_mode == RtcMode::kGuidanceVjp;
  const bool prefix = options.rtc_mode == RtcMode::kPrefix && options.prefix_length > 0;
  torch::NoGradGuard no_grad;
  const int64_t steps = options.denoising_steps > 0 ? options.denoising_steps : default_steps;
  auto gen = at::detail::createCPUGenerator(options.noise_seed);
  torch::Tensor x = at::randn({b, h, d}, gen, torch::TensorOptions().dtype(torch::kFloat32));
  const int64_t p = (prefix || guidance) ? std::clamp<int64_t>(options.prefix_length, 0, h) : 0;
  torch::Tensor prev;
  if (prefix || guidance) {
    const int64_t need = guidance ? h : p;
    const bool ok = options.prefix_actions.defined() && options.prefix_actions.dim() == 3 &&
                    options.prefix_actions.size(0) == b && options.prefix_actions.size(1) >= need &&
                    options.prefix_actions.size(2) == d;
    if (!ok) {
      throw InvalidArgument(
          fmt::format("{}: RTC mode needs prefix_actions [{}, {}, {}] (the previous chunk, model space){}",
                      model, b, need, d,
                      options.prefix_actions.defined()
                          ? fmt::format("; got [{}]", fmt::join(options.prefix_actions.sizes(), ", "))
                          : ""));
    }
    prev = options.prefix_actions.to(torch::kFloat32);
  }
  torch::Tensor weights;
  if (guidance) {
    const GuidanceWeights schedule = options.schedule == GuidanceSchedule::kExp ? GuidanceWeights::kExp
                                     : options.schedule == GuidanceSchedule::kLinear
                                         ? GuidanceWeights::kLinear
                                     : options.schedule == GuidanceSchedule::kOnes ? GuidanceWeights::kOnes
                                                                                   : GuidanceWeights::kZeros;
    weights = guidance_weights(h, p, schedule);
  }
  auto restore = [&](torch::Tensor& xs) {
    if (prefix) xs.narrow(1, 0, p).copy_(prev.narrow(1, 0, p));
  };
  const double t0 = flow_noise_time(convention), t1 = flow_clean_time(convention);
  const double dt = (t1 - t0) / static_cast<double>(steps);
  restore(x);
  for (int64_t k = 0; k < steps; ++k) {
    const double tk = t0 + dt * static_cast<double>(k);
    torch::Tensor t = torch::full({b, h}, tk);
    if (prefix) t.narrow(1, 0, p).fill_(t1);
    if (guidance) {
      const auto fn = [&](const torch::Tensor& xs) { return velocity(xs, t); };
      x = x + dt * guided_velocity(fn, x, tk, prev, weights, options.max_guidance_weight, convention,
                                   options.rtc_mode == RtcMode::kGuidanceVjp);
    } else {
      x = x + dt * velocity(x, t);
    }
    restore(x);
  }
  return x;
}

}  // namespace fluxvla::models

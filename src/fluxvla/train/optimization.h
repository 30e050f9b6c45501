// Optimizers and learning-rate schedules (registry categories "Optimizer" and "Scheduler";
// issue 7 "Runner").
//
// An Optimizer component builds a torch optimizer over the model's parameter groups (weight
// decay per group: the model decides that norms and biases get none). A Scheduler is a pure
// function of the step, lr(step) = base_lr * factor(step), so resuming needs only the step.
//   Constant       factor 1
//   WarmupCosine   linear 0 -> 1 over warmup_steps, then cosine 1 -> min_lr_ratio at max_steps
//   Linear         linear warmup, then linear 1 -> min_lr_ratio at max_steps
//   Step           warmup, then gamma^(floor((step - warmup) / step_size))
// Thread-safety: none needed (the runner's thread).
#pragma once

#include <torch/torch.h>

#include <memory>
#include <string_view>
#include <tuple>
#include <vector>

#include "fluxvla/core/options.h"
#include "fluxvla/core/registry.h"
#include "fluxvla/models/vla.h"

namespace fluxvla::train {

class Optimizer {
 public:
  static constexpr std::string_view kRegistryCategory = "Optimizer";
  virtual ~Optimizer() = default;
  // The groups' weight_decay values are used as given.
  virtual std::unique_ptr<torch::optim::Optimizer> make(
      const std::vector<models::ParameterGroup>& groups) const = 0;
  virtual double base_lr() const = 0;
  virtual double weight_decay() const = 0;
};

class Scheduler {
 public:
  static constexpr std::string_view kRegistryCategory = "Scheduler";
  using BuildArgs = std::tuple<int64_t>;  // max_steps
  virtual ~Scheduler() = default;
  virtual double factor(int64_t step) const = 0;
};

// Sets every group's lr to base_lr * factor.
void set_learning_rate(torch::optim::Optimizer& optimizer, double lr);

void register_optimization(Registry& registry);

}  // namespace fluxvla::train

#include "fluxvla/train/optimization.h"

#include <cmath>

#include <fmt/format.h>

#include "fluxvla/core/error.h"

namespace fluxvla::train {

namespace {

std::vector<torch::optim::OptimizerParamGroup> torch_groups(const std::vector<models::ParameterGroup>& groups,
                                                            const auto& make_options) {
  std::vector<torch::optim::OptimizerParamGroup> out;
  for (const auto& g : groups) {
    out.emplace_back(g.params, make_options(g.weight_decay));
  }
  return out;
}

struct AdamWOptions {
  double lr = 1e-4;
  std::array<double, 2> betas = {0.9, 0.95};
  double eps = 1e-8;
  double weight_decay = 0.01;
  template <class V>
  void visit(V& v) {
    v.field("lr", &lr, "Peak learning rate.");
    v.field("betas", &betas, "Adam betas.");
    v.field("eps", &eps, "Adam epsilon.");
    v.field("weight_decay", &weight_decay,
            "Decoupled weight decay of the decayed group (norms, biases: none).");
  }
  void validate() const {
    if (!(lr > 0)) throw ConfigError(fmt::format("lr: must be > 0, got {}", lr));
    if (weight_decay < 0) throw ConfigError("weight_decay: must be >= 0");
  }
};

class AdamW final : public Optimizer {
 public:
  using Options = AdamWOptions;
  explicit AdamW(Options o) : o_(o) {}
  std::unique_ptr<torch::optim::Optimizer> make(
      const std::vector<models::ParameterGroup>& groups) const override {
    auto opts = [&](double wd) {
      return std::make_unique<torch::optim::AdamWOptions>(
          torch::optim::AdamWOptions(o_.lr).betas({o_.betas[0], o_.betas[1]}).eps(o_.eps).weight_decay(wd));
    };
    return std::make_unique<torch::optim::AdamW>(torch_groups(groups, opts),
                                                 torch::optim::AdamWOptions(o_.lr));
  }
  double base_lr() const override { return o_.lr; }
  double weight_decay() const override { return o_.weight_decay; }

 private:
  Options o_;
};

struct SgdOptions {
  double lr = 1e-2;
  double momentum = 0.9;
  double weight_decay = 0.0;
  bool nesterov = false;
  template <class V>
  void visit(V& v) {
    v.field("lr", &lr, "Peak learning rate.");
    v.field("momentum", &momentum, "Momentum.");
    v.field("weight_decay", &weight_decay, "L2 weight decay of the decayed group.");
    v.field("nesterov", &nesterov, "Nesterov momentum.");
  }
  void validate() const {
    if (!(lr > 0)) throw ConfigError(fmt::format("lr: must be > 0, got {}", lr));
  }
};

class Sgd final : public Optimizer {
 public:
  using Options = SgdOptions;
  explicit Sgd(Options o) : o_(o) {}
  std::unique_ptr<torch::optim::Optimizer> make(
      const std::vector<models::ParameterGroup>& groups) const override {
    auto opts = [&](double wd) {
      return std::make_unique<torch::optim::SGDOptions>(
          torch::optim::SGDOptions(o_.lr).momentum(o_.momentum).weight_decay(wd).nesterov(o_.nesterov));
    };
    return std::make_unique<torch::optim::SGD>(torch_groups(groups, opts), torch::optim::SGDOptions(o_.lr));
  }
  double base_lr() const override { return o_.lr; }
  double weight_decay() const override { return o_.weight_decay; }

 private:
  Options o_;
};

struct ScheduleOptions {
  int64_t warmup_steps = 0;
  double min_lr_ratio = 0.0;
  int64_t step_size = 1000;
  double gamma = 0.1;
  template <class V>
  void visit(V& v) {
    v.field("warmup_steps", &warmup_steps, "Linear warmup from 0 (not for Constant).");
    v.field("min_lr_ratio", &min_lr_ratio, "Final lr / peak lr (WarmupCosine, Linear).");
    v.field("step_size", &step_size, "Steps between decays (Step).");
    v.field("gamma", &gamma, "Decay factor per step_size (Step).");
  }
  void validate() const {
    if (warmup_steps < 0) throw ConfigError("warmup_steps: must be >= 0");
    if (min_lr_ratio < 0 || min_lr_ratio > 1) throw ConfigError("min_lr_ratio: must be in [0, 1]");
    if (step_size < 1) throw ConfigError("step_size: must be >= 1");
  }
};

struct ConstantOptions {
  template <class V>
  void visit(V&) {}
};

class Constant final : public Scheduler {
 public:
  using Options = ConstantOptions;
  Constant(Options, int64_t) {}
  double factor(int64_t) const override { return 1.0; }
};

enum class Shape { kCosine, kLinear, kStep };

template <Shape kShape>
class Warmup final : public Scheduler {
 public:
  using Options = ScheduleOptions;
  Warmup(Options o, int64_t max_steps) : o_(o), max_steps_(max_steps) {}
  double factor(int64_t step) const override {
    if (step < o_.warmup_steps)
      return static_cast<double>(step + 1) / static_cast<double>(o_.warmup_steps + 1);
    const double span = std::max<int64_t>(1, max_steps_ - o_.warmup_steps);
    const double p = std::min(1.0, static_cast<double>(step - o_.warmup_steps) / span);
    switch (kShape) {
      case Shape::kCosine: return o_.min_lr_ratio + (1 - o_.min_lr_ratio) * 0.5 * (1 + std::cos(M_PI * p));
      case Shape::kLinear: return 1 - (1 - o_.min_lr_ratio) * p;
      case Shape::kStep:
        return std::pow(o_.gamma, static_cast<double>((step - o_.warmup_steps) / o_.step_size));
    }
    return 1.0;
  }

 private:
  Options o_;
  int64_t max_steps_;
};

}  // namespace

void set_learning_rate(torch::optim::Optimizer& optimizer, double lr) {
  for (auto& g : optimizer.param_groups()) g.options().set_lr(lr);
}

void register_optimization(Registry& registry) {
  registry.declare_category<Optimizer>("Optimizers over the model's parameter groups.", "train");
  registry.add<Optimizer, AdamW>("AdamW",
                                 "AdamW (decoupled weight decay; no decay on norms, biases, embeddings).");
  registry.add<Optimizer, Sgd>("SGD", "SGD with momentum.");
  registry.declare_category<Scheduler>("Learning-rate schedules: lr(step) = base_lr * factor(step).",
                                       "train");
  registry.add<Scheduler, Constant>("Constant", "Constant learning rate.");
  registry.add<Scheduler, Warmup<Shape::kLinear>>("Linear",
                                                  "Linear warmup, then linear decay to min_lr_ratio.");
  registry.add<Scheduler, Warmup<Shape::kStep>>("Step", "Linear warmup, then gamma every step_size steps.");
  registry.add<Scheduler, Warmup<Shape::kCosine>>(
      "WarmupCosine", "Linear warmup, then cosine decay to min_lr_ratio at max_steps.");
}

}  // namespace fluxvla::train

#include "fluxvla/eval/mirrored_expert.h"

#include <fmt/format.h>

#include "fluxvla/core/error.h"

namespace fluxvla::eval {

MirroredExpert::MirroredExpert(std::shared_ptr<const sim::Task> task, std::unique_ptr<sim::Env> mirror)
    : task_(std::move(task)), mirror_(std::move(mirror)) {
  info_.name = fmt::format("expert:{}", task_->info().name);
  info_.action_horizon = 1;
  info_.action_dim = mirror_->info().action_dim;
  info_.fps = mirror_->info().control_hz;
}

void MirroredExpert::reset() {
  mirror_->reset(0);  // counters and instruction; the state comes from the env at each step
  expert_ = mirror_->make_expert({});
  steps_ = 0;
}

runtime::PolicyOutput MirroredExpert::predict(const Sample& observation, const runtime::PolicyRequest&) {
  for (const char* key : {"observation.privileged.qpos", "observation.privileged.qvel"}) {
    if (!observation.contains(key)) {
      throw ConfigError(
          fmt::format("eval.expert: the env reports no '{}' to mirror (the env server must expose its "
                      "physics state, as gym_aloha does)",
                      key));
    }
  }
  const Array qpos = observation.array("observation.privileged.qpos").to(DType::kFloat64);
  const Array qvel = observation.array("observation.privileged.qvel").to(DType::kFloat64);
  mirror_->mirror_physics(qpos.span<double>(), qvel.span<double>(), steps_);
  std::vector<double> action(static_cast<size_t>(mirror_->info().action_dim));
  runtime::PolicyOutput out;
  if (!expert_->act(*mirror_, action.data())) return out;
  ++steps_;
  std::vector<float> row(action.begin(), action.end());
  out.actions = Array::from_vector(row, {1, static_cast<int64_t>(row.size())});
  return out;
}

}  // namespace fluxvla::eval

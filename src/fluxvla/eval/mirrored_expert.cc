#include "fluxvla/eval/mirrored_expert.h"

#include <fmt/format.h>

#include "fluxvla/core/error.h"

namespace fluxvla::eval {

MirroredExpert::MirroredExpert(std::shared_ptr<const sim::Task> task, std::unique_ptr<sim::Env> mirror)
    : task_(std::move(task)), mirror_(std::move(mirror)) {}

void MirroredExpert::reset() {
  mirror_->reset(0);  // counters and instruction; the state comes from the env at each step
  expert_ = mirror_->make_expert({});
  steps_ = 0;
}

Array MirroredExpert::predict_chunk(const Sample& observation, uint64_t) {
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
  if (!expert_->act(*mirror_, action.data())) return Array();
  ++steps_;
  std::vector<float> row(action.begin(), action.end());
  return Array::from_vector(row, {1, static_cast<int64_t>(row.size())});
}

}  // namespace fluxvla::eval

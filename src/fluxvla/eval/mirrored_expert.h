// MirroredExpert: a built-in task's scripted expert acting in an external env (issue 15's
// sim-to-sim check: our bimanual expert closed loop in gym-aloha's own env). Every step the
// env's physics state (observation.privileged.qpos / qvel, float64, in the layout of the same
// MJCF) is written into a mirror of the task (sim::Env::mirror_physics), the expert plans on the
// mirror as it would on our simulator, and its action goes to the external env. The mirror never
// steps its own physics. One action per call (H = 1); an expert that gives up returns an empty
// array (the episode fails). Not thread-safe.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "fluxvla/eval/closed_loop.h"
#include "fluxvla/sim/env.h"

namespace fluxvla::eval {

class MirroredExpert final : public ActionSource {
 public:
  MirroredExpert(std::shared_ptr<const sim::Task> task, std::unique_ptr<sim::Env> mirror);
  const runtime::PolicyInfo& info() const override { return info_; }
  void reset() override;
  // One action (H = 1) from the expert acting on the mirrored state; RTC is not used.
  runtime::PolicyOutput predict(const Sample& observation, const runtime::PolicyRequest& request) override;
  int64_t stats_dim(const std::string&) const override { return 0; }

 private:
  std::shared_ptr<const sim::Task> task_;
  std::unique_ptr<sim::Env> mirror_;
  std::unique_ptr<sim::Expert> expert_;
  runtime::PolicyInfo info_;
  int64_t steps_ = 0;
};

}  // namespace fluxvla::eval

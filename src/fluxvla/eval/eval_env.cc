#include "fluxvla/eval/eval_env.h"

#include <fmt/format.h>

#include "fluxvla/sim/env.h"

namespace fluxvla::eval {

void Fnv1a::add(const void* data, size_t size) {
  const auto* b = static_cast<const unsigned char*>(data);
  for (size_t i = 0; i < size; ++i) h_ = (h_ ^ b[i]) * 0x100000001b3ull;
}

std::string Fnv1a::hex() const { return fmt::format("{:016x}", h_); }

SimEvalEnv::SimEvalEnv(std::unique_ptr<sim::Env> env) : env_(std::move(env)) {
  const sim::TaskInfo& t = env_->info();
  info_.name = t.name, info_.suite = t.suite, info_.action_dim = t.action_dim, info_.horizon = t.horizon;
  info_.control_hz = t.control_hz, info_.video_cameras = t.cameras;
}

SimEvalEnv::~SimEvalEnv() = default;

void SimEvalEnv::reset(uint64_t seed) { env_->reset(seed); }
void SimEvalEnv::observe(Sample* out) { env_->observe(out); }

EvalStep SimEvalEnv::step(std::span<const double> action) {
  // The episode loop owns the horizon (it may differ from the task's and excludes settle steps).
  const sim::StepResult r = env_->step(action);
  return {r.reward, r.success, r.success};
}

void SimEvalEnv::frame(const std::string& camera, Array* rgb) { env_->render(camera, rgb); }
std::string SimEvalEnv::instruction() const { return env_->instruction(); }

std::string SimEvalEnv::state_digest() const {
  Fnv1a h;
  h.add(env_->data()->qpos, sizeof(double) * static_cast<size_t>(env_->model()->nq));
  h.add(env_->data()->qvel, sizeof(double) * static_cast<size_t>(env_->model()->nv));
  return h.hex();
}

void EvalEnv::hold_action(std::vector<double>* last) {
  if (last->empty()) last->assign(static_cast<size_t>(info().action_dim), 0.0);
}

void SimEvalEnv::hold_action(std::vector<double>* last) {
  if (last->empty() && env_->info().action_space == sim::ActionSpace::kJointPosition) {
    Sample obs;
    env_->observe(&obs);
    sim::hold_action(env_->info(), &obs.array("observation.state"), last);
    return;
  }
  sim::hold_action(env_->info(), nullptr, last);
}

}  // namespace fluxvla::eval

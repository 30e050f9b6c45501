#include "fluxvla/sim/env.h"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>
#include <fmt/ranges.h>

#include "fluxvla/core/error.h"

namespace fluxvla::sim {

std::string observation_camera_name(const std::string& model_name) {
  const size_t slash = model_name.rfind('/');
  return slash == std::string::npos ? model_name : model_name.substr(slash + 1);
}

namespace {

Array& array_slot(Sample* out, const std::string& key, DType dtype, const Shape& shape) {
  SampleValue* v = out->find(key);
  Array* a = v != nullptr ? std::get_if<Array>(v) : nullptr;
  if (a == nullptr || a->dtype() != dtype || a->shape() != shape) out->set(key, Array::zeros(dtype, shape));
  return out->array(key);
}

}  // namespace

Env::Env(TaskInfo info, ModelPtr model, const EnvOptions& options)
    : info_(std::move(info)), options_(options), model_(std::move(model)), data_(make_data(model_.get())) {
  const double period = 1.0 / info_.control_hz;
  substeps_ = std::max(1, static_cast<int>(std::lround(period / model_->opt.timestep)));
  if (std::fabs(substeps_ * model_->opt.timestep - period) > 1e-9) {
    throw ConfigError(fmt::format("task '{}': control period {} s is not a multiple of the physics step {} s",
                                  info_.name, period, model_->opt.timestep));
  }
  const std::vector<std::string> cameras = options.cameras ? *options.cameras : info_.cameras;
  for (const std::string& c : cameras) {
    camera_ids_.push_back(
        require_id(model_.get(), mjOBJ_CAMERA, c, fmt::format("task '{}' cameras", info_.name)));
    camera_names_.push_back(observation_camera_name(c));
  }
  for (const std::string& o : info_.objects)
    object_bodies_.push_back(
        require_id(model_.get(), mjOBJ_BODY, o, fmt::format("task '{}' objects", info_.name)));
  if (!camera_ids_.empty()) {
    prepare_offscreen(model_.get(), options.image_width, options.image_height);
    renderer_ = std::make_unique<CameraRenderer>(
        model_.get(),
        RenderOptions{.width = options.image_width, .height = options.image_height, .backend = options.gl});
  }
}

Env::~Env() = default;

void Env::begin_episode(std::string instruction) {
  instruction_ = std::move(instruction);
  steps_ = 0;
  succeeded_ = false;
}

StepResult Env::step(std::span<const double> action) {
  if (static_cast<int>(action.size()) != info_.action_dim) {
    throw InvalidArgument(fmt::format("task '{}': action has {} values, the {} interface takes {}",
                                      info_.name, action.size(), to_string(info_.action_space),
                                      info_.action_dim));
  }
  for (size_t i = 0; i < action.size(); ++i) {
    if (!std::isfinite(action[i]))
      throw InvalidArgument(fmt::format("action[{}] = {}: not finite", i, action[i]));
  }
  apply_action(action.data());
  for (int s = 0; s < substeps_; ++s) {
    before_substep();
    mj_step(model_.get(), data_.get());
  }
  mj_forward(model_.get(), data_.get());  // contacts and positions of the state the policy sees
  ++steps_;
  StepResult r;
  r.success = success();
  succeeded_ = succeeded_ || r.success;
  r.reward = staged_reward();
  r.done = r.success || steps_ >= info_.horizon;
  return r;
}

void Env::mirror_physics(std::span<const double> qpos, std::span<const double> qvel, int64_t steps) {
  if (static_cast<int>(qpos.size()) != model_->nq || static_cast<int>(qvel.size()) != model_->nv) {
    throw InvalidArgument(
        fmt::format("task '{}': mirrored state has {} qpos / {} qvel values, the model has {} / {}",
                    info_.name, qpos.size(), qvel.size(), model_->nq, model_->nv));
  }
  std::copy(qpos.begin(), qpos.end(), data_->qpos);
  std::copy(qvel.begin(), qvel.end(), data_->qvel);
  mj_forward(model_.get(), data_.get());
  steps_ = steps;
}

void Env::observe(Sample* out) {
  for (size_t i = 0; i < camera_ids_.size(); ++i) {
    Array& rgb = array_slot(out, "observation.images." + camera_names_[i], DType::kUInt8,
                            {options_.image_height, options_.image_width, 3});
    renderer_->render(data_.get(), camera_ids_[i], &rgb);
  }
  write_state(
      array_slot(out, "observation.state", DType::kFloat32, {info_.state_dim}).mutable_span<float>().data());
  write_joint_state(array_slot(out, "observation.joint_state", DType::kFloat32, {info_.joint_dim})
                        .mutable_span<float>()
                        .data());
  const int64_t n = static_cast<int64_t>(object_bodies_.size());
  float* poses = array_slot(out, "observation.privileged.object_poses", DType::kFloat32, {7 * n})
                     .mutable_span<float>()
                     .data();
  for (int64_t k = 0; k < n; ++k) {
    const int b = object_bodies_[static_cast<size_t>(k)];
    for (int i = 0; i < 3; ++i) poses[7 * k + i] = static_cast<float>(data_->xpos[3 * b + i]);
    for (int i = 0; i < 4; ++i) poses[7 * k + 3 + i] = static_cast<float>(data_->xquat[4 * b + i]);
  }
  out->set("task", instruction_);
}

std::vector<double> Env::part_poses() const {
  std::vector<double> out;
  auto add = [&](const std::string& name) {
    const int b = require_id(model_.get(), mjOBJ_BODY, name, fmt::format("task '{}'", info_.name));
    for (int i = 0; i < 3; ++i) out.push_back(data_->xpos[3 * b + i]);
    for (int i = 0; i < 4; ++i) out.push_back(data_->xquat[4 * b + i]);
  };
  for (const std::string& o : info_.objects) add(o);
  for (const std::string& f : info_.fixtures) add(f);
  return out;
}

void Env::render(const std::string& camera, Array* rgb) {
  if (!renderer_) {
    prepare_offscreen(model_.get(), options_.image_width, options_.image_height);
    renderer_ = std::make_unique<CameraRenderer>(model_.get(), RenderOptions{.width = options_.image_width,
                                                                             .height = options_.image_height,
                                                                             .backend = options_.gl});
  }
  const int id = require_id(model_.get(), mjOBJ_CAMERA, camera, fmt::format("task '{}'", info_.name));
  renderer_->render(data_.get(), id, rgb);
}

std::vector<std::string> resolve_cameras(const TaskInfo& info,
                                         const std::vector<std::string>& observation_names) {
  std::vector<std::string> cameras, offered;
  for (const std::string& c : info.cameras) offered.push_back(observation_camera_name(c));
  for (const std::string& want : observation_names) {
    const auto it = std::find(offered.begin(), offered.end(), want);
    if (it == offered.end()) {
      throw ConfigError(fmt::format("task '{}' has no camera '{}' that the policy reads (it has: {})",
                                    info.name, want, fmt::join(offered, ", ")));
    }
    cameras.push_back(info.cameras[static_cast<size_t>(it - offered.begin())]);
  }
  return cameras;
}

void hold_action(const TaskInfo& info, const Array* state, std::vector<double>* action) {
  if (info.action_space == ActionSpace::kDeltaEef) {
    const double gripper = action->empty() ? -1.0 : action->back();
    action->assign(static_cast<size_t>(info.action_dim), 0.0);
    action->back() = gripper;
    return;
  }
  if (!action->empty()) return;
  action->assign(static_cast<size_t>(info.action_dim), 0.0);
  if (state != nullptr && state->numel() == info.action_dim) {
    for (int64_t i = 0; i < state->numel(); ++i)
      (*action)[static_cast<size_t>(i)] = state->value_as_double(i);
  }
}

}  // namespace fluxvla::sim

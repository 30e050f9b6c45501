#include "fluxvla/eval/closed_loop.h"

#include <array>
#include <chrono>
#include <cmath>

#include <fmt/format.h>

#include "fluxvla/core/error.h"
#include "fluxvla/core/rng.h"
#include "fluxvla/core/timing.h"
#include "fluxvla/data/lerobot/info.h"
#include "fluxvla/data/pipeline/data_config.h"
#include "fluxvla/io/video_encoder.h"
#include "fluxvla/models/tensor_convert.h"
#include "fluxvla/runtime/chunk_schedule.h"

namespace fluxvla::eval {

namespace fs = std::filesystem;

namespace {

constexpr std::string_view kImagePrefix = "observation.images.";

// An independent stream per (episode, chunk): neighbouring episode seeds must not share noise
// shifted by one chunk.
uint64_t chunk_seed(uint64_t episode_seed, int64_t chunk) {
  return Rng(episode_seed).fork(static_cast<uint64_t>(chunk)).next_u64();
}

// Zero-pads a 1-D float array to `dim` values (the dataset padded object poses to its widest task).
Array pad_vector(const Array& a, int64_t dim) {
  const Array f = a.to(DType::kFloat32);
  if (dim <= f.numel()) return f;
  Array out = Array::zeros(DType::kFloat32, {dim});
  std::copy(f.span<float>().begin(), f.span<float>().end(), out.mutable_span<float>().begin());
  return out;
}

}  // namespace

ClosedLoopPolicy::ClosedLoopPolicy(const Registry& registry, train::Policy policy, double fps,
                                   models::PredictOptions predict)
    : policy_(std::move(policy)), predict_(predict) {
  const ConfigValue* data = policy_.config.find("data");
  if (data == nullptr || data->find("collator") == nullptr)
    throw FormatError(
        fmt::format("artifact {}: its config has no `data.collator` section", policy_.dir.string()));
  adapter_ = data::build_online_adapter(registry, *data, policy_.stats, fps);
  collator_ = registry.build<data::Collator>(*data->find("collator"), "data.collator");
  predict_.validate("ClosedLoopPolicy");
  for (const std::string& key : policy_.env.cameras) {
    if (key.rfind(kImagePrefix, 0) != 0)
      throw FormatError(
          fmt::format("artifact {}: camera key '{}' is not observation.images.*", policy_.dir.string(), key));
    info_.cameras.push_back(key.substr(kImagePrefix.size()));
  }
  info_.name = policy_.dir.string();
  info_.action_horizon = policy_.env.action_horizon;
  info_.model_action_dim = policy_.env.action_dim;
  const int64_t robot_dim = stats_dim("action");
  info_.action_dim = robot_dim > 0 ? robot_dim : policy_.env.action_dim;
  info_.fps = fps;
  const models::RtcSupport rtc = policy_.model->rtc_support();
  info_.rtc = {.prefix = rtc.prefix, .guidance = rtc.guidance, .trained_max_delay = rtc.trained_max_delay};
}

void ClosedLoopPolicy::reset() { adapter_->reset(); }

std::optional<data::lerobot::DatasetInfo> training_dataset_info(const train::Policy& policy) {
  const ConfigValue* data = policy.config.find("data");
  const ConfigValue* ds = data ? data->find("dataset") : nullptr;
  const ConfigValue* root = ds ? ds->find("root") : nullptr;
  if (root == nullptr || !root->is_string()) return std::nullopt;
  try {
    return data::lerobot::DatasetInfo::load(root->as_string());
  } catch (const Error&) {
    return std::nullopt;  // moved or deleted since training
  }
}

std::pair<int, int> ClosedLoopPolicy::camera_size() const {
  if (const std::optional<data::lerobot::DatasetInfo> info = training_dataset_info(policy_);
      info && !policy_.env.cameras.empty()) {
    try {
      const data::lerobot::FeatureSpec& f = info->feature(policy_.env.cameras.front());
      if (f.shape.size() == 3) {
        const int64_t h = f.channels_first ? f.shape[1] : f.shape[0],
                      w = f.channels_first ? f.shape[2] : f.shape[1];
        return {static_cast<int>(w), static_cast<int>(h)};
      }
    } catch (const Error&) {
      // the camera is not a feature of that dataset: the model's input size is used
    }
  }
  if (policy_.env.image_width > 0)
    return {static_cast<int>(policy_.env.image_width), static_cast<int>(policy_.env.image_height)};
  return {224, 224};
}

int64_t ClosedLoopPolicy::stats_dim(const std::string& key) const {
  if (!policy_.stats) return 0;
  for (const std::string& group : policy_.stats->groups()) {
    if (policy_.stats->has(group, key)) return policy_.stats->get(group, key).dim();
  }
  return 0;
}

namespace {

models::RtcMode model_rtc_mode(runtime::RtcRoute route) {
  switch (route) {
    case runtime::RtcRoute::kNone: return models::RtcMode::kNone;
    case runtime::RtcRoute::kPrefix:
    case runtime::RtcRoute::kTrainingTime: return models::RtcMode::kPrefix;
    case runtime::RtcRoute::kGuidanceVjp: return models::RtcMode::kGuidanceVjp;
    case runtime::RtcRoute::kGuidanceDirect: return models::RtcMode::kGuidanceDirect;
  }
  return models::RtcMode::kNone;
}

models::GuidanceSchedule model_schedule(runtime::RtcSchedule s) {
  switch (s) {
    case runtime::RtcSchedule::kExp: return models::GuidanceSchedule::kExp;
    case runtime::RtcSchedule::kLinear: return models::GuidanceSchedule::kLinear;
    case runtime::RtcSchedule::kOnes: return models::GuidanceSchedule::kOnes;
    case runtime::RtcSchedule::kZeros: return models::GuidanceSchedule::kZeros;
  }
  return models::GuidanceSchedule::kExp;
}

}  // namespace

runtime::PolicyOutput ClosedLoopPolicy::predict(const Sample& observation,
                                                const runtime::PolicyRequest& request) {
  runtime::PolicyOutput out;
  Stopwatch sw;
  const Sample input = adapter_->prepare(observation);
  const Sample batch = collator_->collate({input});
  out.timing.preprocess_s = sw.elapsed_s();
  models::PredictOptions o = predict_;
  o.noise_seed = request.noise_seed;
  const runtime::RtcInputs& rtc = request.rtc;
  if (rtc.route != runtime::RtcRoute::kNone) {
    if (const std::string why = info_.rtc.refusal(rtc.route); !why.empty())
      throw InvalidArgument(
          fmt::format("policy {}: RTC route '{}': {}", info_.name, runtime::to_string(rtc.route), why));
    if (rtc.prefix.ndim() != 2 || rtc.prefix.dim(0) != info_.action_horizon ||
        rtc.prefix.dim(1) != info_.model_action_dim)
      throw InvalidArgument(fmt::format("policy {}: RTC prefix {} is not [H = {}, D_m = {}] (model space)",
                                        info_.name, rtc.prefix.describe(), info_.action_horizon,
                                        info_.model_action_dim));
    o.rtc_mode = model_rtc_mode(rtc.route);
    o.prefix_actions = models::tensor_from_array(rtc.prefix.to(DType::kFloat32)).unsqueeze(0);
    o.prefix_length = rtc.prefix_length;
    o.schedule = model_schedule(rtc.schedule);
    o.max_guidance_weight = rtc.max_guidance_weight;
  }
  sw.restart();
  torch::Tensor pred;
  {
    torch::NoGradGuard no_grad;  // the VJP sampler turns autograd on where it needs it
    pred = policy_.model->predict_action(models::batch_from_sample(batch), o).detach();
  }
  out.timing.model_s = sw.elapsed_s();
  if (pred.dim() != 3 || pred.size(0) != 1) {
    throw Error(fmt::format("policy {} returned actions of shape {} (expected [1, H, D])",
                            policy_.dir.string(), fmt::join(pred.sizes().vec(), ", ")));
  }
  sw.restart();
  out.model_actions = models::array_from_tensor(pred[0].to(torch::kFloat32).contiguous());
  out.actions = adapter_->postprocess(out.model_actions).to(DType::kFloat32);
  out.timing.denormalize_s = sw.elapsed_s();
  return out;
}

namespace {

// The phases of one episode: setup (reset, settle, video), the chunk loop, finish (result).
class Episode {
 public:
  Episode(EvalEnv& env, ActionSource& policy, const EmbodimentMapping& embodiment, const EpisodeSpec& spec,
          const RolloutOptions& options)
      : env_(env), policy_(policy), embodiment_(embodiment), spec_(spec), o_(options) {
    horizon_ = o_.horizon > 0 ? o_.horizon : env_.info().horizon;
    const int64_t h = policy_.info().action_horizon;
    execute_ = o_.execute_steps > 0 ? o_.execute_steps : h;
    if (execute_ > h) {
      throw ConfigError(
          fmt::format("execute_steps {} exceeds the policy's action horizon {} (1 <= K <= H)", execute_, h));
    }
    object_dim_ = policy_.stats_dim("observation.privileged.object_poses");
    if (const std::string why = policy_.info().rtc.refusal(o_.rtc.route); !why.empty())
      throw ConfigError(fmt::format("eval.rtc.route: '{}' cannot be honoured by policy {}: {}",
                                    runtime::to_string(o_.rtc.route), policy_.info().name, why));
    if (o_.inference_delay_steps < 0)
      throw ConfigError(
          fmt::format("eval.inference_delay_steps: must be >= 0, got {}", o_.inference_delay_steps));
  }

  void setup(const fs::path& video_file) {
    env_.reset(spec_.seed);
    policy_.reset();
    if (!video_file.empty()) {
      camera_ = !o_.video_camera.empty() ? o_.video_camera
                : !env_.info().video_cameras.empty()
                    ? env_.info().video_cameras.front()
                    : throw ConfigError(
                          fmt::format("task '{}' has no camera to record videos from", spec_.task_name));
      fs::create_directories(video_file.parent_path());
      env_.frame(camera_, &frame_);
      io::VideoEncoderOptions vo;
      vo.codec = io::VideoCodec::kH264;
      vo.fps = static_cast<int>(std::lround(env_.info().control_hz));
      vo.crf = 28;
      vo.gop = 30;
      vo.num_threads = 1;
      video_ = std::make_unique<io::VideoEncoder>(video_file, static_cast<int>(frame_.dim(1)),
                                                  static_cast<int>(frame_.dim(0)), vo);
      video_->add_frame(frame_);
    }
    std::vector<double> noop = o_.noop_action;
    if (noop.empty()) noop.assign(static_cast<size_t>(env_.info().action_dim), 0.0);
    for (int64_t s = 0; s < o_.settle_steps && !last_.done; ++s) step(noop, -1);
    history_count_ = 0;
    settled_steps_ = steps_;
  }

  void loop() {
    const int64_t env_dim = env_.info().action_dim;
    const int64_t policy_dim = embodiment_.action ? embodiment_.action->from_dim() : env_dim;
    runtime::ScheduleOptions so;
    so.horizon = policy_.info().action_horizon;
    so.action_dim = policy_dim;
    so.period_s = 1.0 / env_.info().control_hz;
    so.execute_steps = execute_;
    so.asynchronous = o_.asynchronous;
    so.rtc = o_.rtc;
    runtime::ActionChunkSchedule schedule(so);
    std::vector<double> row(static_cast<size_t>(policy_dim));
    std::vector<double> action(static_cast<size_t>(env_dim));
    while (!last_.done && steps_ - settled_steps_ < horizon_ && failure_.empty()) {
      const int64_t k = steps_ - settled_steps_;
      const double t = static_cast<double>(k) * so.period_s;
      if (pending_ && pending_->ready_step <= k) install(schedule, t);
      if (!pending_ && schedule.wants_request(t)) {
        if (!request(schedule, t, policy_dim)) break;
        if (o_.inference_delay_steps == 0) {
          install(schedule, t);
        } else if (!o_.asynchronous) {
          // The robot holds while the chunk is computed; it then starts at once.
          for (int64_t i = 0; i < o_.inference_delay_steps && !last_.done &&
                              steps_ - settled_steps_ < horizon_ && failure_.empty();
               ++i)
            hold();
          install(schedule, static_cast<double>(steps_ - settled_steps_) * so.period_s);
          continue;
        }
      }
      runtime::CommandRecord rec;
      if (!schedule.command_at(t, row, &rec)) {
        hold();
        continue;
      }
      if (embodiment_.action) {
        embodiment_.action->apply(std::span<const double>(row), std::span<double>(action));
      } else {
        action = row;
      }
      for (double v : action) {
        if (!std::isfinite(v)) failure_ = fmt::format("non-finite action at step {}", steps_);
      }
      if (!failure_.empty()) break;
      step(action, rec.chunk);
    }
    stale_rows_ = schedule.stats().stale_rows;
  }

  EpisodeResult finish(const std::string& video_path, double seconds) {
    if (video_) video_->finish();
    EpisodeResult r;
    r.index = spec_.index, r.task = spec_.task_name, r.suite = spec_.suite, r.trial = spec_.trial;
    r.seed = spec_.seed, r.steps = steps_, r.success = last_.success, r.reward = last_.reward;
    r.duration_s = seconds, r.chunks = chunks_, r.instruction = env_.instruction(), r.video = video_path;
    r.failure = last_.success       ? ""
                : !failure_.empty() ? failure_
                : last_.done        ? "ended by the env"
                                    : "horizon";
    r.state_digest = env_.state_digest();
    r.holds = holds_;
    r.stale_rows = stale_rows_;
    r.boundary_delta = boundary_.mean_delta(), r.boundary_jerk = boundary_.mean_jerk();
    r.interior_delta = interior_.mean_delta(), r.interior_jerk = interior_.mean_jerk();
    return r;
  }

 private:
  // A prediction in flight (simulated inference delay).
  struct Pending {
    runtime::PolicyOutput out;
    double t_obs = 0;
    int64_t ready_step = 0;
  };

  // false: the source gave up or failed (failure_ says why).
  bool request(runtime::ActionChunkSchedule& schedule, double t, int64_t policy_dim) {
    Sample obs;
    env_.observe(&obs);
    adapt_observation(&obs);
    runtime::PolicyRequest req;
    req.noise_seed = chunk_seed(spec_.seed, chunks_++);
    req.rtc = schedule.rtc_inputs(t);
    schedule.on_request(t, t);
    runtime::PolicyOutput out = policy_.predict(obs, req);
    if (out.actions.numel() == 0) {
      failure_ = fmt::format("the policy gave up at step {}", steps_);
      return false;
    }
    if (out.actions.dim(1) != policy_dim) {
      throw InvalidArgument(
          fmt::format("task '{}': the policy's actions have {} values, the environment takes {}",
                      spec_.task_name, out.actions.dim(1), policy_dim));
    }
    const int64_t k = steps_ - settled_steps_;
    pending_ = Pending{std::move(out), t, k + o_.inference_delay_steps};
    return true;
  }

  // Installs the pending chunk as available at `t_ready` (synchronous: it also starts there).
  void install(runtime::ActionChunkSchedule& schedule, double t_ready) {
    Pending p = std::move(*pending_);
    pending_.reset();
    const Array& a = p.out.actions;
    const int64_t h = schedule.options().horizon;
    if (a.dim(0) < h)
      throw InvalidArgument(fmt::format("task '{}': the policy returned {} actions, its horizon is {}",
                                        spec_.task_name, a.dim(0), h));
    std::vector<double> rows(static_cast<size_t>(h * a.dim(1)));
    const Array f = a.to(DType::kFloat32);
    for (int64_t i = 0; i < h * a.dim(1); ++i) rows[static_cast<size_t>(i)] = f.span<float>()[i];
    const double t_obs = o_.asynchronous ? p.t_obs : t_ready;
    schedule.install(rows, std::move(p.out.model_actions), t_obs, t_ready);
  }

  void hold() {
    env_.hold_action(&last_action_);
    ++holds_;
    step(last_action_, -1);
  }

  // Discontinuity statistics of the executed actions (see EpisodeResult).
  struct Discontinuity {
    double delta = 0, jerk = 0;
    int64_t n_delta = 0, n_jerk = 0;
    double mean_delta() const { return n_delta > 0 ? delta / static_cast<double>(n_delta) : 0.0; }
    double mean_jerk() const { return n_jerk > 0 ? jerk / static_cast<double>(n_jerk) : 0.0; }
  };

  void record_action(const std::vector<double>& action, int64_t chunk) {
    // The last 4 actions in a ring (no allocation once each slot has its size): back(i) is a_(k-i).
    history_[history_count_ % history_.size()].assign(action.begin(), action.end());
    ++history_count_;
    const auto back = [&](size_t i) -> const std::vector<double>& {
      return history_[(history_count_ - 1 - i) % history_.size()];
    };
    const size_t n = std::min(history_count_, history_.size());
    if (n >= 2 && chunk >= 0) {
      Discontinuity& d = chunk != last_chunk_ && last_chunk_ >= 0 ? boundary_ : interior_;
      double dd = 0, jj = 0;
      for (size_t j = 0; j < action.size(); ++j) {
        const double a0 = back(0)[j], a1 = back(1)[j];
        dd += (a0 - a1) * (a0 - a1);
        if (n >= 4) {
          const double third = a0 - 3 * a1 + 3 * back(2)[j] - back(3)[j];
          jj += third * third;
        }
      }
      d.delta += std::sqrt(dd), ++d.n_delta;
      if (n >= 4) d.jerk += std::sqrt(jj), ++d.n_jerk;
    }
    if (chunk >= 0) last_chunk_ = chunk;
  }

  void step(const std::vector<double>& action, int64_t chunk) {
    if (chunk >= 0) last_action_ = action;
    record_action(action, chunk);
    try {
      last_ = env_.step(action);
    } catch (const EnvStepError& e) {
      failure_ = fmt::format("env error at step {}: {}", steps_, e.what());
      last_ = EvalStep{.reward = last_.reward, .success = false, .done = true};
      return;
    }
    ++steps_;
    if (video_) {
      env_.frame(camera_, &frame_);
      video_->add_frame(frame_);
    }
  }

  void adapt_observation(Sample* obs) const {
    if (object_dim_ > 0 && obs->contains("observation.privileged.object_poses")) {
      obs->set("observation.privileged.object_poses",
               pad_vector(obs->array("observation.privileged.object_poses"), object_dim_));
    }
    if (embodiment_.state) {
      const Array raw = obs->array("observation.state").to(DType::kFloat32);
      Array mapped = Array::uninitialized(DType::kFloat32, {embodiment_.state->to_dim()});
      embodiment_.state->apply(raw.span<float>(), mapped.mutable_span<float>());
      obs->set("observation.state", std::move(mapped));
    }
  }

  EvalEnv& env_;
  ActionSource& policy_;
  const EmbodimentMapping& embodiment_;
  const EpisodeSpec& spec_;
  const RolloutOptions& o_;
  int64_t horizon_ = 0, execute_ = 0, object_dim_ = 0, chunks_ = 0, steps_ = 0, settled_steps_ = 0;
  int64_t holds_ = 0, stale_rows_ = 0, last_chunk_ = -1;
  std::optional<Pending> pending_;
  std::vector<double> last_action_;
  std::array<std::vector<double>, 4> history_;
  size_t history_count_ = 0;
  Discontinuity boundary_, interior_;
  EvalStep last_;
  std::string failure_;
  std::string camera_;
  Array frame_;
  std::unique_ptr<io::VideoEncoder> video_;
};

}  // namespace

EpisodeResult run_episode(EvalEnv& env, ActionSource& policy, const EmbodimentMapping& embodiment,
                          const EpisodeSpec& spec, const RolloutOptions& options, const fs::path& out_dir,
                          const std::string& video_path) {
  const auto start = std::chrono::steady_clock::now();
  Episode episode(env, policy, embodiment, spec, options);
  episode.setup(video_path.empty() ? fs::path() : out_dir / video_path);
  episode.loop();
  return episode.finish(video_path,
                        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
}

}  // namespace fluxvla::eval

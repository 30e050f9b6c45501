#include "fluxvla/eval/closed_loop.h"

#include <chrono>
#include <cmath>

#include <fmt/format.h>

#include "fluxvla/core/error.h"
#include "fluxvla/core/rng.h"
#include "fluxvla/data/pipeline/data_config.h"
#include "fluxvla/io/video_encoder.h"
#include "fluxvla/models/tensor_convert.h"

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
    cameras_.push_back(key.substr(kImagePrefix.size()));
  }
}

void ClosedLoopPolicy::reset() { adapter_->reset(); }

int64_t ClosedLoopPolicy::stats_dim(const std::string& key) const {
  if (!policy_.stats) return 0;
  for (const std::string& group : policy_.stats->groups()) {
    if (policy_.stats->has(group, key)) return policy_.stats->get(group, key).dim();
  }
  return 0;
}

Array ClosedLoopPolicy::predict_chunk(const Sample& observation, uint64_t noise_seed) {
  const Sample input = adapter_->prepare(observation);
  const Sample batch = collator_->collate({input});
  models::PredictOptions o = predict_;
  o.noise_seed = noise_seed;
  torch::NoGradGuard no_grad;
  const torch::Tensor pred = policy_.model->predict_action(models::batch_from_sample(batch), o);
  if (pred.dim() != 3 || pred.size(0) != 1) {
    throw Error(fmt::format("policy {} returned actions of shape {} (expected [1, H, D])",
                            policy_.dir.string(), fmt::join(pred.sizes().vec(), ", ")));
  }
  return adapter_->postprocess(models::array_from_tensor(pred[0].contiguous())).to(DType::kFloat32);
}

namespace {

// The phases of one episode: setup (reset, settle, video), the chunk loop, finish (result).
class Episode {
 public:
  Episode(EvalEnv& env, ActionSource& policy, const EmbodimentMapping& embodiment, const EpisodeSpec& spec,
          const RolloutOptions& options)
      : env_(env), policy_(policy), embodiment_(embodiment), spec_(spec), o_(options) {
    horizon_ = o_.horizon > 0 ? o_.horizon : env_.info().horizon;
    const int64_t h = policy_.action_horizon();
    execute_ = o_.execute_steps > 0 ? o_.execute_steps : h;
    if (execute_ > h) {
      throw ConfigError(
          fmt::format("execute_steps {} exceeds the policy's action horizon {} (1 <= K <= H)", execute_, h));
    }
    object_dim_ = policy_.stats_dim("observation.privileged.object_poses");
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
    for (int64_t s = 0; s < o_.settle_steps && !last_.done; ++s) step(noop);
    settled_steps_ = steps_;
  }

  void loop() {
    std::vector<double> action(static_cast<size_t>(env_.info().action_dim));
    while (!last_.done && steps_ - settled_steps_ < horizon_ && failure_.empty()) {
      Sample obs;
      env_.observe(&obs);
      adapt_observation(&obs);
      const Array chunk = policy_.predict_chunk(obs, chunk_seed(spec_.seed, chunks_++));
      if (chunk.numel() == 0) {
        failure_ = fmt::format("the policy gave up at step {}", steps_);
        break;
      }
      const int64_t d = chunk.dim(1);
      const int64_t env_dim = env_.info().action_dim;
      const int64_t policy_dim = embodiment_.action ? embodiment_.action->from_dim() : env_dim;
      if (d != policy_dim) {
        throw InvalidArgument(
            fmt::format("task '{}': the policy's actions have {} values, the environment takes {}",
                        spec_.task_name, d, policy_dim));
      }
      std::vector<double> row(static_cast<size_t>(d));
      for (int64_t k = 0; k < execute_ && !last_.done && steps_ - settled_steps_ < horizon_; ++k) {
        for (int64_t j = 0; j < d; ++j) row[static_cast<size_t>(j)] = chunk.at<float>({k, j});
        if (embodiment_.action) {
          embodiment_.action->apply(std::span<const double>(row), std::span<double>(action));
        } else {
          action = row;
        }
        for (double v : action) {
          if (!std::isfinite(v)) failure_ = fmt::format("non-finite action at step {}", steps_);
        }
        if (!failure_.empty()) break;
        step(action);
        if (!failure_.empty()) break;
      }
    }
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
    return r;
  }

 private:
  void step(const std::vector<double>& action) {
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

#include "fluxvla/sim/sim_operator.h"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>

#include "fluxvla/core/error.h"
#include "fluxvla/core/rng.h"
#include "fluxvla/core/timing.h"
#include "fluxvla/runtime/runner.h"

namespace fluxvla::sim {

namespace {

constexpr std::string_view kImagePrefix = "observation.images.";
constexpr const char* kState = "observation.state";

}  // namespace

void SimOperatorOptions::validate() const {
  for (const auto& [name, value] : {std::pair{"state_latency_s", state_latency_s},
                                    {"camera_latency_s", camera_latency_s},
                                    {"jitter_s", jitter_s},
                                    {"min_command_interval_s", min_command_interval_s},
                                    {"sync_tolerance_s", sync_tolerance_s},
                                    {"max_age_s", max_age_s}}) {
    if (!(value >= 0) || !std::isfinite(value))
      throw ConfigError(fmt::format("{}: must be a finite value >= 0, got {}", name, value));
  }
  if (!(camera_dropout >= 0 && camera_dropout <= 1))
    throw ConfigError(fmt::format("camera_dropout: must be in [0, 1], got {}", camera_dropout));
  if (dropout_from_s >= 0 && !(dropout_to_s > dropout_from_s))
    throw ConfigError(
        fmt::format("dropout_to_s: {} must exceed dropout_from_s {}", dropout_to_s, dropout_from_s));
}

SimOperator::SimOperator(std::shared_ptr<const Task> task, EnvOptions env_options, SimOperatorOptions options)
    : task_(std::move(task)),
      env_options_(std::move(env_options)),
      o_(options),
      channel_(task_->info().action_dim, options.min_command_interval_s) {
  o_.validate();
  const TaskInfo& ti = task_->info();
  period_s_ = 1.0 / ti.control_hz;
  info_.name = fmt::format("sim:{}", ti.name);
  info_.action_dim = ti.action_dim;
  info_.control_hz = ti.control_hz;
  // The non-image keys come from a probe env that renders nothing.
  EnvOptions probe_options = env_options_;
  probe_options.cameras = std::vector<std::string>{};
  const std::unique_ptr<Env> probe = task_->make_env(probe_options);
  probe->reset(0);
  Sample obs;
  probe->observe(&obs);
  std::vector<std::string> cameras;
  for (const std::string& c : env_options_.cameras ? *env_options_.cameras : ti.cameras)
    cameras.push_back(fmt::format("{}{}", kImagePrefix, observation_camera_name(c)));
  info_.streams.push_back(kState);
  info_.streams.insert(info_.streams.end(), cameras.begin(), cameras.end());
  for (const std::string& key : obs.keys()) {
    if (key != kState && std::holds_alternative<Array>(obs.get(key))) info_.streams.push_back(key);
  }
  for (const std::string& key : info_.streams) {
    const bool camera = key.rfind(kImagePrefix, 0) == 0;
    buffers_.push_back(std::make_shared<runtime::SensorBuffer>(key, ti.control_hz, camera ? 8 : 16));
  }
  runtime::SyncOptions so;
  so.tolerance_s = o_.sync_tolerance_s > 0 ? o_.sync_tolerance_s : period_s_ / 2;
  so.max_age_s = o_.max_age_s > 0 ? o_.max_age_s : 2 * period_s_ + o_.camera_latency_s + o_.jitter_s;
  sync_ = std::make_unique<runtime::SensorSynchronizer>(buffers_, so);
}

SimOperator::~SimOperator() { stop(); }

void SimOperator::start(uint64_t seed) {
  std::unique_lock lock(mutex_);
  if (started_) throw Error(fmt::format("{}: already started", info_.name));
  stopping_ = false;
  started_ = true;
  status_ = {};
  t0_ = monotonic_seconds();
  for (const auto& b : buffers_) b->clear();
  thread_ = std::thread([this, seed] { thread_main(seed); });
  // Wait for the first observation, so that the runner starts with a robot that is ready.
  cv_.wait(lock, [&] { return !instruction_.empty() || !error_.empty() || stopping_; });
  if (!error_.empty()) {
    lock.unlock();
    stop();
    throw Error(fmt::format("{}: {}", info_.name, error_));
  }
}

void SimOperator::stop() noexcept {
  {
    std::lock_guard lock(mutex_);
    stopping_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
  std::lock_guard lock(mutex_);
  started_ = false;
}

runtime::SyncResult SimOperator::observe(double now, Sample* out) {
  {
    std::lock_guard lock(mutex_);
    if (!error_.empty()) throw Error(fmt::format("{}: {}", info_.name, error_));
  }
  runtime::SyncResult r = sync_->sync(now, out);
  if (r.ok()) {
    std::lock_guard lock(mutex_);
    out->set("task", instruction_);
  }
  return r;
}

void SimOperator::send(std::span<const double> action, double t) { channel_.publish(action, t); }

void SimOperator::hold(double t) {
  const std::vector<double> none(static_cast<size_t>(info_.action_dim), 0.0);
  channel_.publish(none, t, /*hold=*/true);
}

runtime::EpisodeStatus SimOperator::episode_status() const {
  std::lock_guard lock(mutex_);
  return status_;
}

void SimOperator::begin_episode(uint64_t seed) {
  std::unique_lock lock(mutex_);
  reset_requested_ = true;
  reset_seed_ = seed;
  cv_.notify_all();
  // Return once the env was reset and published its first observation.
  cv_.wait(lock, [&] { return !reset_requested_ || stopping_ || !error_.empty(); });
}

void SimOperator::publish(const Sample& obs, double stamp, double now_rel) {
  const bool silent = o_.dropout_from_s >= 0 && now_rel >= o_.dropout_from_s && now_rel < o_.dropout_to_s;
  if (silent) return;
  thread_local Rng rng(0x5eed);
  for (const auto& b : buffers_) {
    const bool camera = b->key().rfind(kImagePrefix, 0) == 0;
    if (camera && o_.camera_dropout > 0 && rng.bernoulli(o_.camera_dropout)) continue;
    const SampleValue* v = obs.find(b->key());
    if (v == nullptr) continue;
    const double latency = (camera ? o_.camera_latency_s : o_.state_latency_s) + o_.jitter_s * rng.uniform();
    // Copies: the env overwrites its observation arrays in place on the next step.
    b->push({stamp, stamp + latency, obs.array(b->key()).copy()});
  }
}

void SimOperator::thread_main(uint64_t seed) {
  try {
    std::unique_ptr<Env> env = task_->make_env(env_options_);
    std::vector<double> command, last;
    uint64_t episode_seed = seed;
    for (int64_t episode = 0;; ++episode) {
      env->reset(episode_seed);
      Sample obs;
      env->observe(&obs);
      last.clear();
      const double start = monotonic_seconds();
      publish(obs, start, start - t0_);
      {
        std::lock_guard lock(mutex_);
        instruction_ = env->instruction();
        status_ = {};
        status_.episode = episode;
        reset_requested_ = false;
      }
      channel_.cancel();
      cv_.notify_all();
      for (int64_t k = 0;; ++k) {
        const double tick = start + static_cast<double>(k) * period_s_;
        runtime::sleep_until_monotonic(tick);
        {
          std::lock_guard lock(mutex_);
          if (stopping_) return;
        }
        bool is_hold = false;
        if (channel_.take(&command, &is_hold) && !is_hold) {
          last = command;
          ++applied_;
        } else {
          hold_action(task_->info(), &obs.array(kState), &last);
          ++held_;
        }
        const StepResult r = env->step(last);
        obs = Sample();
        env->observe(&obs);
        publish(obs, tick + period_s_, tick + period_s_ - t0_);
        if (r.success || r.done) {
          std::unique_lock lock(mutex_);
          status_.done = true;
          status_.success = r.success;
          status_.steps = env->steps();
          status_.reward = r.reward;
          cv_.wait(lock, [&] { return stopping_ || reset_requested_; });
          if (stopping_) return;
          episode_seed = reset_seed_;
          break;
        }
        std::lock_guard lock(mutex_);
        status_.steps = env->steps();
        status_.reward = r.reward;
      }
      for (const auto& b : buffers_) b->clear();
    }
  } catch (const std::exception& e) {
    std::lock_guard lock(mutex_);
    error_ = e.what();
    cv_.notify_all();
  }
}

}  // namespace fluxvla::sim

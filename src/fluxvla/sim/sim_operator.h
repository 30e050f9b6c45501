// SimOperator: the built-in simulator as a real-time robot (runtime/operator.h), for tests, the
// demo and the RTC study. Its own thread steps the Env in wall-clock time at the task's control
// rate: at tick t_k it applies the newest command (or holds), steps one control period and
// publishes the resulting observation stamped t_(k+1) (the end of that period), each stream
// visible only after its configured latency (+ uniform jitter); camera frames may drop out at
// random, and a dropout window silences every stream (sensor-loss tests).
// Hold: sim::hold_action (env.h): zero motion with the last gripper command for delta-EEF tasks,
// the last command for joint-position tasks.
// Episodes: success or the task horizon ends one (episode_status().done); the thread then
// idles until begin_episode(seed) resets the env (the prepare pose) on it.
// The Env (and its GL context) lives on the operator's thread; everything else is called from
// the runner's control thread.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "fluxvla/core/options.h"
#include "fluxvla/runtime/operator.h"
#include "fluxvla/runtime/sensor_sync.h"
#include "fluxvla/sim/env.h"

namespace fluxvla::sim {

struct SimOperatorOptions {
  double state_latency_s = 0.002;
  double camera_latency_s = 0.03;
  double jitter_s = 0.002;      // uniform [0, jitter) added to each frame's latency
  double camera_dropout = 0.0;  // probability a camera frame is lost
  double dropout_from_s = -1;   // every stream silent in [from, to) seconds after start (< 0: none)
  double dropout_to_s = -1;
  double min_command_interval_s = 0;  // rate limit of the command channel (0: none)
  double sync_tolerance_s = 0;        // 0: half a control period
  double max_age_s = 0;               // 0: two control periods + the camera latency + jitter

  template <class V>
  void visit(V& v) {
    v.field("state_latency_s", &state_latency_s, "Latency of the state streams, seconds.");
    v.field("camera_latency_s", &camera_latency_s, "Latency of each camera frame, seconds.");
    v.field("jitter_s", &jitter_s, "Uniform extra latency in [0, jitter_s) per frame.");
    v.field("camera_dropout", &camera_dropout, "Probability that a camera frame is lost, in [0, 1].");
    v.field("dropout_from_s", &dropout_from_s,
            "Start of a window (seconds after start) in which every stream is silent (< 0: none).");
    v.field("dropout_to_s", &dropout_to_s, "End of that window.");
    v.field("min_command_interval_s", &min_command_interval_s,
            "Commands closer than this are refused (rate limit; 0: none).");
    v.field("sync_tolerance_s", &sync_tolerance_s,
            "Max |camera stamp - state stamp| (0: half a control period).");
    v.field("max_age_s", &max_age_s, "Max age of an observation (0: 2 periods + camera latency + jitter).");
  }
  void validate() const;
};

class SimOperator final : public runtime::Operator {
 public:
  // `task` is shared (immutable); `env_options` picks cameras and image size.
  SimOperator(std::shared_ptr<const Task> task, EnvOptions env_options, SimOperatorOptions options);
  ~SimOperator() override;

  const runtime::OperatorInfo& info() const override { return info_; }
  void start(uint64_t seed) override;
  void stop() noexcept override;
  runtime::SyncResult observe(double now, Sample* out) override;
  void send(std::span<const double> action, double t) override;
  void hold(double t) override;
  runtime::EpisodeStatus episode_status() const override;
  void begin_episode(uint64_t seed) override;

  // Commands the simulator applied / ticks it held (for reports and tests).
  int64_t applied_commands() const { return applied_.load(); }
  int64_t held_steps() const { return held_.load(); }
  int64_t refused_commands() const { return channel_.refused(); }

 private:
  void thread_main(uint64_t seed);
  void publish(const Sample& obs, double stamp, double now_rel);

  std::shared_ptr<const Task> task_;
  EnvOptions env_options_;
  SimOperatorOptions o_;
  runtime::OperatorInfo info_;
  double period_s_ = 0;
  runtime::CommandChannel channel_;
  std::vector<std::shared_ptr<runtime::SensorBuffer>> buffers_;  // state first, then cameras, then the rest
  std::unique_ptr<runtime::SensorSynchronizer> sync_;

  std::thread thread_;
  mutable std::mutex mutex_;
  std::condition_variable cv_;
  bool stopping_ = false;
  bool started_ = false;
  bool reset_requested_ = false;
  uint64_t reset_seed_ = 0;
  runtime::EpisodeStatus status_;
  std::string instruction_;
  std::string error_;
  double t0_ = 0;
  std::atomic<int64_t> applied_{0}, held_{0};
};

}  // namespace fluxvla::sim

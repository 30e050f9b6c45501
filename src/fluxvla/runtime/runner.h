// DeploymentRunner: runs a Policy against an Operator on a clock (DESIGN.md section 8, seed
// sections 3.6-3.8). Four stages per chunk: preprocess (the policy's online transforms) ->
// predict (local or remote) -> postprocess (denormalization inside the policy, then the
// optional trajectory PostProcessor with its stitching state) -> execute (the operator's
// command channel, one command per control tick).
//
// Phases of run(): setup (capability checks, operator start, the inference thread, the first
// synchronized observation: an operator without one within 5 s is an error) -> the tick
// loop -> finish (hold, join, stop; also on every error path). Each tick at t0 + k * dt:
//   1. episode bookkeeping (episodic operators: an ended episode is recorded and the next
//      begins; the policy, schedule and post-processor are reset);
//   2. a finished prediction is installed in the ActionChunkSchedule (stale rows dropped);
//   3. the operator's synchronized observation is read; a sensor problem (missing, stale,
//      misaligned stream) is never passed on: `on_sensor_loss: hold` holds position and drops
//      the current chunk until observations recover, `stop` ends the run naming the stream;
//   4. when the schedule wants a chunk and none is in flight, a request (with the RTC inputs
//      aligned to the observation's stamp) goes to the inference thread (asynchronous) or
//      is served inline while the robot holds (synchronous: the chunk then starts at the next
//      tick);
//   5. the command planned for this tick is sent, or hold when there is none.
// Noise seeds: chunk n of a run uses Rng(seed).fork(n), so a run is repeatable up to timing.
// Thread-safety: run() blocks the calling thread (the control thread) and owns one inference
// thread; the Policy and the PostProcessor are only used from that thread (or inline).
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "fluxvla/core/options.h"
#include "fluxvla/core/timing.h"
#include "fluxvla/runtime/chunk_schedule.h"
#include "fluxvla/runtime/operator.h"
#include "fluxvla/runtime/policy.h"
#include "fluxvla/runtime/postprocess/post_processor.h"
#include "fluxvla/runtime/rtc.h"

namespace fluxvla::runtime {
enum class SensorLossAction { kHold, kStop };
}

namespace fluxvla {
template <>
struct EnumTraits<runtime::SensorLossAction> {
  static std::vector<std::pair<runtime::SensorLossAction, std::string_view>> names() {
    return {{runtime::SensorLossAction::kHold, "hold"}, {runtime::SensorLossAction::kStop, "stop"}};
  }
};
}  // namespace fluxvla

namespace fluxvla::runtime {

struct RunnerOptions {
  bool asynchronous = true;
  int64_t execute_steps = 0;
  double control_hz = 0;
  RtcOptions rtc;
  double duration_s = 10;
  int64_t episodes = 0;
  SensorLossAction on_sensor_loss = SensorLossAction::kHold;
  uint64_t seed = 0;
  bool record_trajectory = true;
  int64_t realtime_priority = 0;
  double spin_s = 0.0002;

  template <class V>
  void visit(V& v) {
    v.field("asynchronous", &asynchronous,
            "true: inference runs on its own thread while the current chunk executes; false: the robot "
            "holds while each chunk is predicted.");
    v.field("execute_steps", &execute_steps,
            "s: ticks between requests (asynchronous) or rows executed per chunk (synchronous), in [1, H]; "
            "0: H / 2 asynchronous, H synchronous.");
    v.field("control_hz", &control_hz, "Control rate (0: the operator's).");
    v.field("rtc", &rtc, "Real-Time Chunking context of each request.");
    v.field("duration_s", &duration_s, "Run length in seconds (0: until `episodes` episodes ended).");
    v.field("episodes", &episodes, "Stop after this many episodes (episodic operators; 0: no limit).");
    v.field("on_sensor_loss", &on_sensor_loss,
            "A missing, stale or misaligned stream: hold (hold position until it recovers) | stop (end the "
            "run).");
    v.field("seed", &seed, "Seed of the chunks' sampling noise and of the episodes.");
    v.field("record_trajectory", &record_trajectory, "Keep every tick's command for the report and plot.");
    v.field("realtime_priority", &realtime_priority,
            "SCHED_FIFO priority of the control thread during the run (1-99; 0: normal scheduling). Needs "
            "CAP_SYS_NICE; refused: a warning, normal scheduling.");
    v.field("spin_s", &spin_s, "Busy-wait the last spin_s seconds before each tick (0: sleep only).");
  }
  void validate() const;
};

// Latency of each stage over a run (seconds).
struct StageProfile {
  LatencyRecorder observe, preprocess, predict, denormalize, transport, postprocess, execute;
  LatencyRecorder delay;        // t_ready - t_obs of each chunk (what RTC must bridge)
  LatencyRecorder tick_jitter;  // |wake - scheduled tick|
  LatencyRecorder tick_period;  // wake-to-wake interval
  void reserve(size_t ticks, size_t chunks);
  nlohmann::ordered_json to_json() const;  // {stage: {count, mean_ms, p50_ms, p99_ms, max_ms}}
};

struct TickRecord {
  double t = 0;  // tick time, seconds since the run started
  int64_t chunk = -1;
  int64_t row = -1;            // -1: hold
  std::vector<float> raw;      // the policy's action for this row (before post-processing)
  std::vector<float> command;  // what was sent
};

struct EpisodeOutcome {
  int64_t episode = 0;
  bool success = false;
  int64_t steps = 0;
  double duration_s = 0;
};

struct RunnerReport {
  StageProfile stages;
  ScheduleStats schedule;
  int64_t ticks = 0;
  int64_t missed_ticks = 0;  // ticks the control thread woke up too late for (skipped)
  int64_t holds = 0;         // ticks that sent hold
  int64_t sensor_problems = 0;
  std::string last_sensor_problem;
  int64_t stale_commands_executed = 0;  // always 0: checked on every executed command
  std::vector<EpisodeOutcome> episodes;
  std::vector<TickRecord> trajectory;
  std::string stop_reason;  // "duration", "episodes", "sensor loss: ..."
  double wall_s = 0;
  nlohmann::ordered_json to_json(bool with_trajectory = false) const;
};

class DeploymentRunner {
 public:
  // `postprocessor` may be null (commands = the policy's actions). Throws ConfigError naming
  // `runtime.<key>` for options the policy or the operator cannot honour: an RTC route the
  // policy refuses, execute_steps outside [1, H], an action dimension that differs.
  DeploymentRunner(Policy& policy, Operator& op, std::unique_ptr<postprocess::PostProcessor> postprocessor,
                   RunnerOptions options);
  ~DeploymentRunner();
  DeploymentRunner(const DeploymentRunner&) = delete;
  DeploymentRunner& operator=(const DeploymentRunner&) = delete;

  RunnerReport run();

 private:
  class Run;
  Policy& policy_;
  Operator& operator_;
  std::unique_ptr<postprocess::PostProcessor> postprocessor_;
  RunnerOptions o_;
  ScheduleOptions schedule_;
};

// Sleeps until `t` seconds on the monotonic clock (absolute; returns at once when past).
void sleep_until_monotonic(double t);

}  // namespace fluxvla::runtime

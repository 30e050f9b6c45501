// Operator: the robot side of a deployment (DESIGN.md section 8): it owns hardware I/O, the
// runner owns every model-side decision. Sensor streams arrive with source timestamps into
// bounded buffers (sensor_sync.h) and leave as one synchronized observation, or as a named
// problem; commands leave through a CommandChannel.
//
// Lifecycle: start() begins streaming and moves the robot to its prepare pose; begin_episode()
// moves it there again for a new episode (episodic operators: the simulator resets);
// stop() holds position and ends the threads, and is called on every exit path (the runner's
// destructor and error paths; also the operator's own destructor). Times are seconds on
// the runner's clock (monotonic_seconds()).
// Thread-safety: observe / send / hold / episode_status are called from the runner's control
// thread while the operator's own threads produce sensor frames.
#pragma once

#include <condition_variable>
#include <cstdint>
#include <mutex>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "fluxvla/core/sample.h"
#include "fluxvla/runtime/sensor_sync.h"

namespace fluxvla::runtime {

struct OperatorInfo {
  std::string name;
  int64_t action_dim = 0;
  double control_hz = 0;             // the rate commands are consumed at
  std::vector<std::string> streams;  // observation keys, the reference (state) first
  std::string instruction;           // the task string observations carry ("" if none)
};

struct EpisodeStatus {
  int64_t episode = 0;  // 0-based, counts begin_episode()
  bool done = false;
  bool success = false;
  int64_t steps = 0;  // control steps so far
  double reward = 0;
};

// Latest-value command slot between the runner (producer) and the executor (consumer: a
// robot driver's thread, the simulator's step). Rate-limited: publishes closer than
// min_interval_s to the previous one are refused (counted). publish() returns at once
// (asynchronous transport); publish_and_wait() returns when the consumer took it or the
// timeout passed (synchronous). cancel() drops a command not yet taken. Thread-safe.
class CommandChannel {
 public:
  explicit CommandChannel(int64_t dim, double min_interval_s = 0);
  bool publish(std::span<const double> command, double t, bool hold = false);
  bool publish_and_wait(std::span<const double> command, double t, double timeout_s);
  void cancel();
  // The consumer: the newest command not yet taken into `out`; false when none is pending.
  // `hold` tells a hold request from a command.
  bool take(std::vector<double>* out, bool* hold = nullptr);
  int64_t refused() const;
  int64_t published() const;

 private:
  int64_t dim_;
  double min_interval_s_;
  mutable std::mutex mutex_;
  std::condition_variable taken_cv_;
  std::vector<double> pending_;
  bool has_pending_ = false;
  bool pending_hold_ = false;
  uint64_t sequence_ = 0, taken_sequence_ = 0;
  std::optional<double> last_t_;
  int64_t refused_ = 0, published_ = 0;
};

class Operator {
 public:
  virtual ~Operator() = default;
  virtual const OperatorInfo& info() const = 0;
  virtual void start(uint64_t seed) = 0;
  virtual void stop() noexcept = 0;
  // A synchronized observation at `now` into `out` (a fresh Sample: streams' arrays plus `task`).
  virtual SyncResult observe(double now, Sample* out) = 0;
  // One command (info().action_dim values, robot units) for the tick at `t`.
  virtual void send(std::span<const double> action, double t) = 0;
  // Hold position (no fresh command: underrun, sensor loss, stop).
  virtual void hold(double t) = 0;
  // Episodic operators report the episode's outcome; others are never done.
  virtual EpisodeStatus episode_status() const { return {}; }
  virtual void begin_episode(uint64_t seed) { (void)seed; }
};

}  // namespace fluxvla::runtime

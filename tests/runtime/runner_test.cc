// DeploymentRunner (runtime/runner.h) in real time against a fake operator and a fake policy
// with injected inference delays: no stale command is ever executed, sensor loss holds or
// stops, RTC capability refusals, inference errors surface. The assertions are on what was
// executed, never on timing.
#include "fluxvla/runtime/runner.h"

#include <atomic>
#include <chrono>
#include <cmath>
#include <mutex>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "fluxvla/core/error.h"
#include "test_support.h"

namespace fluxvla::runtime {
namespace {

constexpr double kHz = 50;
constexpr double kDt = 1.0 / kHz;

// observation.state = [seconds since start()]; a dropout window makes the state stale.
class FakeOperator final : public Operator {
 public:
  FakeOperator() { info_ = {"fake", 1, kHz, {"observation.state"}, "do it"}; }
  const OperatorInfo& info() const override { return info_; }
  void start(uint64_t) override {
    base_ = monotonic_seconds();
    started = true;
  }
  void stop() noexcept override { stopped = true; }
  SyncResult observe(double now, Sample* out) override {
    const double rel = now - base_;
    SyncResult r;
    if (rel >= dropout_from && rel < dropout_to) {
      r.problem = SyncProblem::kStale;
      r.stream = "observation.state";
      r.detail = "observation.state: newest frame is old";
      return r;
    }
    r.t_obs = now - latency;
    out->set("observation.state",
             Array::from_vector(std::vector<float>{static_cast<float>(r.t_obs - base_)}, {1}));
    out->set("task", std::string("do it"));
    return r;
  }
  void send(std::span<const double> action, double t) override {
    std::lock_guard lock(mutex);
    sent.push_back({t - base_, action[0]});
  }
  void hold(double t) override {
    std::lock_guard lock(mutex);
    holds.push_back(t - base_);
  }

  double latency = 0.004;
  double dropout_from = 1e9, dropout_to = 1e9;
  bool started = false, stopped = false;
  std::mutex mutex;
  std::vector<std::pair<double, double>> sent;  // (tick since start, command)
  std::vector<double> holds;

 private:
  OperatorInfo info_;
  double base_ = 0;
};

// Row i = observation time + i * dt (seconds since the operator's start), after `delay_s`.
class FakePolicy final : public Policy {
 public:
  explicit FakePolicy(int64_t horizon, RtcCapabilities rtc = {}) {
    info_ = {"fake-policy", horizon, 1, 1, kHz, {}, rtc};
  }
  const PolicyInfo& info() const override { return info_; }
  void reset() override {}
  PolicyOutput predict(const Sample& obs, const PolicyRequest& request) override {
    if (fail_after >= 0 && calls >= fail_after) throw Error("injected inference failure");
    ++calls;
    prefix_lengths.push_back(request.rtc.prefix_length);
    routes.push_back(request.rtc.route);
    std::this_thread::sleep_for(std::chrono::duration<double>(delay_s));
    const float t = obs.array("observation.state").span<float>()[0];
    std::vector<float> rows;
    for (int64_t i = 0; i < info_.action_horizon; ++i) rows.push_back(t + static_cast<float>(i * kDt));
    PolicyOutput out;
    out.actions = Array::from_vector(rows, {info_.action_horizon, 1});
    out.model_actions = out.actions.copy();
    out.timing.model_s = delay_s;
    return out;
  }
  double delay_s = 0.0;
  int fail_after = -1;
  int calls = 0;
  std::vector<int64_t> prefix_lengths;
  std::vector<RtcRoute> routes;

 private:
  PolicyInfo info_;
};

RunnerOptions async_options(double duration_s, int64_t execute_steps) {
  RunnerOptions o;
  o.asynchronous = true;
  o.execute_steps = execute_steps;
  o.duration_s = duration_s;
  return o;
}

class RunnerTest : public fluxvla::testing::FluxvlaTest {};

TEST_F(RunnerTest, AsynchronousNeverExecutesAStaleCommand) {
  for (double delay : {0.013, 0.047, 0.13}) {
    SCOPED_TRACE(fmt::format("injected delay {} s", delay));
    FakeOperator op;
    FakePolicy policy(20);
    policy.delay_s = delay;
    DeploymentRunner runner(policy, op, nullptr, async_options(1.2, 10));
    const RunnerReport r = runner.run();
    EXPECT_TRUE(op.started);
    EXPECT_TRUE(op.stopped);
    EXPECT_EQ(r.stop_reason, "duration");
    EXPECT_EQ(r.stale_commands_executed, 0);
    EXPECT_GE(r.schedule.chunks, 3);
    ASSERT_FALSE(op.sent.empty());
    // Every command was planned (from the observation's time) for the tick that executed it.
    for (const auto& [tick, command] : op.sent) EXPECT_NEAR(command, tick, kDt / 2 + 1e-3) << "tick " << tick;
    // The delay makes the first rows of each chunk stale (dropped, not executed).
    if (delay > kDt) {
      EXPECT_GE(r.schedule.stale_rows, r.schedule.chunks - 1);
    }
    EXPECT_EQ(r.stages.delay.count(), static_cast<size_t>(policy.calls));
    EXPECT_GT(r.stages.tick_jitter.count(), 50u);
  }
}

TEST_F(RunnerTest, SynchronousHoldsWhileItPredictsAndExecutesConsecutiveRows) {
  FakeOperator op;
  FakePolicy policy(8);
  policy.delay_s = 0.05;
  RunnerOptions o = async_options(1.0, 4);
  o.asynchronous = false;
  DeploymentRunner runner(policy, op, nullptr, o);
  const RunnerReport r = runner.run();
  EXPECT_EQ(r.stale_commands_executed, 0);
  EXPECT_EQ(r.schedule.stale_rows, 0);
  EXPECT_GE(r.holds, r.schedule.chunks);
  // Rows of a chunk run at consecutive ticks, 4 per chunk.
  int64_t row = -1, chunk = -1, in_chunk = 0;
  for (const TickRecord& t : r.trajectory) {
    if (t.row < 0) continue;
    if (t.chunk != chunk) {
      if (chunk >= 0) {
        EXPECT_EQ(in_chunk, 4);
      }
      chunk = t.chunk, row = t.row, in_chunk = 1;
      EXPECT_EQ(row, 0);
      continue;
    }
    EXPECT_EQ(t.row, row + 1);
    row = t.row;
    ++in_chunk;
  }
  EXPECT_GE(chunk, 3);
}

TEST_F(RunnerTest, SensorLossHoldsUntilItRecovers) {
  expect_warnings();
  FakeOperator op;
  op.dropout_from = 0.3;
  op.dropout_to = 0.6;
  FakePolicy policy(20);
  policy.delay_s = 0.01;
  DeploymentRunner runner(policy, op, nullptr, async_options(1.0, 5));
  const RunnerReport r = runner.run();
  EXPECT_EQ(r.stop_reason, "duration");
  EXPECT_GT(r.sensor_problems, 10);
  EXPECT_NE(r.last_sensor_problem.find("observation.state"), std::string::npos);
  // Nothing is executed while blind; commands resume after recovery.
  bool after = false;
  for (const auto& [tick, command] : op.sent) {
    EXPECT_FALSE(tick >= 0.3 + 1e-3 && tick < 0.6 - 1e-3)
        << "command at " << tick << " s while the state was stale";
    after = after || tick > 0.65;
  }
  EXPECT_TRUE(after);
}

TEST_F(RunnerTest, SensorLossStopsWhenConfigured) {
  expect_warnings();
  FakeOperator op;
  op.dropout_from = 0.2;
  op.dropout_to = 10;
  FakePolicy policy(20);
  RunnerOptions o = async_options(5.0, 5);
  o.on_sensor_loss = SensorLossAction::kStop;
  DeploymentRunner runner(policy, op, nullptr, o);
  const RunnerReport r = runner.run();
  EXPECT_NE(r.stop_reason.find("sensor loss"), std::string::npos);
  EXPECT_NE(r.stop_reason.find("observation.state"), std::string::npos);
  EXPECT_LT(r.wall_s, 1.0);
  EXPECT_TRUE(op.stopped);
  ASSERT_FALSE(op.holds.empty());
  EXPECT_GE(op.holds.back(), 0.19);  // held on the way out
}

TEST_F(RunnerTest, RtcRequestsCommitTheMeasuredDelay) {
  FakeOperator op;
  FakePolicy policy(20, RtcCapabilities{.prefix = true, .guidance = true});
  policy.delay_s = 0.07;  // + 4 ms sensor latency: 4 periods of 20 ms
  RunnerOptions o = async_options(1.0, 8);
  o.rtc.route = RtcRoute::kGuidanceDirect;
  DeploymentRunner runner(policy, op, nullptr, o);
  const RunnerReport r = runner.run();
  ASSERT_GE(policy.prefix_lengths.size(), 3u);
  EXPECT_EQ(policy.routes[0], RtcRoute::kNone);  // the first chunk has no predecessor
  EXPECT_EQ(policy.prefix_lengths[0], 0);
  for (size_t i = 1; i < policy.prefix_lengths.size(); ++i) {
    EXPECT_EQ(policy.routes[i], RtcRoute::kGuidanceDirect);
    EXPECT_GE(policy.prefix_lengths[i], 4) << "request " << i;
    EXPECT_LE(policy.prefix_lengths[i], 8) << "request " << i;  // at most the delay seen on this machine
  }
  EXPECT_EQ(r.stale_commands_executed, 0);
}

TEST_F(RunnerTest, RefusesWhatThePolicyOrOperatorCannotHonour) {
  FakeOperator op;
  FakePolicy policy(10);
  RunnerOptions o = async_options(1.0, 5);
  o.rtc.route = RtcRoute::kGuidanceVjp;
  try {
    DeploymentRunner runner(policy, op, nullptr, o);
    FAIL() << "accepted guidance on a policy without it";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("runtime.rtc.route"), std::string::npos) << e.what();
  }
  o.rtc.route = RtcRoute::kNone;
  o.execute_steps = 11;
  EXPECT_THROW(DeploymentRunner(policy, op, nullptr, o), ConfigError);
  o.execute_steps = 5;
  o.duration_s = 0;
  EXPECT_THROW(DeploymentRunner(policy, op, nullptr, o), ConfigError);
  EXPECT_FALSE(op.started);
}

TEST_F(RunnerTest, InferenceErrorsEndTheRunAndStopTheOperator) {
  FakeOperator op;
  FakePolicy policy(10);
  policy.fail_after = 2;
  DeploymentRunner runner(policy, op, nullptr, async_options(5.0, 5));
  try {
    runner.run();
    FAIL() << "the injected failure was swallowed";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("injected inference failure"), std::string::npos);
  }
  EXPECT_TRUE(op.stopped);
}

}  // namespace
}  // namespace fluxvla::runtime

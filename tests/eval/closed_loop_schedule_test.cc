// The closed-loop episode on the runtime's chunk schedule (eval/closed_loop.h run_episode), with a
// scripted env and policy: the default loop is {predict H, execute K}; simulated inference delay
// holds (synchronous) or keeps executing the previous chunk and drops stale rows (asynchronous);
// the RTC inputs reach the policy aligned; boundary metrics are recorded.
#include <gtest/gtest.h>

#include "fluxvla/core/error.h"
#include "fluxvla/eval/closed_loop.h"
#include "test_support.h"

namespace fluxvla::eval {
namespace {

// A 1-D env: the action is recorded; the episode never succeeds; holds are the action 777.
class RecordingEnv final : public EvalEnv {
 public:
  RecordingEnv() { info_ = {"line", "test", 1, 40, 10.0, {}}; }
  const EvalEnvInfo& info() const override { return info_; }
  void reset(uint64_t) override { actions.clear(); }
  void observe(Sample* out) override {
    out->set("observation.state",
             Array::from_vector(std::vector<float>{static_cast<float>(actions.size())}, {1}));
  }
  EvalStep step(std::span<const double> a) override {
    actions.push_back(a[0]);
    return {};
  }
  void frame(const std::string&, Array*) override {}
  std::string instruction() const override { return "none"; }
  std::string state_digest() const override { return "0"; }
  void hold_action(std::vector<double>* last) override { *last = {777.0}; }
  std::vector<double> actions;

 private:
  EvalEnvInfo info_;
};

// Row i of the chunk requested at step k is 100 * (request number) + k + i (k = the state).
class CountingPolicy final : public ActionSource {
 public:
  explicit CountingPolicy(int64_t h, runtime::RtcCapabilities rtc = {}) {
    info_ = {"counting", h, 1, 1, 10.0, {}, rtc};
  }
  const runtime::PolicyInfo& info() const override { return info_; }
  void reset() override { calls = 0; }
  runtime::PolicyOutput predict(const Sample& obs, const runtime::PolicyRequest& request) override {
    const float k = obs.array("observation.state").span<float>()[0];
    std::vector<float> rows;
    for (int64_t i = 0; i < info_.action_horizon; ++i)
      rows.push_back(100.0f * calls + k + static_cast<float>(i));
    ++calls;
    requests.push_back(request);
    runtime::PolicyOutput out;
    out.actions = Array::from_vector(rows, {info_.action_horizon, 1});
    out.model_actions = out.actions.copy();
    return out;
  }
  int64_t stats_dim(const std::string&) const override { return 0; }
  int calls = 0;
  std::vector<runtime::PolicyRequest> requests;

 private:
  runtime::PolicyInfo info_;
};

EpisodeResult run(RecordingEnv& env, CountingPolicy& policy, const RolloutOptions& o) {
  const EmbodimentMapping none;
  EpisodeSpec spec;
  spec.task_name = "line";
  return run_episode(env, policy, none, spec, o, {}, "");
}

class ClosedLoopScheduleTest : public fluxvla::testing::FluxvlaTest {};

TEST_F(ClosedLoopScheduleTest, DefaultExecutesTheFirstKRowsOfEachChunk) {
  RecordingEnv env;
  CountingPolicy policy(6);
  RolloutOptions o;
  o.execute_steps = 4;
  const EpisodeResult r = run(env, policy, o);
  ASSERT_EQ(env.actions.size(), 40u);
  for (size_t k = 0; k < env.actions.size(); ++k) {
    const int64_t chunk = static_cast<int64_t>(k) / 4;
    EXPECT_DOUBLE_EQ(env.actions[k], 100.0 * chunk + 4 * chunk + static_cast<double>(k % 4)) << "step " << k;
  }
  EXPECT_EQ(r.chunks, 10);
  EXPECT_EQ(r.holds, 0);
  EXPECT_EQ(r.stale_rows, 0);
}

TEST_F(ClosedLoopScheduleTest, SynchronousDelayHoldsThenStartsTheChunk) {
  RecordingEnv env;
  CountingPolicy policy(6);
  RolloutOptions o;
  o.execute_steps = 4;
  o.inference_delay_steps = 2;
  const EpisodeResult r = run(env, policy, o);
  // hold, hold, rows 0..3 of chunk 0 (requested at step 0), hold, hold, chunk 1 (requested at 6) ...
  const std::vector<double> want = {777, 777, 0, 1, 2, 3, 777, 777, 106, 107, 108, 109};
  for (size_t k = 0; k < want.size(); ++k) EXPECT_DOUBLE_EQ(env.actions[k], want[k]) << "step " << k;
  EXPECT_EQ(r.stale_rows, 0);
  EXPECT_GE(r.holds, 12);
}

TEST_F(ClosedLoopScheduleTest, AsynchronousDelayKeepsExecutingAndDropsStaleRows) {
  RecordingEnv env;
  CountingPolicy policy(8);
  RolloutOptions o;
  o.execute_steps = 4;
  o.inference_delay_steps = 2;
  o.asynchronous = true;
  const EpisodeResult r = run(env, policy, o);
  // Chunk 0 requested at step 0 arrives at 2: rows 0, 1 stale (held), rows 2.. run; chunk 1 is
  // requested at 4 (k = 4) and arrives at 6: chunk 0 runs rows 2..5 at steps 2..5, then chunk 1
  // row 2 (= 100 + 4 + 2) at step 6.
  const std::vector<double> want = {777, 777, 2, 3, 4, 5, 106, 107, 108, 109, 210, 211};
  for (size_t k = 0; k < want.size(); ++k) EXPECT_DOUBLE_EQ(env.actions[k], want[k]) << "step " << k;
  EXPECT_EQ(r.holds, 2);
  EXPECT_EQ(r.stale_rows, 2 * r.chunks);  // every chunk arrives 2 rows late
  EXPECT_GT(r.boundary_delta, 0);
}

TEST_F(ClosedLoopScheduleTest, RtcInputsArriveAlignedAndUnsupportedRoutesAreRefused) {
  RecordingEnv env;
  CountingPolicy policy(8, runtime::RtcCapabilities{.prefix = true, .guidance = true});
  RolloutOptions o;
  o.execute_steps = 4;
  o.inference_delay_steps = 2;
  o.asynchronous = true;
  o.rtc.route = runtime::RtcRoute::kGuidanceDirect;
  run(env, policy, o);
  ASSERT_GE(policy.requests.size(), 3u);
  EXPECT_EQ(policy.requests[0].rtc.route, runtime::RtcRoute::kNone);
  const runtime::RtcInputs& second = policy.requests[1].rtc;
  EXPECT_EQ(second.route, runtime::RtcRoute::kGuidanceDirect);
  EXPECT_EQ(second.prefix_length, 2);  // the measured delay: 2 steps
  // Request 1 at step 4: chunk 0 (observed at step 0) shifted by 4 rows: 0 + 4 = 4.
  EXPECT_FLOAT_EQ(second.prefix.span<float>()[0], 4.0f);
  EXPECT_FLOAT_EQ(second.prefix.span<float>()[3], 7.0f);
  EXPECT_FLOAT_EQ(second.prefix.span<float>()[4], 7.0f);  // past the end: the last row
  CountingPolicy plain(8);
  EXPECT_THROW(run(env, plain, o), ConfigError);
}

}  // namespace
}  // namespace fluxvla::eval

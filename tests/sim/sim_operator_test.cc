// SimOperator (sim/sim_operator.h): the simulator as a real-time robot. Streams with latency,
// commands applied on the simulator's clock, dropout windows reported, episodes, and the
// runner driving it end to end. Assertions are on what was observed, not on timing.
#include "fluxvla/sim/sim_operator.h"

#include <chrono>
#include <thread>

#include <gtest/gtest.h>

#include "fluxvla/core/timing.h"
#include "fluxvla/runtime/runner.h"
#include "sim_test_util.h"
#include "test_support.h"

namespace fluxvla::sim {
namespace {

namespace st = fluxvla::sim::testing;

EnvOptions small_camera() {
  EnvOptions eo;
  eo.cameras = std::vector<std::string>{"agentview"};
  eo.image_width = 32;
  eo.image_height = 32;
  return eo;
}

void sleep_s(double s) { std::this_thread::sleep_for(std::chrono::duration<double>(s)); }

class SimOperatorTest : public fluxvla::testing::FluxvlaTest {};

TEST_F(SimOperatorTest, StreamsArriveAfterTheirLatencyAndStaySynchronized) {
  SimOperatorOptions o;
  o.camera_latency_s = 0.03;
  o.jitter_s = 0;
  SimOperator op(st::shipped("lift_cube"), small_camera(), o);
  const runtime::OperatorInfo& info = op.info();
  EXPECT_EQ(info.action_dim, 7);
  ASSERT_GE(info.streams.size(), 2u);
  EXPECT_EQ(info.streams[0], "observation.state");
  EXPECT_EQ(info.streams[1], "observation.images.agentview");
  op.start(3);
  sleep_s(0.3);
  Sample obs;
  const double now = monotonic_seconds();
  const runtime::SyncResult r = op.observe(now, &obs);
  ASSERT_TRUE(r.ok()) << r.detail;
  // The newest visible observation is at most a period + the camera latency old.
  EXPECT_LE(now - r.t_obs, 1.0 / info.control_hz + 0.03 + 0.02);
  EXPECT_EQ(obs.array("observation.images.agentview").shape(), (Shape{32, 32, 3}));
  EXPECT_FALSE(obs.string("task").empty());
  op.stop();
  EXPECT_GT(op.held_steps(), 3);  // no command was sent: it held
  EXPECT_EQ(op.applied_commands(), 0);
}

TEST_F(SimOperatorTest, CommandsMoveTheArmInRealTime) {
  SimOperator op(st::shipped("lift_cube"), st::no_cameras(), {});
  op.start(1);
  sleep_s(0.1);
  Sample before;
  ASSERT_TRUE(op.observe(monotonic_seconds(), &before).ok());
  const float z0 = before.array("observation.state").span<float>()[2];
  std::vector<double> up{0, 0, 1, 0, 0, 0, -1};
  for (int i = 0; i < 20; ++i) {
    op.send(up, monotonic_seconds());
    sleep_s(0.05);
  }
  Sample after;
  const runtime::SyncResult ra = op.observe(monotonic_seconds(), &after);
  ASSERT_TRUE(ra.ok()) << ra.detail;
  EXPECT_GT(after.array("observation.state").span<float>()[2], z0 + 0.05);
  op.stop();
  EXPECT_GE(op.applied_commands(), 10);
}

TEST_F(SimOperatorTest, DropoutWindowIsReportedNotPassedOn) {
  SimOperatorOptions o;
  o.dropout_from_s = 0.2;
  o.dropout_to_s = 5.0;
  SimOperator op(st::shipped("lift_cube"), small_camera(), o);
  op.start(2);
  sleep_s(0.6);
  Sample obs;
  const runtime::SyncResult r = op.observe(monotonic_seconds(), &obs);
  EXPECT_EQ(r.problem, runtime::SyncProblem::kStale);
  EXPECT_FALSE(obs.contains("observation.state"));
  op.stop();
}

// Drives the runner with a policy that always pushes the gripper site up, until the run ends.
class UpPolicy final : public runtime::Policy {
 public:
  UpPolicy() { info_ = {"up", 8, 7, 7, 20, {}, {}}; }
  const runtime::PolicyInfo& info() const override { return info_; }
  void reset() override {}
  runtime::PolicyOutput predict(const Sample&, const runtime::PolicyRequest&) override {
    std::vector<float> rows;
    for (int i = 0; i < 8; ++i) rows.insert(rows.end(), {0, 0, 0.5f, 0, 0, 0, -1});
    runtime::PolicyOutput out;
    out.actions = Array::from_vector(rows, {8, 7});
    return out;
  }

 private:
  runtime::PolicyInfo info_;
};

TEST_F(SimOperatorTest, RunnerDrivesTheSimulatorAndEndsEpisodes) {
  std::string yaml = st::kPartsTask;
  yaml.replace(yaml.find("horizon: 50"), 11, "horizon: 10");
  auto task = st::task_from_yaml(yaml);
  SimOperator op(std::shared_ptr<const Task>(std::move(task)), st::no_cameras(), {});
  UpPolicy policy;
  runtime::RunnerOptions o;
  o.duration_s = 0;
  o.episodes = 2;
  runtime::DeploymentRunner runner(policy, op, nullptr, o);
  const runtime::RunnerReport r = runner.run();
  EXPECT_EQ(r.stop_reason, "episodes");
  ASSERT_EQ(r.episodes.size(), 2u);
  for (const runtime::EpisodeOutcome& e : r.episodes) {
    EXPECT_FALSE(e.success);  // nothing grasps the cube
    EXPECT_EQ(e.steps, 10);
  }
  EXPECT_EQ(r.stale_commands_executed, 0);
  EXPECT_GT(op.applied_commands(), 5);
}

}  // namespace
}  // namespace fluxvla::sim

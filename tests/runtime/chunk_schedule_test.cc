// ActionChunkSchedule (runtime/chunk_schedule.h): request timing, stale rows, underruns, RTC
// inputs, in simulated time.
#include "fluxvla/runtime/chunk_schedule.h"

#include <cmath>
#include <vector>

#include <gtest/gtest.h>

#include "fluxvla/core/error.h"

namespace fluxvla::runtime {
namespace {

constexpr double kDt = 0.1;

ScheduleOptions options(int64_t h, int64_t s, bool async, RtcRoute route = RtcRoute::kNone) {
  ScheduleOptions o;
  o.horizon = h;
  o.action_dim = 1;
  o.period_s = kDt;
  o.execute_steps = s;
  o.asynchronous = async;
  o.rtc.route = route;
  return o;
}

// Row i of a chunk observed at t_obs holds its planned time (so a command reveals its row).
std::vector<double> timed_chunk(int64_t h, double t_obs) {
  std::vector<double> c(static_cast<size_t>(h));
  for (int64_t i = 0; i < h; ++i) c[i] = t_obs + static_cast<double>(i) * kDt;
  return c;
}

Array model_chunk(int64_t h, double t_obs) {
  std::vector<float> v;
  for (int64_t i = 0; i < h; ++i) v.push_back(static_cast<float>(t_obs + static_cast<double>(i) * kDt));
  return Array::from_vector(v, {h, 1});
}

TEST(ChunkSchedule, SynchronousExecutesKRowsThenAsksAgain) {
  ActionChunkSchedule s(options(8, 3, false));
  EXPECT_TRUE(s.wants_request(0.0));
  s.on_request(0.0, 0.0);
  EXPECT_EQ(s.install(timed_chunk(8, 0.0), {}, 0.0, 0.0), 0);
  std::vector<double> cmd(1);
  for (int k = 0; k < 3; ++k) {
    EXPECT_FALSE(s.wants_request(k * kDt));
    ASSERT_TRUE(s.command_at(k * kDt, cmd));
    EXPECT_NEAR(cmd[0], k * kDt, 1e-12);
  }
  EXPECT_TRUE(s.wants_request(3 * kDt));
  EXPECT_EQ(s.stats().executed, 3);
}

TEST(ChunkSchedule, AsynchronousDropsStaleRowsAndNeverExecutesThem) {
  ActionChunkSchedule s(options(10, 4, true));
  std::vector<double> cmd(1);
  // A chunk observed at 0.0 arriving at 0.23: rows 0, 1 (ticks 0.0, 0.1) and row 2 (0.2) passed.
  EXPECT_EQ(s.install(timed_chunk(10, 0.0), {}, 0.0, 0.23), 2);
  // Tick 0.2 precedes arrival: nothing fresh (a hold).
  EXPECT_FALSE(s.command_at(0.2, cmd));
  ASSERT_TRUE(s.command_at(0.3, cmd));
  EXPECT_NEAR(cmd[0], 0.3, 1e-12);
  EXPECT_EQ(s.stats().stale_rows, 2);
  EXPECT_EQ(s.stats().underruns, 1);
}

TEST(ChunkSchedule, AsynchronousRequestsEveryExecuteSteps) {
  ActionChunkSchedule s(options(10, 4, true));
  EXPECT_TRUE(s.wants_request(0.0));
  s.on_request(0.0, 0.0);
  s.install(timed_chunk(10, 0.0), {}, 0.0, 0.05);
  EXPECT_FALSE(s.wants_request(0.3));
  EXPECT_TRUE(s.wants_request(0.4));
}

TEST(ChunkSchedule, RunningOutOfRowsIsAnUnderrun) {
  ActionChunkSchedule s(options(3, 3, true));
  s.install(timed_chunk(3, 0.0), {}, 0.0, 0.0);
  std::vector<double> cmd(1);
  for (int k = 0; k < 3; ++k) ASSERT_TRUE(s.command_at(k * kDt, cmd));
  EXPECT_FALSE(s.command_at(0.3, cmd));
  EXPECT_EQ(s.stats().underruns, 1);
}

TEST(ChunkSchedule, NewerChunkSupersedesTheOlderFromItsArrival) {
  ActionChunkSchedule s(options(10, 2, true));
  std::vector<double> cmd(1);
  s.install(timed_chunk(10, 0.0), {}, 0.0, 0.0);
  ASSERT_TRUE(s.command_at(0.0, cmd));
  ASSERT_TRUE(s.command_at(0.1, cmd));
  std::vector<double> second = timed_chunk(10, 0.1);
  for (double& v : second) v += 100;  // tell the chunks apart
  s.install(second, {}, 0.1, 0.15);
  CommandRecord rec;
  ASSERT_TRUE(s.command_at(0.2, cmd, &rec));
  EXPECT_NEAR(cmd[0], 100.2, 1e-9);
  EXPECT_EQ(rec.chunk, 1);
  EXPECT_EQ(rec.row, 1);
  EXPECT_EQ(s.stats().unused_rows, 8);  // rows 2..9 of the first chunk
}

TEST(ChunkSchedule, RtcInputsAlignTheModelChunkAndCommitTheMeasuredDelay) {
  ActionChunkSchedule s(options(10, 4, true, RtcRoute::kGuidanceVjp));
  EXPECT_EQ(s.rtc_inputs(0.0).route, RtcRoute::kNone);               // no chunk yet
  s.install(timed_chunk(10, 0.0), model_chunk(10, 0.0), 0.0, 0.25);  // delay 0.25 s -> d = 3
  const RtcInputs in = s.rtc_inputs(0.4);
  EXPECT_EQ(in.route, RtcRoute::kGuidanceVjp);
  EXPECT_EQ(in.prefix_length, 3);
  ASSERT_EQ(in.prefix.dim(0), 10);
  EXPECT_NEAR(in.prefix.span<float>()[0], 0.4, 1e-6);
  EXPECT_NEAR(in.prefix.span<float>()[5], 0.9, 1e-6);
  EXPECT_NEAR(in.prefix.span<float>()[6], 0.9, 1e-6);  // past the end: the last row
  // Late query: only 1 planned row remains, so d is clamped to it.
  EXPECT_EQ(s.rtc_inputs(0.9).prefix_length, 1);
}

TEST(ChunkSchedule, FixedPrefixStepsOverrideTheMeasuredDelay) {
  ScheduleOptions o = options(10, 4, true, RtcRoute::kPrefix);
  o.rtc.prefix_steps = 2;
  ActionChunkSchedule s(o);
  s.install(timed_chunk(10, 0.0), model_chunk(10, 0.0), 0.0, 0.45);
  EXPECT_EQ(s.rtc_inputs(0.0).prefix_length, 2);
}

TEST(ChunkSchedule, ResetForgetsTheChunk) {
  ActionChunkSchedule s(options(4, 2, true));
  s.install(timed_chunk(4, 0.0), {}, 0.0, 0.0);
  s.reset();
  std::vector<double> cmd(1);
  EXPECT_FALSE(s.has_chunk());
  EXPECT_FALSE(s.command_at(0.0, cmd));
  EXPECT_TRUE(s.wants_request(0.0));
}

TEST(ChunkSchedule, RejectsBadOptionsAndChunks) {
  EXPECT_THROW(ActionChunkSchedule(options(4, 5, true)), InvalidArgument);
  EXPECT_THROW(ActionChunkSchedule(options(4, 0, true)), InvalidArgument);
  ActionChunkSchedule s(options(4, 2, true));
  EXPECT_THROW(s.install(timed_chunk(3, 0.0), {}, 0.0, 0.0), InvalidArgument);
  EXPECT_THROW(s.install(timed_chunk(4, 1.0), {}, 1.0, 0.5), InvalidArgument);
  EXPECT_THROW(s.install(timed_chunk(4, 0.0), model_chunk(3, 0.0), 0.0, 0.0), InvalidArgument);
}

}  // namespace
}  // namespace fluxvla::runtime

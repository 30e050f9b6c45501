// Sensor buffers and the synchronizer (runtime/sensor_sync.h): visibility by available time,
// closest-stamp matching, and every problem named.
#include "fluxvla/runtime/sensor_sync.h"

#include <gtest/gtest.h>

#include "fluxvla/core/error.h"

namespace fluxvla::runtime {
namespace {

SensorFrame frame(double stamp, double latency, float value) {
  return {stamp, stamp + latency, Array::from_vector(std::vector<float>{value}, {1})};
}

struct Streams {
  std::shared_ptr<SensorBuffer> state = std::make_shared<SensorBuffer>("observation.state", 0.0);
  std::shared_ptr<SensorBuffer> camera = std::make_shared<SensorBuffer>("observation.images.wrist", 0.0);
  SensorSynchronizer sync{{state, camera}, SyncOptions{.tolerance_s = 0.02, .max_age_s = 0.1}};
};

TEST(SensorSync, PairsTheClosestCameraFrameWithTheState) {
  Streams s;
  for (int i = 0; i < 5; ++i) s.state->push(frame(1.0 + 0.05 * i, 0.001, static_cast<float>(i)));
  for (int i = 0; i < 5; ++i) s.camera->push(frame(1.004 + 0.05 * i, 0.03, static_cast<float>(10 + i)));
  Sample out;
  // At 1.205 the newest state is 1.2 (visible) but the camera frame stamped 1.204 is not yet
  // (available 1.234): the observation waits for the camera, at the state of 1.15.
  SyncResult r = s.sync.sync(1.205, &out);
  ASSERT_TRUE(r.ok()) << r.detail;
  EXPECT_DOUBLE_EQ(r.t_obs, 1.15);
  EXPECT_FLOAT_EQ(out.array("observation.state").span<float>()[0], 3.0f);
  EXPECT_FLOAT_EQ(out.array("observation.images.wrist").span<float>()[0], 13.0f);
  // At 1.24 the 1.204 frame is visible.
  r = s.sync.sync(1.24, &out);
  ASSERT_TRUE(r.ok()) << r.detail;
  EXPECT_DOUBLE_EQ(r.t_obs, 1.2);
  EXPECT_FLOAT_EQ(out.array("observation.images.wrist").span<float>()[0], 14.0f);
}

TEST(SensorSync, ReportsAMisalignedStream) {
  Streams s;
  for (int i = 0; i < 5; ++i) s.state->push(frame(1.0 + 0.05 * i, 0.0, static_cast<float>(i)));
  for (int i = 0; i < 5; ++i)
    s.camera->push(frame(1.025 + 0.05 * i, 0.0, static_cast<float>(i)));  // 25 ms off
  Sample out;
  const SyncResult r = s.sync.sync(1.25, &out);
  EXPECT_EQ(r.problem, SyncProblem::kMisaligned);
  EXPECT_EQ(r.stream, "observation.images.wrist");
  EXPECT_NE(r.detail.find("tolerance 20.0 ms"), std::string::npos) << r.detail;
  EXPECT_FALSE(out.contains("observation.state"));
}

TEST(SensorSync, ReportsMissingAndStaleStreams) {
  Streams s;
  Sample out;
  SyncResult r = s.sync.sync(1.0, &out);
  EXPECT_EQ(r.problem, SyncProblem::kMissing);
  EXPECT_EQ(r.stream, "observation.state");
  s.state->push(frame(1.0, 0.0, 1));
  r = s.sync.sync(1.01, &out);
  EXPECT_EQ(r.problem, SyncProblem::kMissing);
  EXPECT_EQ(r.stream, "observation.images.wrist");
  s.camera->push(frame(1.0, 0.0, 1));
  EXPECT_TRUE(s.sync.sync(1.01, &out).ok());
  r = s.sync.sync(1.2, &out);  // 200 ms without a new state
  EXPECT_EQ(r.problem, SyncProblem::kStale);
  EXPECT_NE(r.detail.find("ms old"), std::string::npos);
}

TEST(SensorSync, BuffersAreBoundedAndRateMonitored) {
  auto b = std::make_shared<SensorBuffer>("observation.state", 20.0, 4);
  for (int i = 0; i < 40; ++i) b->push(frame(0.05 * i, 0.0, static_cast<float>(i)));
  SensorFrame f;
  ASSERT_TRUE(b->closest_visible(10.0, 0.0, &f));
  EXPECT_FLOAT_EQ(f.data.span<float>()[0], 36.0f);  // only the newest 4 are kept
  EXPECT_EQ(b->visible_count_since(1.95, 1.0), 20);
  EXPECT_EQ(b->visible_count_since(0.5, 1.0), -1);  // younger than the window
  SensorSynchronizer sync({b}, SyncOptions{.tolerance_s = 0.02, .max_age_s = 1.0});
  Sample out;
  // At 2.9 the last frame (1.95) is 0.95 s old: 1 frame in the last second of a 20 Hz stream.
  const SyncResult r = sync.sync(2.9, &out);
  ASSERT_TRUE(r.ok());
  ASSERT_EQ(r.slow_streams.size(), 1u);
  EXPECT_THROW(b->push({1.0, 0.5, Array()}), InvalidArgument);
}

}  // namespace
}  // namespace fluxvla::runtime

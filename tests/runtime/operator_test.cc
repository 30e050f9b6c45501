// CommandChannel (runtime/operator.h): latest value wins, rate limit, cancel, synchronous publish.
#include "fluxvla/runtime/operator.h"

#include <thread>

#include <gtest/gtest.h>

#include "fluxvla/core/error.h"

namespace fluxvla::runtime {
namespace {

TEST(CommandChannel, TheConsumerTakesTheNewestCommandOnce) {
  CommandChannel c(2);
  std::vector<double> out;
  EXPECT_FALSE(c.take(&out));
  c.publish(std::vector<double>{1, 2}, 0.0);
  c.publish(std::vector<double>{3, 4}, 0.01);
  bool hold = true;
  ASSERT_TRUE(c.take(&out, &hold));
  EXPECT_EQ(out, (std::vector<double>{3, 4}));
  EXPECT_FALSE(hold);
  EXPECT_FALSE(c.take(&out));  // taken once
  c.publish(std::vector<double>{0, 0}, 0.02, /*hold=*/true);
  ASSERT_TRUE(c.take(&out, &hold));
  EXPECT_TRUE(hold);
  EXPECT_THROW(c.publish(std::vector<double>{1}, 0.03), InvalidArgument);
}

TEST(CommandChannel, RateLimitRefusesCommandsTooCloseTogether) {
  CommandChannel c(1, 0.02);
  EXPECT_TRUE(c.publish(std::vector<double>{1}, 1.0));
  EXPECT_FALSE(c.publish(std::vector<double>{2}, 1.01));
  EXPECT_TRUE(c.publish(std::vector<double>{3}, 1.02));
  EXPECT_EQ(c.refused(), 1);
  EXPECT_EQ(c.published(), 2);
  std::vector<double> out;
  ASSERT_TRUE(c.take(&out));
  EXPECT_EQ(out[0], 3);
  EXPECT_THROW(CommandChannel(1, -1.0), InvalidArgument);
}

TEST(CommandChannel, CancelDropsAPendingCommand) {
  CommandChannel c(1);
  c.publish(std::vector<double>{1}, 0.0);
  c.cancel();
  std::vector<double> out;
  EXPECT_FALSE(c.take(&out));
}

TEST(CommandChannel, SynchronousPublishWaitsForTheConsumer) {
  CommandChannel c(1);
  EXPECT_FALSE(c.publish_and_wait(std::vector<double>{1}, 0.0, 0.02));  // nobody takes it
  std::thread consumer([&] {
    std::vector<double> out;
    for (int i = 0; i < 2000 && !c.take(&out); ++i)
      std::this_thread::sleep_for(std::chrono::microseconds(500));
  });
  EXPECT_TRUE(c.publish_and_wait(std::vector<double>{2}, 0.1, 5.0));
  consumer.join();
}

}  // namespace
}  // namespace fluxvla::runtime

#include "fluxvla/core/logging.h"

#include <gtest/gtest-spi.h>

#include <algorithm>

#include "test_support.h"

namespace fluxvla {
namespace {

class LoggingTest : public testing::FluxvlaTest {};

TEST_F(LoggingTest, ObserverSeesMessagesAndCountersCount) {
  expect_warnings();
  std::vector<std::pair<LogLevel, std::string>> seen;
  const size_t warnings = log_warning_count();
  const size_t errors = log_error_count();
  {
    LogObserverScope scope([&](LogLevel level, const std::string& m) { seen.emplace_back(level, m); });
    const LogLevel old = log_level();
    set_log_level(LogLevel::kOff);  // filtered output is still observed and counted
    log_debug("d {}", 1);
    log_warn("w {}", 2);
    log_error("e {}", 3);
    set_log_level(old);
  }
  log_info("after scope");
  ASSERT_EQ(seen.size(), 3u);
  EXPECT_EQ(seen[1].first, LogLevel::kWarn);
  EXPECT_EQ(seen[1].second, "w 2");
  EXPECT_EQ(log_warning_count(), warnings + 1);
  EXPECT_EQ(log_error_count(), errors + 1);
}

TEST_F(LoggingTest, ParsesLevels) {
  EXPECT_EQ(parse_log_level("debug"), LogLevel::kDebug);
  EXPECT_EQ(parse_log_level("warning"), LogLevel::kWarn);
  FLUXVLA_EXPECT_THROW_WITH(parse_log_level("loud"), InvalidArgument, "unknown log level 'loud'");
}

// What reaches stderr: the level, then the rank prefix once a rank is set, then the message;
// filtered levels print nothing.
TEST_F(LoggingTest, RankPrefixAndLevelFilterShapeTheOutput) {
  const LogLevel old = log_level();
  set_log_level(LogLevel::kInfo);
  ::testing::internal::CaptureStderr();
  set_log_rank(3);
  log_info("with rank {}", 3);
  log_debug("filtered out");
  set_log_rank(-1);
  log_info("without rank");
  const std::string out = ::testing::internal::GetCapturedStderr();
  set_log_level(old);
  EXPECT_NE(out.find("] [info] [rank 3] with rank 3\n"), std::string::npos) << out;
  EXPECT_NE(out.find("] [info] without rank\n"), std::string::npos) << out;
  EXPECT_EQ(out.find("filtered out"), std::string::npos) << out;
  EXPECT_EQ(out.find("[rank 3] without rank"), std::string::npos) << out;
  // One line per printed message, each starting with the timestamp.
  EXPECT_EQ(std::count(out.begin(), out.end(), '\n'), 2) << out;
  EXPECT_EQ(out.rfind("[20", 0), 0u) << out;
}

// The fixture itself: a warning without expect_warnings() must fail the test. Checked through
// gtest's own machinery on a nested fixture instance.
class WarningDetector : public testing::FluxvlaTest {
 public:
  void TestBody() override { log_warn("unexpected"); }
  void run_set_up() { SetUp(); }
  void run_tear_down() { TearDown(); }
};

TEST_F(LoggingTest, FixtureFlagsUnexpectedWarnings) {
  expect_warnings();
  ::testing::TestPartResultArray failures;
  {
    ::testing::ScopedFakeTestPartResultReporter reporter(
        ::testing::ScopedFakeTestPartResultReporter::INTERCEPT_ONLY_CURRENT_THREAD, &failures);
    WarningDetector t;
    t.run_set_up();
    t.TestBody();
    t.run_tear_down();
  }
  ASSERT_EQ(failures.size(), 1);
  EXPECT_NE(std::string(failures.GetTestPartResult(0).message()).find("unexpected warnings"),
            std::string::npos);
}

}  // namespace
}  // namespace fluxvla

// Shared gtest main. FLUXVLA_TEST_LOG_LEVEL (debug|info|warn|error|off) sets engine logging;
// the default "warn" keeps test output short.
#include <gtest/gtest.h>

#include <cstdlib>

#include "fluxvla/core/logging.h"

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  const char* level = std::getenv("FLUXVLA_TEST_LOG_LEVEL");
  fluxvla::set_log_level(fluxvla::parse_log_level(level ? level : "warn"));
  return RUN_ALL_TESTS();
}

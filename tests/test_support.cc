#include "test_support.h"

#include <cstdlib>
#include <fstream>
#include <random>

#include "fluxvla/core/logging.h"

namespace fluxvla::testing {

void FluxvlaTest::SetUp() {
  warnings_at_start_ = log_warning_count();
  errors_at_start_ = log_error_count();
}

void FluxvlaTest::TearDown() {
  if (warnings_expected_) return;
  EXPECT_EQ(log_warning_count(), warnings_at_start_) << "the test logged unexpected warnings";
  EXPECT_EQ(log_error_count(), errors_at_start_) << "the test logged unexpected errors";
}

std::filesystem::path source_path(const std::string& relative) {
  const char* root = std::getenv("FLUXVLA_SOURCE_DIR");
  if (root == nullptr) {
    ADD_FAILURE() << "FLUXVLA_SOURCE_DIR is not set; run tests through ctest";
    return relative;
  }
  return std::filesystem::path(root) / relative;
}

TempDir::TempDir() {
  std::random_device device;
  const auto base = std::filesystem::temp_directory_path();
  for (int attempt = 0; attempt < 100; ++attempt) {
    auto candidate = base / ("fluxvla-test-" + std::to_string(device()));
    if (std::filesystem::create_directory(candidate)) {
      path_ = candidate;
      return;
    }
  }
  throw std::runtime_error("could not create a temporary directory");
}

TempDir::~TempDir() {
  std::error_code ec;
  std::filesystem::remove_all(path_, ec);
}

std::filesystem::path TempDir::write(const std::string& relative, const std::string& text) const {
  const auto full = path_ / relative;
  std::filesystem::create_directories(full.parent_path());
  std::ofstream out(full, std::ios::binary);
  out << text;
  return full;
}

}  // namespace fluxvla::testing

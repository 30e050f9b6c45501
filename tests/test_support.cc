#include "test_support.h"

#include <cerrno>
#include <cstdlib>
#include <fstream>
#include <random>

#include "fluxvla/core/config_io.h"
#include "fluxvla/core/logging.h"

namespace fluxvla {
void PrintTo(const ConfigValue& value, std::ostream* os) { *os << to_flow_yaml(value); }
}  // namespace fluxvla

namespace fluxvla::testing {

void FluxvlaTest::SetUp() {
  warnings_at_start_ = log_warning_count();
  errors_at_start_ = log_error_count();
}

uint64_t FluxvlaTest::trace_seed(uint64_t fallback) {
  const uint64_t seed = test_seed(fallback);
  seed_trace_.reset();
  seed_trace_.emplace(__FILE__, __LINE__, seed_trace(seed));
  return seed;
}

void FluxvlaTest::TearDown() {
  seed_trace_.reset();
  if (warnings_expected_) return;
  EXPECT_EQ(log_warning_count(), warnings_at_start_) << "the test logged unexpected warnings";
  EXPECT_EQ(log_error_count(), errors_at_start_) << "the test logged unexpected errors";
}

uint64_t test_seed(uint64_t fallback) {
  const char* text = std::getenv("FLUXVLA_TEST_SEED");
  if (text == nullptr || *text == '\0') return fallback;
  char* end = nullptr;
  errno = 0;
  const unsigned long long value = std::strtoull(text, &end, 10);
  if (errno != 0 || *end != '\0' || *text == '-') {
    ADD_FAILURE() << "FLUXVLA_TEST_SEED='" << text << "' is not an unsigned decimal; using " << fallback;
    return fallback;
  }
  return static_cast<uint64_t>(value);
}

int test_repeat(int base) {
  const char* text = std::getenv("FLUXVLA_TEST_REPEAT");
  if (text == nullptr || *text == '\0') return base;
  char* end = nullptr;
  const long factor = std::strtol(text, &end, 10);
  if (*end != '\0' || factor < 1 || factor > 1000000) {
    ADD_FAILURE() << "FLUXVLA_TEST_REPEAT='" << text << "' must be an integer in [1, 1000000]";
    return base;
  }
  return base * static_cast<int>(factor);
}

std::string seed_trace(uint64_t seed) {
  return "seed " + std::to_string(seed) + " (replay: FLUXVLA_TEST_SEED=" + std::to_string(seed) + ")";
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

std::map<std::string, std::string> read_tree(const std::filesystem::path& root) {
  std::map<std::string, std::string> files;
  for (const auto& e : std::filesystem::recursive_directory_iterator(root)) {
    if (!e.is_regular_file()) continue;
    std::ifstream in(e.path(), std::ios::binary);
    files[std::filesystem::relative(e.path(), root).string()] =
        std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  }
  return files;
}

std::filesystem::path TempDir::write(const std::string& relative, const std::string& text) const {
  const auto full = path_ / relative;
  std::filesystem::create_directories(full.parent_path());
  std::ofstream out(full, std::ios::binary);
  out << text;
  return full;
}

}  // namespace fluxvla::testing

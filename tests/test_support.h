// Test support shared by every test binary.
//
// FluxvlaTest: base fixture that fails a test which logs a warning or error it did not announce
// with expect_warnings() (STYLE.md 21). source_path("configs/x.yaml") finds files of the source
// tree through FLUXVLA_SOURCE_DIR (set by CTest). TempDir makes and removes a scratch folder.
// Randomized tests take their seed from FLUXVLA_TEST_SEED (STYLE.md 19): one override
// variable for every test binary, the seed printed with every failure, a repeat factor for soaks.
#pragma once

#include <gtest/gtest.h>

#include <cstdint>
#include <filesystem>
#include <map>
#include <optional>
#include <string>

#include "fluxvla/core/config_value.h"
#include "fluxvla/core/error.h"

namespace fluxvla {
// gtest prints a ConfigValue that fails an EXPECT_EQ as flow YAML, not as its bytes.
void PrintTo(const ConfigValue& value, std::ostream* os);
}  // namespace fluxvla

namespace fluxvla::testing {

class FluxvlaTest : public ::testing::Test {
 protected:
  void SetUp() override;
  void TearDown() override;
  // The test is expected to log warnings or errors; do not fail it for them.
  void expect_warnings() { warnings_expected_ = true; }
  // test_seed(fallback), and from here to the end of the test every failure carries
  // seed_trace(seed). For seeds drawn in SetUp (a fixture's torch::manual_seed); call it once per
  // test, before any SCOPED_TRACE of the test body.
  uint64_t trace_seed(uint64_t fallback);

 private:
  std::optional<::testing::ScopedTrace> seed_trace_;
  size_t warnings_at_start_ = 0;
  size_t errors_at_start_ = 0;
  bool warnings_expected_ = false;
};

// Seed of a randomized test: `fallback` unless the environment sets FLUXVLA_TEST_SEED (an unsigned
// decimal; anything else fails the test instead of silently using the fallback).
uint64_t test_seed(uint64_t fallback);
// Number of random cases: `base` times FLUXVLA_TEST_REPEAT (>= 1; default 1) for soak runs.
int test_repeat(int base);
// "seed 42 (replay: FLUXVLA_TEST_SEED=42)": the text every failure of a seeded test carries.
std::string seed_trace(uint64_t seed);

// Declares `const uint64_t name` = test_seed(fallback) and attaches seed_trace(name) to every
// failure reported in the enclosing scope (SCOPED_TRACE), so a failing random case can be replayed.
#define FLUXVLA_TEST_SEED_SCOPE(name, fallback)                  \
  const uint64_t name = ::fluxvla::testing::test_seed(fallback); \
  SCOPED_TRACE(::fluxvla::testing::seed_trace(name))

// Absolute path of `relative` inside the source tree.
std::filesystem::path source_path(const std::string& relative);

// A fresh directory under the system temp dir, removed (recursively) on destruction.
class TempDir {
 public:
  TempDir();
  ~TempDir();
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  const std::filesystem::path& path() const { return path_; }
  // Writes `text` to path()/relative (creating parent folders) and returns the full path.
  std::filesystem::path write(const std::string& relative, const std::string& text) const;

 private:
  std::filesystem::path path_;
};

// Every regular file under `root` (relative path -> contents): for byte-identity checks of
// generated datasets.
std::map<std::string, std::string> read_tree(const std::filesystem::path& root);

// Expects `statement` to throw `ErrorType` whose message contains every one of `needles`.
#define FLUXVLA_EXPECT_THROW_WITH(statement, ErrorType, ...)                              \
  do {                                                                                    \
    try {                                                                                 \
      statement;                                                                          \
      ADD_FAILURE() << "expected " #ErrorType " from: " #statement;                       \
    } catch (const ErrorType& e) {                                                        \
      for (const std::string& needle : std::initializer_list<std::string>{__VA_ARGS__}) { \
        EXPECT_NE(std::string(e.what()).find(needle), std::string::npos)                  \
            << "message does not contain \"" << needle << "\":\n  " << e.what();          \
      }                                                                                   \
    }                                                                                     \
  } while (0)

}  // namespace fluxvla::testing

// Test support shared by every test binary.
//
// FluxvlaTest: base fixture that fails a test which logs a warning or error it did not announce
// with expect_warnings() (STYLE.md 21). source_path("configs/x.yaml") finds files of the source
// tree through FLUXVLA_SOURCE_DIR (set by CTest). TempDir makes and removes a scratch folder.
#pragma once

#include <gtest/gtest.h>

#include <filesystem>
#include <string>

#include "fluxvla/core/error.h"

namespace fluxvla::testing {

class FluxvlaTest : public ::testing::Test {
 protected:
  void SetUp() override;
  void TearDown() override;
  // The test is expected to log warnings or errors; do not fail it for them.
  void expect_warnings() { warnings_expected_ = true; }

 private:
  size_t warnings_at_start_ = 0;
  size_t errors_at_start_ = 0;
  bool warnings_expected_ = false;
};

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

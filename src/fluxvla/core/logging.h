// Engine logging: levels, a rank prefix for multi-process runs, and counters of warnings and
// errors so tests can fail on any unexpected warning (STYLE.md 21).
//
// Backed by spdlog (stderr). Format: `[2026-12-12 14:00:00.123] [warn] [rank 1] message`; the
// rank part appears once set_log_rank() was called with a value >= 0.
// Thread-safety: all functions may be called from any thread.
#pragma once

#include <cstddef>
#include <functional>
#include <string>
#include <string_view>

#include <fmt/format.h>

namespace fluxvla {

enum class LogLevel { kDebug, kInfo, kWarn, kError, kOff };

// Parses "debug" | "info" | "warn" | "error" | "off"; throws InvalidArgument otherwise.
LogLevel parse_log_level(std::string_view text);
void set_log_level(LogLevel level);
LogLevel log_level();
void set_log_rank(int rank);  // < 0 removes the prefix

void log_message(LogLevel level, std::string_view message);

template <class... Args>
void log_debug(fmt::format_string<Args...> f, Args&&... args) {
  log_message(LogLevel::kDebug, fmt::format(f, std::forward<Args>(args)...));
}
template <class... Args>
void log_info(fmt::format_string<Args...> f, Args&&... args) {
  log_message(LogLevel::kInfo, fmt::format(f, std::forward<Args>(args)...));
}
template <class... Args>
void log_warn(fmt::format_string<Args...> f, Args&&... args) {
  log_message(LogLevel::kWarn, fmt::format(f, std::forward<Args>(args)...));
}
template <class... Args>
void log_error(fmt::format_string<Args...> f, Args&&... args) {
  log_message(LogLevel::kError, fmt::format(f, std::forward<Args>(args)...));
}

// Warnings and errors logged since process start, counted whatever the level filter.
size_t log_warning_count();
size_t log_error_count();

// While alive, every message (any level, before filtering) is also passed to `observer`.
// Used by tests to assert on specific warnings. Scopes nest; the innermost receives messages.
class LogObserverScope {
 public:
  explicit LogObserverScope(std::function<void(LogLevel, const std::string&)> observer);
  ~LogObserverScope();
  LogObserverScope(const LogObserverScope&) = delete;
  LogObserverScope& operator=(const LogObserverScope&) = delete;

 private:
  std::function<void(LogLevel, const std::string&)> previous_;
};

}  // namespace fluxvla

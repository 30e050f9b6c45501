#include "fluxvla/core/logging.h"

#include <spdlog/sinks/stdout_sinks.h>
#include <spdlog/spdlog.h>

#include <atomic>
#include <mutex>

#include "fluxvla/core/error.h"

namespace fluxvla {
namespace {

struct LogState {
  std::atomic<LogLevel> level{LogLevel::kInfo};
  std::atomic<int> rank{-1};
  std::atomic<size_t> warnings{0};
  std::atomic<size_t> errors{0};
  std::mutex observer_mutex;
  std::function<void(LogLevel, const std::string&)> observer;
  std::shared_ptr<spdlog::logger> logger;

  LogState() {
    logger = std::make_shared<spdlog::logger>("fluxvla", std::make_shared<spdlog::sinks::stderr_sink_mt>());
    logger->set_level(spdlog::level::trace);
    logger->set_pattern("[%Y-%m-%d %H:%M:%S.%e] [%l] %v");
  }
};

LogState& state() {
  static LogState s;  // the one process-global logger (STYLE.md 17 allows the registry and logs)
  return s;
}

spdlog::level::level_enum to_spdlog(LogLevel level) {
  switch (level) {
    case LogLevel::kDebug: return spdlog::level::debug;
    case LogLevel::kInfo: return spdlog::level::info;
    case LogLevel::kWarn: return spdlog::level::warn;
    case LogLevel::kError: return spdlog::level::err;
    case LogLevel::kOff: return spdlog::level::off;
  }
  return spdlog::level::info;
}

}  // namespace

LogLevel parse_log_level(std::string_view text) {
  if (text == "debug") return LogLevel::kDebug;
  if (text == "info") return LogLevel::kInfo;
  if (text == "warn" || text == "warning") return LogLevel::kWarn;
  if (text == "error") return LogLevel::kError;
  if (text == "off") return LogLevel::kOff;
  throw InvalidArgument(fmt::format("unknown log level '{}'; use debug, info, warn, error or off", text));
}

void set_log_level(LogLevel level) { state().level = level; }
LogLevel log_level() { return state().level; }
void set_log_rank(int rank) { state().rank = rank; }

void log_message(LogLevel level, std::string_view message) {
  LogState& s = state();
  if (level == LogLevel::kWarn) ++s.warnings;
  if (level == LogLevel::kError) ++s.errors;
  {
    std::lock_guard<std::mutex> lock(s.observer_mutex);
    if (s.observer) s.observer(level, std::string(message));
  }
  if (level == LogLevel::kOff || level < s.level.load()) return;
  const int rank = s.rank.load();
  if (rank >= 0) {
    s.logger->log(to_spdlog(level), "[rank {}] {}", rank, message);
  } else {
    s.logger->log(to_spdlog(level), "{}", message);
  }
}

size_t log_warning_count() { return state().warnings; }
size_t log_error_count() { return state().errors; }

LogObserverScope::LogObserverScope(std::function<void(LogLevel, const std::string&)> observer) {
  LogState& s = state();
  std::lock_guard<std::mutex> lock(s.observer_mutex);
  previous_ = std::move(s.observer);
  s.observer = std::move(observer);
}

LogObserverScope::~LogObserverScope() {
  LogState& s = state();
  std::lock_guard<std::mutex> lock(s.observer_mutex);
  s.observer = std::move(previous_);
}

}  // namespace fluxvla

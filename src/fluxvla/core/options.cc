#include "fluxvla/core/options.h"

#include <algorithm>

#include "fluxvla/core/registry.h"

namespace fluxvla {
namespace internal {

void throw_type_mismatch(const std::string& path, const OptionType& expected, const ConfigValue& got,
                         const std::string& detail) {
  std::string message = fmt::format("{}: expected {}, got {}", path.empty() ? "<root>" : path,
                                    expected.to_string(), got.describe());
  if (!detail.empty()) message += " (" + detail + ")";
  const std::string origin = got.origin().to_string();
  if (!origin.empty()) message += " at " + origin;
  throw ConfigError(message);
}

}  // namespace internal

void OptionParser::finish() const {
  for (const auto& [key, value] : config_.as_map()) {
    if (std::find(known_.begin(), known_.end(), key) != known_.end()) continue;
    if (std::find(ignored_.begin(), ignored_.end(), key) != ignored_.end()) continue;
    std::string message = fmt::format("{}: unknown option '{}'", join_path(path_, key), key);
    if (auto hint = closest_match(key, known_)) message += fmt::format("; did you mean '{}'?", *hint);
    message += known_.empty() ? "; this component takes no options"
                              : fmt::format("; valid options: {}", join(known_));
    const std::string origin = value.origin().to_string();
    if (!origin.empty()) message += " (" + origin + ")";
    throw ConfigError(message);
  }
}

void OptionParser::missing_required(const std::string& path) const {
  std::string message = fmt::format("{}: required option is missing", path);
  const std::string origin = config_.origin().to_string();
  if (!origin.empty()) message += fmt::format(" (in the block at {})", origin);
  throw ConfigError(message);
}

ConfigValue resolve_component(const Registry& registry, std::string_view category, const ConfigValue& config,
                              const std::string& path) {
  return registry.resolve(category, config, path);
}

}  // namespace fluxvla

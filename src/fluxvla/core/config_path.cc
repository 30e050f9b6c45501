#include "fluxvla/core/config_path.h"

#include <fmt/format.h>

#include <charconv>

#include "fluxvla/core/error.h"

namespace fluxvla {

ConfigPath ConfigPath::parse(std::string_view text) {
  ConfigPath path;
  if (text.empty()) throw ConfigError("empty config path");
  size_t i = 0;
  bool expect_key = true;  // at start or after '.'
  while (i < text.size()) {
    if (text[i] == '[') {
      const size_t close = text.find(']', i);
      if (close == std::string_view::npos) {
        throw ConfigError(fmt::format("config path '{}': unbalanced '['", text));
      }
      const std::string_view digits = text.substr(i + 1, close - i - 1);
      size_t value = 0;
      auto [ptr, ec] = std::from_chars(digits.data(), digits.data() + digits.size(), value);
      if (digits.empty() || ec != std::errc() || ptr != digits.data() + digits.size()) {
        throw ConfigError(
            fmt::format("config path '{}': list index '{}' is not a non-negative integer", text, digits));
      }
      if (expect_key && path.segments_.empty()) {
        throw ConfigError(fmt::format("config path '{}': must start with a key", text));
      }
      path.segments_.emplace_back(value);
      i = close + 1;
      expect_key = false;
      if (i < text.size() && text[i] == '.') {
        ++i;
        expect_key = true;
        if (i == text.size()) throw ConfigError(fmt::format("config path '{}': ends with '.'", text));
      } else if (i < text.size() && text[i] != '[') {
        throw ConfigError(fmt::format("config path '{}': expected '.' or '[' after ']'", text));
      }
      continue;
    }
    const size_t end = text.find_first_of(".[]", i);
    const std::string_view name = text.substr(i, end == std::string_view::npos ? text.size() - i : end - i);
    if (name.empty()) throw ConfigError(fmt::format("config path '{}': empty key", text));
    path.segments_.emplace_back(std::string(name));
    i += name.size();
    expect_key = false;
    if (i < text.size()) {
      if (text[i] == ']') throw ConfigError(fmt::format("config path '{}': unbalanced ']'", text));
      if (text[i] == '.') {
        ++i;
        expect_key = true;
        if (i == text.size()) throw ConfigError(fmt::format("config path '{}': ends with '.'", text));
      }
    }
  }
  return path;
}

ConfigPath ConfigPath::key(std::string name) const {
  ConfigPath out = *this;
  out.segments_.emplace_back(std::move(name));
  return out;
}

ConfigPath ConfigPath::index(size_t i) const {
  ConfigPath out = *this;
  out.segments_.emplace_back(i);
  return out;
}

std::string ConfigPath::to_string() const {
  if (segments_.empty()) return "<root>";
  std::string out;
  for (const auto& segment : segments_) {
    if (const auto* name = std::get_if<std::string>(&segment)) {
      out = join_path(out, *name);
    } else {
      out = index_path(out, std::get<size_t>(segment));
    }
  }
  return out;
}

std::string join_path(const std::string& parent, const std::string& key) {
  return parent.empty() ? key : parent + "." + key;
}

std::string index_path(const std::string& parent, size_t index) {
  return fmt::format("{}[{}]", parent, index);
}

}  // namespace fluxvla

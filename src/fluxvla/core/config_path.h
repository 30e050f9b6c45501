// ConfigPath: an address inside a config tree, written `a.b[2].c` (keys separated by dots,
// list indices in brackets). Used by interpolation (`${a.b[2].c}`), overrides
// (`--set a.b[2].c=1`) and every error message, which names the offending path.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

#include "fluxvla/core/config_value.h"

namespace fluxvla {

class ConfigPath {
 public:
  using Segment = std::variant<std::string, size_t>;  // map key or list index

  ConfigPath() = default;  // the root
  // Parses `a.b[2].c`. Throws ConfigError on an empty key, a bad index or unbalanced brackets.
  static ConfigPath parse(std::string_view text);

  ConfigPath key(std::string name) const;  // this + ".name"
  ConfigPath index(size_t i) const;        // this + "[i]"

  const std::vector<Segment>& segments() const { return segments_; }
  bool is_root() const { return segments_.empty(); }
  // Canonical text: `a.b[2].c`; the root prints as "<root>".
  std::string to_string() const;

  friend bool operator==(const ConfigPath& a, const ConfigPath& b) = default;

 private:
  std::vector<Segment> segments_;
};

// Joins a textual path and a key, e.g. join_path("data", "transforms") == "data.transforms";
// join_path("", "model") == "model". Used for building error paths cheaply.
std::string join_path(const std::string& parent, const std::string& key);
std::string index_path(const std::string& parent, size_t index);

}  // namespace fluxvla

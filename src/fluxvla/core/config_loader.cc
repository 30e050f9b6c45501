#include "fluxvla/core/config_loader.h"

#include <fmt/format.h>

#include <algorithm>
#include <filesystem>
#include <map>
#include <set>

#include "fluxvla/core/config_io.h"
#include "fluxvla/core/error.h"
#include "fluxvla/core/text.h"

namespace fluxvla {
namespace fs = std::filesystem;
namespace {

constexpr const char* kBaseKey = "_base_";
constexpr const char* kDeleteKey = "_delete_";

std::string where(const ConfigValue& v) {
  const std::string origin = v.origin().to_string();
  return origin.empty() ? "" : " (" + origin + ")";
}

std::string keys_hint(const ConfigValue& v) {
  const auto keys = v.keys();
  return keys.empty() ? "it has no keys" : "keys are: " + join(keys);
}

void strip_delete_keys(ConfigValue* v) {
  if (v->is_map()) {
    v->erase(kDeleteKey);
    for (auto& e : v->as_map()) strip_delete_keys(&e.second);
  } else if (v->is_list()) {
    for (auto& item : v->as_list()) strip_delete_keys(&item);
  }
}

bool wants_delete(const ConfigValue& child, const std::string& path) {
  const ConfigValue* flag = child.find(kDeleteKey);
  if (flag == nullptr) return false;
  if (!flag->is_bool()) {
    throw ConfigError(fmt::format("{}{}: _delete_ must be true or false, got {}", join_path(path, kDeleteKey),
                                  where(*flag), flag->describe()));
  }
  return flag->as_bool();
}

class FileLoader {
 public:
  ConfigValue load(const fs::path& file) {
    const std::string display = file.lexically_normal().string();
    std::error_code ec;
    fs::path canonical = fs::weakly_canonical(file, ec);
    if (ec) canonical = file.lexically_normal();
    auto it = std::find(stack_canonical_.begin(), stack_canonical_.end(), canonical);
    if (it != stack_canonical_.end()) {
      std::string chain;
      for (size_t i = it - stack_canonical_.begin(); i < stack_display_.size(); ++i) {
        chain += stack_display_[i] + " -> ";
      }
      throw ConfigError(fmt::format("config inheritance cycle: {}{}", chain, display));
    }
    if (!fs::is_regular_file(file)) {
      std::string msg = fmt::format("{}: config file not found", display);
      if (!stack_display_.empty()) msg += fmt::format(" (listed in _base_ of {})", stack_display_.back());
      throw ConfigError(msg);
    }
    stack_canonical_.push_back(canonical);
    stack_display_.push_back(display);
    ConfigValue own = load_yaml_file(display);
    if (own.is_null()) own = ConfigValue::map();
    if (!own.is_map()) {
      throw ConfigError(
          fmt::format("{}: top level of a config file must be a map, got {}", display, own.kind_name()));
    }
    ConfigValue merged = ConfigValue::map();
    if (const ConfigValue* bases = own.find(kBaseKey)) {
      std::vector<std::string> rel;
      if (bases->is_string()) {
        rel.push_back(bases->as_string());
      } else if (bases->is_list()) {
        for (size_t i = 0; i < bases->size(); ++i) {
          const ConfigValue& item = bases->as_list()[i];
          if (!item.is_string()) {
            throw ConfigError(fmt::format("{}: _base_[{}] must be a path string, got {}",
                                          item.origin().to_string(), i, item.describe()));
          }
          rel.push_back(item.as_string());
        }
      } else {
        throw ConfigError(fmt::format("{}: _base_ must be a path or a list of paths, got {}",
                                      bases->origin().to_string(), bases->describe()));
      }
      for (const auto& r : rel) {
        ConfigValue base = load(file.parent_path() / r);
        merge_config(&merged, base);
      }
      own.erase(kBaseKey);
    }
    merge_config(&merged, own);
    stack_canonical_.pop_back();
    stack_display_.pop_back();
    return merged;
  }

 private:
  std::vector<fs::path> stack_canonical_;
  std::vector<std::string> stack_display_;
};

// Walks `path` from the root, creating map keys as needed; returns the slot to assign.
ConfigValue* override_slot(ConfigValue* root, const ConfigPath& path, const std::string& text) {
  ConfigValue* node = root;
  ConfigPath walked;
  const auto& segments = path.segments();
  for (size_t i = 0; i < segments.size(); ++i) {
    if (const auto* name = std::get_if<std::string>(&segments[i])) {
      if (node->is_null()) *node = ConfigValue::map();
      if (!node->is_map()) {
        throw ConfigError(fmt::format("--set {}: '{}' is {} {}, not a map, so it has no key '{}'", text,
                                      walked.to_string(), node->kind_name(), node->describe(), *name));
      }
      ConfigValue* child = node->find(*name);
      if (child == nullptr) child = &node->set(*name, ConfigValue::null());
      node = child;
      walked = walked.key(*name);
    } else {
      const size_t index = std::get<size_t>(segments[i]);
      if (!node->is_list()) {
        throw ConfigError(fmt::format("--set {}: '{}' is {} {}, not a list, so it has no index [{}]", text,
                                      walked.to_string(), node->kind_name(), node->describe(), index));
      }
      if (index >= node->size()) {
        throw ConfigError(fmt::format("--set {}: index [{}] is out of range for '{}' (length {})", text,
                                      index, walked.to_string(), node->size()));
      }
      node = &node->as_list()[index];
      walked = walked.index(index);
    }
  }
  return node;
}

class Interpolator {
 public:
  explicit Interpolator(ConfigValue* root) : root_(root) {}

  void run() { resolve_subtree(root_, ConfigPath()); }

 private:
  struct Reference {
    size_t begin;  // position of "${"
    size_t end;    // one past "}"
    std::string target;
  };

  // Finds references in `text`; `$${` is an escape and is not a reference.
  static std::vector<Reference> find_references(const std::string& text, const std::string& where_text) {
    std::vector<Reference> refs;
    size_t pos = 0;
    while ((pos = text.find("${", pos)) != std::string::npos) {
      if (pos > 0 && text[pos - 1] == '$') {
        pos += 2;
        continue;
      }
      const size_t close = text.find('}', pos + 2);
      if (close == std::string::npos) {
        throw ConfigError(fmt::format("{}: unterminated '${{' in \"{}\"", where_text, text));
      }
      refs.push_back({pos, close + 1, text.substr(pos + 2, close - pos - 2)});
      pos = close + 1;
    }
    return refs;
  }

  static std::string unescape(const std::string& text) {
    std::string out;
    for (size_t i = 0; i < text.size(); ++i) {
      if (text.compare(i, 3, "$${") == 0) {
        out += "${";
        i += 2;
      } else {
        out += text[i];
      }
    }
    return out;
  }

  std::string describe_node(const ConfigPath& path, const ConfigValue& node) const {
    return path.to_string() + where(node);
  }

  void mark_done(const ConfigValue& node, const ConfigPath& path) {
    done_.insert(path.to_string());
    if (node.is_list()) {
      for (size_t i = 0; i < node.size(); ++i) mark_done(node.as_list()[i], path.index(i));
    } else if (node.is_map()) {
      for (const auto& e : node.as_map()) mark_done(e.second, path.key(e.first));
    }
  }

  // Resolves the node at `path` (and below) in place.
  void resolve_subtree(ConfigValue* node, const ConfigPath& path) {
    const std::string key = path.to_string();
    if (done_.count(key)) return;
    auto it = std::find(in_progress_.begin(), in_progress_.end(), key);
    if (it != in_progress_.end()) {
      std::string chain;
      for (; it != in_progress_.end(); ++it) chain += *it + " -> ";
      throw ConfigError(fmt::format("interpolation cycle: {}{}{}", chain, key, where(*node)));
    }
    in_progress_.push_back(key);
    if (node->is_string()) {
      resolve_string(node, path);
    } else if (node->is_list()) {
      for (size_t i = 0; i < node->size(); ++i) resolve_subtree(&node->as_list()[i], path.index(i));
    } else if (node->is_map()) {
      for (auto& e : node->as_map()) resolve_subtree(&e.second, path.key(e.first));
    }
    in_progress_.pop_back();
    done_.insert(key);
  }

  void resolve_string(ConfigValue* node, const ConfigPath& path) {
    const std::string text = node->as_string();
    const std::string here = describe_node(path, *node);
    const auto refs = find_references(text, here);
    if (refs.empty()) {
      if (text.find("$${") != std::string::npos) {
        const ConfigOrigin origin = node->origin();
        *node = ConfigValue::string(unescape(text));
        node->set_origin(origin);
      }
      return;
    }
    const ConfigOrigin origin = node->origin();
    if (refs.size() == 1 && refs[0].begin == 0 && refs[0].end == text.size()) {
      ConfigValue value = *lookup(refs[0].target, here);
      value.set_origin(origin);
      *node = std::move(value);
      // The copy is already resolved: never rescan it (a literal "${" from "$${" must stay).
      mark_done(*node, path);
      return;
    }
    std::string out;
    size_t last = 0;
    for (const auto& ref : refs) {
      out += unescape(text.substr(last, ref.begin - last));
      const ConfigValue& value = *lookup(ref.target, here);
      if (!value.is_scalar()) {
        throw ConfigError(
            fmt::format("{}: reference ${{{}}} inside a string must name a scalar, but '{}' is a {}", here,
                        ref.target, ref.target, value.kind_name()));
      }
      out += value.is_string() ? value.as_string() : to_flow_yaml(value);
      last = ref.end;
    }
    out += unescape(text.substr(last));
    *node = ConfigValue::string(out);
    node->set_origin(origin);
  }

  // Finds the fully resolved node named by `target`; `here` names the referring node.
  const ConfigValue* lookup(const std::string& target, const std::string& here) {
    ConfigPath path;
    try {
      path = ConfigPath::parse(target);
    } catch (const ConfigError& e) {
      throw ConfigError(fmt::format("{}: bad reference ${{{}}}: {}", here, target, e.message()));
    }
    ConfigValue* node = root_;
    ConfigPath walked;
    for (const auto& segment : path.segments()) {
      // An intermediate node may itself be a reference (a: ${b}; ${a.c} means b.c).
      if (node->is_string() && node != root_) resolve_subtree(node, walked);
      if (const auto* name = std::get_if<std::string>(&segment)) {
        ConfigValue* child = node->find(*name);
        if (child == nullptr) {
          const std::string reason =
              node->is_map()
                  ? fmt::format("'{}' has no key '{}'; {}", walked.is_root() ? "<root>" : walked.to_string(),
                                *name, keys_hint(*node))
                  : fmt::format("'{}' is a {}, not a map", walked.to_string(), node->kind_name());
          throw ConfigError(fmt::format("{}: reference ${{{}}} not found: {}", here, target, reason));
        }
        node = child;
        walked = walked.key(*name);
      } else {
        const size_t index = std::get<size_t>(segment);
        if (!node->is_list() || index >= node->size()) {
          const std::string reason =
              node->is_list()
                  ? fmt::format("index [{}] out of range for '{}' (length {})", index, walked.to_string(),
                                node->size())
                  : fmt::format("'{}' is a {}, not a list", walked.to_string(), node->kind_name());
          throw ConfigError(fmt::format("{}: reference ${{{}}} not found: {}", here, target, reason));
        }
        node = &node->as_list()[index];
        walked = walked.index(index);
      }
    }
    resolve_subtree(node, walked);
    return node;
  }

  ConfigValue* root_;
  std::vector<std::string> in_progress_;
  std::set<std::string> done_;
};

}  // namespace

void merge_config(ConfigValue* base, const ConfigValue& child, const std::string& path) {
  if (child.is_map() && base->is_map() && !wants_delete(child, path)) {
    for (const auto& [key, value] : child.as_map()) {
      if (key == kDeleteKey) continue;
      ConfigValue* existing = base->find(key);
      if (existing == nullptr) {
        ConfigValue copy = value;
        strip_delete_keys(&copy);
        base->set(key, std::move(copy));
      } else {
        merge_config(existing, value, join_path(path, key));
      }
    }
    return;
  }
  if (child.is_map()) wants_delete(child, path);  // validates the flag's type
  ConfigValue copy = child;
  strip_delete_keys(&copy);
  *base = std::move(copy);
}

void apply_override(ConfigValue* root, const std::string& assignment) {
  const size_t eq = assignment.find('=');
  if (eq == std::string::npos || eq == 0) {
    throw ConfigError(fmt::format("--set {}: expected path=value", assignment));
  }
  const std::string key = assignment.substr(0, eq);
  ConfigPath path;
  try {
    path = ConfigPath::parse(key);
  } catch (const ConfigError& e) {
    throw ConfigError(fmt::format("--set {}: {}", assignment, e.message()));
  }
  ConfigValue value = with_context(fmt::format("--set {}", assignment),
                                   [&] { return parse_yaml(assignment.substr(eq + 1), "--set"); });
  ConfigOrigin origin;
  origin.file = "--set " + key;
  value.set_origin(origin);
  value.set_origin_recursive(origin);
  if (root->is_null()) *root = ConfigValue::map();
  *override_slot(root, path, assignment) = std::move(value);
}

void interpolate_config(ConfigValue* root) { Interpolator(root).run(); }

const ConfigValue* find_path(const ConfigValue& root, const ConfigPath& path, std::string* why) {
  const ConfigValue* node = &root;
  ConfigPath walked;
  for (const auto& segment : path.segments()) {
    if (const auto* name = std::get_if<std::string>(&segment)) {
      const ConfigValue* child = node->find(*name);
      if (child == nullptr) {
        if (why) *why = fmt::format("'{}' has no key '{}'", walked.to_string(), *name);
        return nullptr;
      }
      node = child;
      walked = walked.key(*name);
    } else {
      const size_t index = std::get<size_t>(segment);
      if (!node->is_list() || index >= node->size()) {
        if (why) *why = fmt::format("'{}' has no index [{}]", walked.to_string(), index);
        return nullptr;
      }
      node = &node->as_list()[index];
      walked = walked.index(index);
    }
  }
  return node;
}

ConfigValue load_config(const std::string& path, const ConfigLoadOptions& options) {
  ConfigValue config = FileLoader().load(fs::path(path));
  for (const auto& assignment : options.overrides) apply_override(&config, assignment);
  if (options.interpolate) interpolate_config(&config);
  return config;
}

}  // namespace fluxvla

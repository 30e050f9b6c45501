#include "fluxvla/core/config_value.h"

#include <fmt/format.h>

#include <cmath>

#include "fluxvla/core/config_io.h"
#include "fluxvla/core/error.h"

namespace fluxvla {

std::string ConfigOrigin::to_string() const {
  if (file.empty()) return "";
  if (line <= 0) return file;
  return fmt::format("{}:{}:{}", file, line, column);
}

ConfigValue ConfigValue::boolean(bool v) {
  ConfigValue out;
  out.kind_ = Kind::kBool;
  out.bool_ = v;
  return out;
}

ConfigValue ConfigValue::integer(int64_t v) {
  ConfigValue out;
  out.kind_ = Kind::kInt;
  out.int_ = v;
  return out;
}

ConfigValue ConfigValue::floating(double v) {
  ConfigValue out;
  out.kind_ = Kind::kFloat;
  out.float_ = v;
  return out;
}

ConfigValue ConfigValue::string(std::string v) {
  ConfigValue out;
  out.kind_ = Kind::kString;
  out.string_ = std::move(v);
  return out;
}

ConfigValue ConfigValue::list(List items) {
  ConfigValue out;
  out.kind_ = Kind::kList;
  out.list_ = std::move(items);
  return out;
}

ConfigValue ConfigValue::map(Map entries) {
  ConfigValue out;
  out.kind_ = Kind::kMap;
  out.map_ = std::move(entries);
  return out;
}

const char* ConfigValue::kind_name(Kind kind) {
  switch (kind) {
    case Kind::kNull: return "null";
    case Kind::kBool: return "bool";
    case Kind::kInt: return "int";
    case Kind::kFloat: return "float";
    case Kind::kString: return "string";
    case Kind::kList: return "list";
    case Kind::kMap: return "map";
  }
  return "?";
}

namespace {
[[noreturn]] void wrong_kind(const ConfigValue& v, const char* wanted) {
  throw ConfigError(fmt::format("expected {}, got {} {}", wanted, v.kind_name(), v.describe()));
}
}  // namespace

bool ConfigValue::as_bool() const {
  if (kind_ != Kind::kBool) wrong_kind(*this, "bool");
  return bool_;
}

int64_t ConfigValue::as_int() const {
  if (kind_ != Kind::kInt) wrong_kind(*this, "int");
  return int_;
}

double ConfigValue::as_float() const {
  if (kind_ == Kind::kInt) return static_cast<double>(int_);
  if (kind_ != Kind::kFloat) wrong_kind(*this, "float");
  return float_;
}

const std::string& ConfigValue::as_string() const {
  if (kind_ != Kind::kString) wrong_kind(*this, "string");
  return string_;
}

const ConfigValue::List& ConfigValue::as_list() const {
  if (kind_ != Kind::kList) wrong_kind(*this, "list");
  return list_;
}

ConfigValue::List& ConfigValue::as_list() {
  if (kind_ != Kind::kList) wrong_kind(*this, "list");
  return list_;
}

const ConfigValue::Map& ConfigValue::as_map() const {
  if (kind_ != Kind::kMap) wrong_kind(*this, "map");
  return map_;
}

ConfigValue::Map& ConfigValue::as_map() {
  if (kind_ != Kind::kMap) wrong_kind(*this, "map");
  return map_;
}

const ConfigValue* ConfigValue::find(std::string_view key) const {
  if (kind_ != Kind::kMap) return nullptr;
  for (const auto& [k, v] : map_) {
    if (k == key) return &v;
  }
  return nullptr;
}

ConfigValue* ConfigValue::find(std::string_view key) {
  return const_cast<ConfigValue*>(static_cast<const ConfigValue*>(this)->find(key));
}

ConfigValue& ConfigValue::set(std::string key, ConfigValue value) {
  if (kind_ != Kind::kMap) wrong_kind(*this, "map");
  for (auto& [k, v] : map_) {
    if (k == key) {
      v = std::move(value);
      return v;
    }
  }
  map_.emplace_back(std::move(key), std::move(value));
  return map_.back().second;
}

bool ConfigValue::erase(std::string_view key) {
  if (kind_ != Kind::kMap) wrong_kind(*this, "map");
  for (auto it = map_.begin(); it != map_.end(); ++it) {
    if (it->first == key) {
      map_.erase(it);
      return true;
    }
  }
  return false;
}

std::vector<std::string> ConfigValue::keys() const {
  std::vector<std::string> out;
  if (kind_ == Kind::kMap) {
    out.reserve(map_.size());
    for (const auto& e : map_) out.push_back(e.first);
  }
  return out;
}

size_t ConfigValue::size() const {
  if (kind_ == Kind::kMap) return map_.size();
  if (kind_ == Kind::kList) return list_.size();
  return 0;
}

void ConfigValue::set_origin_recursive(const ConfigOrigin& origin) {
  if (origin_.file.empty()) origin_ = origin;
  for (auto& item : list_) item.set_origin_recursive(origin);
  for (auto& e : map_) e.second.set_origin_recursive(origin);
}

std::string ConfigValue::describe() const {
  std::string text = to_flow_yaml(*this);
  if (kind_ == Kind::kString) text = "\"" + string_ + "\"";
  constexpr size_t kMax = 60;
  if (text.size() > kMax) text = text.substr(0, kMax - 3) + "...";
  return text;
}

bool operator==(const ConfigValue& a, const ConfigValue& b) {
  if (a.kind_ != b.kind_) return false;
  switch (a.kind_) {
    case ConfigValue::Kind::kNull: return true;
    case ConfigValue::Kind::kBool: return a.bool_ == b.bool_;
    case ConfigValue::Kind::kInt: return a.int_ == b.int_;
    case ConfigValue::Kind::kFloat:
      return a.float_ == b.float_ || (std::isnan(a.float_) && std::isnan(b.float_));
    case ConfigValue::Kind::kString: return a.string_ == b.string_;
    case ConfigValue::Kind::kList: return a.list_ == b.list_;
    case ConfigValue::Kind::kMap: return a.map_ == b.map_;
  }
  return false;
}

}  // namespace fluxvla

// ConfigValue: the in-memory tree of a configuration (YAML subset: null, bool, int, float,
// string, list, map with insertion order), with the origin (file, line, column) of each node
// so that every error can name where a value came from.
//
// Values are plain data (copyable, no shared references), unlike YAML::Node. A map keeps keys in
// insertion order, which is the order users wrote them and the order dumps print them.
// Thread-safety: const methods are safe to call concurrently; mutation is not.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace fluxvla {

// Where a config node was written. `file` empty means "built in code"; line/column are 1-based
// (0 when unknown). A `--set` override has file "--set".
struct ConfigOrigin {
  std::string file;
  int line = 0;
  int column = 0;

  // "configs/a.yaml:12:3", "configs/a.yaml", or "" when unknown.
  std::string to_string() const;
};

class ConfigValue {
 public:
  enum class Kind { kNull, kBool, kInt, kFloat, kString, kList, kMap };
  using List = std::vector<ConfigValue>;
  using Entry = std::pair<std::string, ConfigValue>;
  using Map = std::vector<Entry>;

  ConfigValue() = default;  // null
  static ConfigValue null() { return ConfigValue(); }
  static ConfigValue boolean(bool v);
  static ConfigValue integer(int64_t v);
  static ConfigValue floating(double v);
  static ConfigValue string(std::string v);
  static ConfigValue list(List items = {});
  static ConfigValue map(Map entries = {});

  Kind kind() const { return kind_; }
  bool is_null() const { return kind_ == Kind::kNull; }
  bool is_bool() const { return kind_ == Kind::kBool; }
  bool is_int() const { return kind_ == Kind::kInt; }
  bool is_float() const { return kind_ == Kind::kFloat; }
  bool is_number() const { return kind_ == Kind::kInt || kind_ == Kind::kFloat; }
  bool is_string() const { return kind_ == Kind::kString; }
  bool is_list() const { return kind_ == Kind::kList; }
  bool is_map() const { return kind_ == Kind::kMap; }
  bool is_scalar() const { return !is_list() && !is_map(); }

  // Typed accessors; throw ConfigError naming the kind found when the kind differs.
  // as_float() accepts ints too.
  bool as_bool() const;
  int64_t as_int() const;
  double as_float() const;
  const std::string& as_string() const;
  const List& as_list() const;
  List& as_list();
  const Map& as_map() const;
  Map& as_map();

  // Map access. find() returns nullptr when absent (or when this is not a map).
  const ConfigValue* find(std::string_view key) const;
  ConfigValue* find(std::string_view key);
  bool contains(std::string_view key) const { return find(key) != nullptr; }
  // Inserts or replaces, keeping the position of an existing key. Requires is_map().
  ConfigValue& set(std::string key, ConfigValue value);
  // Removes a key if present; returns whether it was there. Requires is_map().
  bool erase(std::string_view key);
  std::vector<std::string> keys() const;

  size_t size() const;  // entries of a map or list, 0 otherwise

  const ConfigOrigin& origin() const { return origin_; }
  void set_origin(ConfigOrigin origin) { origin_ = std::move(origin); }
  // Sets the origin of this node and all descendants that have none.
  void set_origin_recursive(const ConfigOrigin& origin);

  // Short human description used in messages: `"224"` (quoted string), `224`, `[1, 2]`, `{a: 1}`,
  // truncated to ~60 characters.
  std::string describe() const;
  static const char* kind_name(Kind kind);
  const char* kind_name() const { return kind_name(kind_); }

  // Structural equality; origins are ignored; int 1 != float 1.0.
  friend bool operator==(const ConfigValue& a, const ConfigValue& b);

 private:
  Kind kind_ = Kind::kNull;
  bool bool_ = false;
  int64_t int_ = 0;
  double float_ = 0.0;
  std::string string_;
  List list_;
  Map map_;
  ConfigOrigin origin_;
};

}  // namespace fluxvla

// Component options: plain structs with defaults next to each field and ONE field list.
//
// A component's options struct lists its fields once, in a visit() template, and that single
// listing drives YAML parsing, unknown-key checks, the resolved-config dump and the registry's
// option docs (STYLE.md 6):
//
//   struct ResizeOptions {
//     std::array<int64_t, 2> size = {224, 224};
//     Interpolation interpolation = Interpolation::kBilinear;  // enum with EnumTraits
//     std::string path;
//     template <class V> void visit(V& v) {
//       v.field("size", &size, "Output [height, width] in pixels.");
//       v.field("interpolation", &interpolation, "Resampling filter.");
//       v.required("path", &path, "Where the images live.");
//     }
//     // Optional: checked after parsing. Throw ConfigError("<key>...: why"), naming the key
//     // relative to this component; the caller prefixes the component's config path.
//     void validate() const;
//   };
//
// Supported field types: bool; int, int32_t, int64_t, size_t; float, double; std::string;
// enum classes with an EnumTraits specialization; std::vector<T>; std::array<T, N>;
// std::optional<T> (null = unset); std::map<std::string, T>; ConfigValue (anything, unchecked);
// Component<Base> (a nested component of Base's registry category, see registry.h); another
// options struct with its own visit() (a nested map, e.g. a loader's options inside `data`).
#pragma once

#include <array>
#include <cstdint>
#include <limits>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <string_view>
#include <type_traits>
#include <utility>
#include <vector>

#include <fmt/format.h>

#include "fluxvla/core/config_path.h"
#include "fluxvla/core/config_value.h"
#include "fluxvla/core/error.h"
#include "fluxvla/core/option_type.h"
#include "fluxvla/core/text.h"

namespace fluxvla {

class Registry;

// Names of an enum class's values as written in configs. Specialize per enum:
//   template <> struct EnumTraits<Mode> {
//     static std::vector<std::pair<Mode, std::string_view>> names() {
//       return {{Mode::kTracking, "tracking"}, {Mode::kSettle, "settle"}};
//     }
//   };
template <class E>
struct EnumTraits;

// A nested component: its resolved config ({type: Name, ...every option}) and where it sits.
// Build it with registry.build(component, args...). Unset (null config) when the option was
// absent and not required.
template <class Base>
struct Component {
  ConfigValue config;
  std::string path;

  bool is_set() const { return !config.is_null(); }
  std::string type() const {
    const ConfigValue* t = config.find("type");
    return t != nullptr && t->is_string() ? t->as_string() : std::string();
  }
};

// Static description of one option, for docs and `fluxvla registry`.
struct OptionSpec {
  std::string name;
  OptionType type;
  ConfigValue default_value;  // null when there is no meaningful default
  std::string doc;
  bool required = false;
};

// Resolves a nested component block (defined in registry.cc): returns {type, all options}.
ConfigValue resolve_component(const Registry& registry, std::string_view category, const ConfigValue& config,
                              const std::string& path);

struct ParseContext {
  const Registry* registry = nullptr;  // needed only for Component<> fields
};

namespace internal {

[[noreturn]] void throw_type_mismatch(const std::string& path, const OptionType& expected,
                                      const ConfigValue& got, const std::string& detail = "");

template <class T>
struct always_false : std::false_type {};

template <class T, class = void>
struct has_registry_category : std::false_type {};
template <class T>
struct has_registry_category<T, std::void_t<decltype(T::kRegistryCategory)>> : std::true_type {};

}  // namespace internal

// OptionTraits<T>: type(), parse(value, path, ctx), dump(value) for every supported field type.
template <class T, class Enable = void>
struct OptionTraits {
  static_assert(internal::always_false<T>::value, "unsupported option field type");
};

template <>
struct OptionTraits<bool> {
  static OptionType type() { return {OptionType::Kind::kBool}; }
  static bool parse(const ConfigValue& v, const std::string& path, const ParseContext&) {
    if (!v.is_bool()) internal::throw_type_mismatch(path, type(), v);
    return v.as_bool();
  }
  static ConfigValue dump(bool v) { return ConfigValue::boolean(v); }
};

template <class T>
struct OptionTraits<T, std::enable_if_t<std::is_integral_v<T> && !std::is_same_v<T, bool>>> {
  static OptionType type() { return {OptionType::Kind::kInt}; }
  static T parse(const ConfigValue& v, const std::string& path, const ParseContext&) {
    if (!v.is_int()) internal::throw_type_mismatch(path, type(), v);
    const int64_t x = v.as_int();
    if constexpr (std::is_unsigned_v<T>) {
      if (x < 0) internal::throw_type_mismatch(path, type(), v, "must be >= 0");
      if (static_cast<uint64_t>(x) > std::numeric_limits<T>::max()) {
        internal::throw_type_mismatch(path, type(), v, "out of range");
      }
    } else {
      if (x < static_cast<int64_t>(std::numeric_limits<T>::min()) ||
          x > static_cast<int64_t>(std::numeric_limits<T>::max())) {
        internal::throw_type_mismatch(path, type(), v, "out of range");
      }
    }
    return static_cast<T>(x);
  }
  static ConfigValue dump(T v) { return ConfigValue::integer(static_cast<int64_t>(v)); }
};

template <class T>
struct OptionTraits<T, std::enable_if_t<std::is_floating_point_v<T>>> {
  static OptionType type() { return {OptionType::Kind::kFloat}; }
  static T parse(const ConfigValue& v, const std::string& path, const ParseContext&) {
    if (!v.is_number()) internal::throw_type_mismatch(path, type(), v);
    return static_cast<T>(v.as_float());
  }
  static ConfigValue dump(T v) { return ConfigValue::floating(static_cast<double>(v)); }
};

template <>
struct OptionTraits<std::string> {
  static OptionType type() { return {OptionType::Kind::kString}; }
  static std::string parse(const ConfigValue& v, const std::string& path, const ParseContext&) {
    if (!v.is_string()) internal::throw_type_mismatch(path, type(), v);
    return v.as_string();
  }
  static ConfigValue dump(const std::string& v) { return ConfigValue::string(v); }
};

template <class E>
struct OptionTraits<E, std::enable_if_t<std::is_enum_v<E>>> {
  static OptionType type() {
    OptionType t{OptionType::Kind::kEnum};
    for (const auto& [value, name] : EnumTraits<E>::names()) t.choices.emplace_back(name);
    return t;
  }
  static E parse(const ConfigValue& v, const std::string& path, const ParseContext&) {
    if (v.is_string()) {
      for (const auto& [value, name] : EnumTraits<E>::names()) {
        if (v.as_string() == name) return value;
      }
    }
    internal::throw_type_mismatch(path, type(), v);
  }
  static ConfigValue dump(E v) {
    for (const auto& [value, name] : EnumTraits<E>::names()) {
      if (value == v) return ConfigValue::string(std::string(name));
    }
    return ConfigValue::null();
  }
};

template <class T>
struct OptionTraits<std::vector<T>> {
  static OptionType type() { return {OptionType::Kind::kList, {OptionTraits<T>::type()}}; }
  static std::vector<T> parse(const ConfigValue& v, const std::string& path, const ParseContext& ctx) {
    if (!v.is_list()) internal::throw_type_mismatch(path, type(), v);
    std::vector<T> out;
    out.reserve(v.size());
    for (size_t i = 0; i < v.size(); ++i) {
      out.push_back(OptionTraits<T>::parse(v.as_list()[i], index_path(path, i), ctx));
    }
    return out;
  }
  static ConfigValue dump(const std::vector<T>& v) {
    ConfigValue::List items;
    items.reserve(v.size());
    for (const auto& x : v) items.push_back(OptionTraits<T>::dump(x));
    return ConfigValue::list(std::move(items));
  }
};

template <class T, size_t N>
struct OptionTraits<std::array<T, N>> {
  static OptionType type() {
    OptionType t{OptionType::Kind::kTuple};
    t.elements.assign(N, OptionTraits<T>::type());
    return t;
  }
  static std::array<T, N> parse(const ConfigValue& v, const std::string& path, const ParseContext& ctx) {
    if (!v.is_list()) internal::throw_type_mismatch(path, type(), v);
    if (v.size() != N) {
      internal::throw_type_mismatch(path, type(), v, fmt::format("has {} elements", v.size()));
    }
    std::array<T, N> out{};
    for (size_t i = 0; i < N; ++i) {
      // An element of the wrong type is reported against the whole tuple, as users write it.
      try {
        out[i] = OptionTraits<T>::parse(v.as_list()[i], index_path(path, i), ctx);
      } catch (const ConfigError&) {
        internal::throw_type_mismatch(path, type(), v);
      }
    }
    return out;
  }
  static ConfigValue dump(const std::array<T, N>& v) {
    ConfigValue::List items;
    for (const auto& x : v) items.push_back(OptionTraits<T>::dump(x));
    return ConfigValue::list(std::move(items));
  }
};

template <class T>
struct OptionTraits<std::optional<T>> {
  static OptionType type() { return {OptionType::Kind::kOptional, {OptionTraits<T>::type()}}; }
  static std::optional<T> parse(const ConfigValue& v, const std::string& path, const ParseContext& ctx) {
    if (v.is_null()) return std::nullopt;
    return OptionTraits<T>::parse(v, path, ctx);
  }
  static ConfigValue dump(const std::optional<T>& v) {
    return v ? OptionTraits<T>::dump(*v) : ConfigValue::null();
  }
};

template <class T>
struct OptionTraits<std::map<std::string, T>> {
  static OptionType type() { return {OptionType::Kind::kMap, {OptionTraits<T>::type()}}; }
  static std::map<std::string, T> parse(const ConfigValue& v, const std::string& path,
                                        const ParseContext& ctx) {
    if (!v.is_map()) internal::throw_type_mismatch(path, type(), v);
    std::map<std::string, T> out;
    for (const auto& [k, item] : v.as_map()) {
      out.emplace(k, OptionTraits<T>::parse(item, join_path(path, k), ctx));
    }
    return out;
  }
  static ConfigValue dump(const std::map<std::string, T>& v) {
    ConfigValue out = ConfigValue::map();
    for (const auto& [k, item] : v) out.set(k, OptionTraits<T>::dump(item));
    return out;
  }
};

template <>
struct OptionTraits<ConfigValue> {
  static OptionType type() { return {OptionType::Kind::kAny}; }
  static ConfigValue parse(const ConfigValue& v, const std::string&, const ParseContext&) { return v; }
  static ConfigValue dump(const ConfigValue& v) { return v; }
};

template <class Base>
struct OptionTraits<Component<Base>> {
  static_assert(internal::has_registry_category<Base>::value,
                "Component<Base> needs `static constexpr std::string_view kRegistryCategory` in Base");
  static OptionType type() {
    OptionType t{OptionType::Kind::kComponent};
    t.category = std::string(Base::kRegistryCategory);
    return t;
  }
  static Component<Base> parse(const ConfigValue& v, const std::string& path, const ParseContext& ctx) {
    if (ctx.registry == nullptr) {
      throw ConfigError(
          fmt::format("{}: cannot resolve a {} component without a registry", path, Base::kRegistryCategory));
    }
    if (v.is_null()) return Component<Base>{ConfigValue::null(), path};
    return Component<Base>{resolve_component(*ctx.registry, Base::kRegistryCategory, v, path), path};
  }
  static ConfigValue dump(const Component<Base>& v) { return v.config; }
};

// Collects OptionSpecs from an options struct's visit().
class OptionDescriber {
 public:
  template <class T>
  void field(const char* name, T* value, const char* doc) {
    add(name, value, doc, false);
  }
  template <class T>
  void required(const char* name, T* value, const char* doc) {
    add(name, value, doc, true);
  }
  std::vector<OptionSpec> take() { return std::move(specs_); }

 private:
  template <class T>
  void add(const char* name, T* value, const char* doc, bool is_required) {
    OptionSpec spec;
    spec.name = name;
    spec.type = OptionTraits<T>::type();
    spec.default_value = is_required ? ConfigValue::null() : OptionTraits<T>::dump(*value);
    spec.doc = doc;
    spec.required = is_required;
    specs_.push_back(std::move(spec));
  }
  std::vector<OptionSpec> specs_;
};

// Fills an options struct from a config map; unknown keys and missing required keys throw.
class OptionParser {
 public:
  OptionParser(const ConfigValue& config, std::string path, ParseContext ctx,
               std::vector<std::string> ignored_keys = {})
      : config_(config), path_(std::move(path)), ctx_(ctx), ignored_(std::move(ignored_keys)) {}

  template <class T>
  void field(const char* name, T* value, const char* doc) {
    parse(name, value, doc, false);
  }
  template <class T>
  void required(const char* name, T* value, const char* doc) {
    parse(name, value, doc, true);
  }
  // Throws for keys no field consumed, with a "did you mean" hint.
  void finish() const;

 private:
  template <class T>
  void parse(const char* name, T* value, const char*, bool is_required) {
    known_.emplace_back(name);
    const ConfigValue* v = config_.find(name);
    const std::string path = join_path(path_, name);
    if (v == nullptr) {
      if (is_required) missing_required(path);
      if constexpr (std::is_same_v<T, ConfigValue>) return;
      // Absent component fields still record where they would sit, and a default component (a
      // family's default slot, e.g. `vision: {type: ConvEncoder}`) is resolved like a given one,
      // so the resolved config holds its every option and resolving it again is the identity.
      if constexpr (requires { value->path; }) {
        value->path = path;
        if (value->is_set() && ctx_.registry != nullptr)
          *value = OptionTraits<T>::parse(value->config, path, ctx_);
      }
      return;
    }
    *value = OptionTraits<T>::parse(*v, path, ctx_);
  }
  [[noreturn]] void missing_required(const std::string& path) const;

  const ConfigValue& config_;
  std::string path_;
  ParseContext ctx_;
  std::vector<std::string> ignored_;
  std::vector<std::string> known_;
};

// Writes an options struct as a config map (every field, defaults included).
class OptionDumper {
 public:
  template <class T>
  void field(const char* name, T* value, const char*) {
    out_.set(name, OptionTraits<T>::dump(*value));
  }
  template <class T>
  void required(const char* name, T* value, const char* doc) {
    field(name, value, doc);
  }
  ConfigValue take() { return std::move(out_); }

 private:
  ConfigValue out_ = ConfigValue::map();
};

template <class Options>
std::vector<OptionSpec> describe_options() {
  Options defaults{};
  OptionDescriber describer;
  defaults.visit(describer);
  return describer.take();
}

// Parses `config` (a map) into Options, then runs Options::validate() if it exists; errors name
// `path`. Keys in `ignored_keys` (e.g. "type") are skipped.
template <class Options>
Options parse_options(const ConfigValue& config, const std::string& path, const ParseContext& ctx,
                      std::vector<std::string> ignored_keys = {}) {
  if (!config.is_map() && !config.is_null()) {
    throw ConfigError(fmt::format("{}: expected a map of options, got {} {}", path.empty() ? "<root>" : path,
                                  config.kind_name(), config.describe()));
  }
  const ConfigValue empty = ConfigValue::map();
  Options options{};
  OptionParser parser(config.is_null() ? empty : config, path, ctx, std::move(ignored_keys));
  options.visit(parser);
  parser.finish();
  if constexpr (requires(const Options& o) { o.validate(); }) {
    try {
      options.validate();
    } catch (const ConfigError& e) {
      if (path.empty()) throw;
      throw ConfigError(path + "." + e.message());
    }
  }
  return options;
}

template <class Options>
ConfigValue dump_options(const Options& options) {
  Options copy = options;
  OptionDumper dumper;
  copy.visit(dumper);
  return dumper.take();
}

// A nested options struct: parsed with its own field list (unknown keys, validate()).
template <class T>
    struct OptionTraits < T,
    std::enable_if_t < std::is_class_v<T>&& requires(T& t, OptionDumper& d) {
  t.visit(d);
} >> {static OptionType type(){OptionType t{OptionType::Kind::kStruct};
for (const OptionSpec& spec : describe_options<T>()) t.choices.push_back(spec.name);
return t;
}  // namespace fluxvla
static T parse(const ConfigValue& v, const std::string& path, const ParseContext& ctx) {
  if (!v.is_map()) internal::throw_type_mismatch(path, type(), v);
  return parse_options<T>(v, path, ctx);
}
static ConfigValue dump(const T& v) { return dump_options(v); }
}
;

}  // namespace fluxvla

#include "fluxvla/core/config_io.h"

#include <yaml-cpp/yaml.h>

#include <cctype>
#include <charconv>
#include <cmath>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <sstream>

#include "fluxvla/core/error.h"

namespace fluxvla {
namespace {

bool is_digit(char c) { return c >= '0' && c <= '9'; }

// [-+]?[0-9]+
bool is_decimal_int(const std::string& t) {
  size_t i = (!t.empty() && (t[0] == '-' || t[0] == '+')) ? 1 : 0;
  if (i == t.size()) return false;
  for (; i < t.size(); ++i) {
    if (!is_digit(t[i])) return false;
  }
  return true;
}

// 0x[0-9a-fA-F]+ or 0o[0-7]+
bool is_prefixed_int(const std::string& t, char marker, bool hex) {
  if (t.size() < 3 || t[0] != '0' || t[1] != marker) return false;
  for (size_t i = 2; i < t.size(); ++i) {
    const char c = t[i];
    const bool ok =
        hex ? (is_digit(c) || (c >= 'a' && c <= 'f') || (c >= 'A' && c <= 'F')) : (c >= '0' && c <= '7');
    if (!ok) return false;
  }
  return true;
}

// [-+]?(\.[0-9]+|[0-9]+(\.[0-9]*)?)([eE][-+]?[0-9]+)?
bool is_float_text(const std::string& t) {
  size_t i = (!t.empty() && (t[0] == '-' || t[0] == '+')) ? 1 : 0;
  size_t int_digits = 0, frac_digits = 0;
  while (i < t.size() && is_digit(t[i])) ++i, ++int_digits;
  if (i < t.size() && t[i] == '.') {
    ++i;
    while (i < t.size() && is_digit(t[i])) ++i, ++frac_digits;
  }
  if (int_digits == 0 && frac_digits == 0) return false;
  if (i < t.size() && (t[i] == 'e' || t[i] == 'E')) {
    ++i;
    if (i < t.size() && (t[i] == '-' || t[i] == '+')) ++i;
    size_t exp_digits = 0;
    while (i < t.size() && is_digit(t[i])) ++i, ++exp_digits;
    if (exp_digits == 0) return false;
  }
  return i == t.size();
}

std::optional<int64_t> parse_int(const std::string& text, int base, size_t skip) {
  int64_t value = 0;
  const char* first = text.data() + skip;
  const char* last = text.data() + text.size();
  if (base == 10 && *first == '+') ++first;
  auto [ptr, ec] = std::from_chars(first, last, value, base);
  if (ec != std::errc() || ptr != last) return std::nullopt;
  return value;
}

ConfigOrigin origin_of(const YAML::Node& node, const std::string& file) {
  const YAML::Mark mark = node.Mark();
  ConfigOrigin origin;
  origin.file = file;
  if (!mark.is_null()) {
    origin.line = mark.line + 1;
    origin.column = mark.column + 1;
  }
  return origin;
}

ConfigValue convert(const YAML::Node& node, const std::string& file) {
  ConfigValue out;
  switch (node.Type()) {
    case YAML::NodeType::Undefined:
    case YAML::NodeType::Null: out = ConfigValue::null(); break;
    case YAML::NodeType::Scalar:
      // yaml-cpp tags plain scalars "?" and quoted/literal ones "!"; only plain ones are typed.
      if (node.Tag() == "?") {
        out = resolve_plain_scalar(node.Scalar());
        if (out.is_string() && out.as_string().empty()) out = ConfigValue::null();
      } else {
        out = ConfigValue::string(node.Scalar());
      }
      break;
    case YAML::NodeType::Sequence: {
      ConfigValue::List items;
      items.reserve(node.size());
      for (const auto& item : node) items.push_back(convert(item, file));
      out = ConfigValue::list(std::move(items));
      break;
    }
    case YAML::NodeType::Map: {
      out = ConfigValue::map();
      for (const auto& kv : node) {
        if (!kv.first.IsScalar()) {
          throw ConfigError(
              fmt::format("{}: map keys must be scalars", origin_of(kv.first, file).to_string()));
        }
        const std::string key = kv.first.Scalar();
        if (out.contains(key)) {
          throw ConfigError(
              fmt::format("{}: duplicate key '{}'", origin_of(kv.first, file).to_string(), key));
        }
        out.as_map().emplace_back(key, convert(kv.second, file));
      }
      break;
    }
  }
  out.set_origin(origin_of(node, file));
  return out;
}

// Words YAML 1.1 readers (PyYAML, hence most Python tools) take as booleans or null.
bool is_yaml11_special(const std::string& s) {
  static const char* kWords[] = {"y",  "Y",  "yes", "Yes", "YES", "n",   "N",   "no",
                                 "No", "NO", "on",  "On",  "ON",  "off", "Off", "OFF"};
  for (const char* w : kWords) {
    if (s == w) return true;
  }
  return false;
}

bool needs_quotes(const std::string& s) {
  if (s.empty()) return true;
  if (!resolve_plain_scalar(s).is_string()) return true;
  // Stay unambiguous for YAML 1.1 readers too: their ints and floats include forms such as
  // 1_000, 017 and 1:20, so quote anything that starts like a number.
  if (is_yaml11_special(s)) return true;
  if (std::isdigit(static_cast<unsigned char>(s.front())) || s.front() == '+' || s.front() == '.')
    return true;
  static const std::string kLeading = "-?:,[]{}#&*!|>'\"%@`~ \t";
  if (kLeading.find(s.front()) != std::string::npos) return true;
  if (s.back() == ' ' || s.back() == '\t' || s.back() == ':') return true;
  for (size_t i = 0; i < s.size(); ++i) {
    const char c = s[i];
    if (c == '\n' || c == '\r' || c == '\t' || static_cast<unsigned char>(c) < 0x20) return true;
    if (c == ':' && i + 1 < s.size() && s[i + 1] == ' ') return true;
    if (c == '#' && i > 0 && s[i - 1] == ' ') return true;
    // Flow indicators would break flow-style output.
    if (c == ',' || c == '[' || c == ']' || c == '{' || c == '}') return true;
  }
  return false;
}

std::string quote(const std::string& s) {
  std::string out = "\"";
  for (const char c : s) {
    switch (c) {
      case '"': out += "\\\""; break;
      case '\\': out += "\\\\"; break;
      case '\n': out += "\\n"; break;
      case '\r': out += "\\r"; break;
      case '\t': out += "\\t"; break;
      default:
        if (static_cast<unsigned char>(c) < 0x20) {
          out += fmt::format("\\x{:02x}", static_cast<unsigned char>(c));
        } else {
          out += c;
        }
    }
  }
  out += '"';
  return out;
}

std::string format_float(double v) {
  if (std::isnan(v)) return ".nan";
  if (std::isinf(v)) return v > 0 ? ".inf" : "-.inf";
  std::string text = fmt::format("{}", v);  // shortest round-trip representation
  // Always write a '.' in the mantissa ("1.0", "1.0e-20"): YAML 1.1 readers need it for floats.
  const size_t exponent = text.find_first_of("eE");
  const std::string mantissa = text.substr(0, exponent);
  if (mantissa.find('.') == std::string::npos) {
    text = mantissa + ".0" + (exponent == std::string::npos ? "" : text.substr(exponent));
  }
  return text;
}

std::string scalar_text(const ConfigValue& v) {
  switch (v.kind()) {
    case ConfigValue::Kind::kNull: return "null";
    case ConfigValue::Kind::kBool: return v.as_bool() ? "true" : "false";
    case ConfigValue::Kind::kInt: return std::to_string(v.as_int());
    case ConfigValue::Kind::kFloat: return format_float(v.as_float());
    case ConfigValue::Kind::kString:
      return needs_quotes(v.as_string()) ? quote(v.as_string()) : v.as_string();
    default: return "";
  }
}

std::string key_text(const std::string& key) { return needs_quotes(key) ? quote(key) : key; }

void flow(const ConfigValue& v, std::string* out) {
  if (v.is_list()) {
    *out += '[';
    bool first = true;
    for (const auto& item : v.as_list()) {
      if (!first) *out += ", ";
      first = false;
      flow(item, out);
    }
    *out += ']';
  } else if (v.is_map()) {
    *out += '{';
    bool first = true;
    for (const auto& [k, item] : v.as_map()) {
      if (!first) *out += ", ";
      first = false;
      *out += key_text(k) + ": ";
      flow(item, out);
    }
    *out += '}';
  } else {
    *out += scalar_text(v);
  }
}

bool all_scalars(const ConfigValue& v) {
  for (const auto& item : v.as_list()) {
    if (!item.is_scalar()) return false;
  }
  return true;
}

bool is_inline(const ConfigValue& v) {
  return v.is_scalar() || v.size() == 0 || (v.is_list() && all_scalars(v));
}

std::string inline_text(const ConfigValue& v) {
  std::string out;
  flow(v, &out);
  return out;
}

void block(const ConfigValue& v, int indent, std::string* out);

// Writes a map's entries at `indent`; `first_prefix` replaces the indentation of the first line
// (used for maps that are list items: "- key: value").
void block_map(const ConfigValue& v, int indent, std::string* out, bool first_is_list_item) {
  bool first = true;
  for (const auto& [k, item] : v.as_map()) {
    if (!(first && first_is_list_item)) *out += std::string(indent, ' ');
    first = false;
    *out += key_text(k) + ":";
    if (is_inline(item)) {
      *out += " " + inline_text(item) + "\n";
    } else {
      *out += "\n";
      block(item, indent + 2, out);
    }
  }
}

void block(const ConfigValue& v, int indent, std::string* out) {
  if (v.is_map() && v.size() > 0) {
    block_map(v, indent, out, false);
  } else if (v.is_list() && !is_inline(v)) {
    for (const auto& item : v.as_list()) {
      *out += std::string(indent, ' ') + "-";
      if (is_inline(item)) {
        *out += " " + inline_text(item) + "\n";
      } else if (item.is_map()) {
        *out += " ";
        block_map(item, indent + 2, out, true);
      } else {
        *out += "\n";
        block(item, indent + 2, out);
      }
    }
  } else {
    *out += std::string(indent, ' ') + inline_text(v) + "\n";
  }
}

}  // namespace

ConfigValue resolve_plain_scalar(const std::string& text) {
  if (text.empty() || text == "~" || text == "null" || text == "Null" || text == "NULL") {
    return ConfigValue::null();
  }
  if (text == "true" || text == "True" || text == "TRUE") return ConfigValue::boolean(true);
  if (text == "false" || text == "False" || text == "FALSE") return ConfigValue::boolean(false);
  if (is_decimal_int(text)) {
    if (auto v = parse_int(text, 10, 0)) return ConfigValue::integer(*v);
    // Out of int64 range: keep it exact as a string rather than silently rounding.
    return ConfigValue::string(text);
  }
  if (is_prefixed_int(text, 'x', true)) {
    if (auto v = parse_int(text, 16, 2)) return ConfigValue::integer(*v);
    return ConfigValue::string(text);
  }
  if (is_prefixed_int(text, 'o', false)) {
    if (auto v = parse_int(text, 8, 2)) return ConfigValue::integer(*v);
    return ConfigValue::string(text);
  }
  if (is_float_text(text)) return ConfigValue::floating(std::strtod(text.c_str(), nullptr));
  if (text == ".inf" || text == ".Inf" || text == ".INF" || text == "+.inf" || text == "+.Inf" ||
      text == "+.INF") {
    return ConfigValue::floating(std::numeric_limits<double>::infinity());
  }
  if (text == "-.inf" || text == "-.Inf" || text == "-.INF") {
    return ConfigValue::floating(-std::numeric_limits<double>::infinity());
  }
  if (text == ".nan" || text == ".NaN" || text == ".NAN") {
    return ConfigValue::floating(std::numeric_limits<double>::quiet_NaN());
  }
  return ConfigValue::string(text);
}

ConfigValue parse_yaml(std::string_view text, const std::string& file) {
  const std::string label = file.empty() ? "<string>" : file;
  YAML::Node root;
  try {
    root = YAML::Load(std::string(text));
  } catch (const YAML::Exception& e) {
    throw ConfigError(
        fmt::format("{}:{}:{}: YAML syntax error: {}", label, e.mark.line + 1, e.mark.column + 1, e.msg));
  }
  return convert(root, label);
}

ConfigValue load_yaml_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw IoError(fmt::format("{}: cannot open config file", path));
  std::stringstream buffer;
  buffer << in.rdbuf();
  if (in.bad()) throw IoError(fmt::format("{}: read failed", path));
  return parse_yaml(buffer.str(), path);
}

std::string to_yaml(const ConfigValue& value) {
  std::string out;
  block(value, 0, &out);
  return out;
}

std::string to_flow_yaml(const ConfigValue& value) { return inline_text(value); }

nlohmann::ordered_json to_json(const ConfigValue& value) {
  switch (value.kind()) {
    case ConfigValue::Kind::kNull: return nullptr;
    case ConfigValue::Kind::kBool: return value.as_bool();
    case ConfigValue::Kind::kInt: return value.as_int();
    case ConfigValue::Kind::kFloat: {
      const double v = value.as_float();
      if (!std::isfinite(v)) return format_float(v);
      return v;
    }
    case ConfigValue::Kind::kString: return value.as_string();
    case ConfigValue::Kind::kList: {
      auto out = nlohmann::ordered_json::array();
      for (const auto& item : value.as_list()) out.push_back(to_json(item));
      return out;
    }
    case ConfigValue::Kind::kMap: {
      auto out = nlohmann::ordered_json::object();
      for (const auto& [k, item] : value.as_map()) out[k] = to_json(item);
      return out;
    }
  }
  return nullptr;
}

}  // namespace fluxvla

#include "fluxvla/core/sample.h"

#include <fmt/format.h>

#include "fluxvla/core/text.h"

namespace fluxvla {

const char* sample_value_kind(const SampleValue& value) {
  switch (value.index()) {
    case 0: return "array";
    case 1: return "string";
    case 2: return "int";
    case 3: return "float";
    case 4: return "bool";
    case 5: return "string list";
  }
  return "?";
}

void Sample::set(std::string key, SampleValue value) {
  if (SampleValue* existing = find(key)) {
    *existing = std::move(value);
    return;
  }
  entries_.emplace_back(std::move(key), std::move(value));
}

const SampleValue* Sample::find(std::string_view key) const {
  for (const auto& [k, v] : entries_) {
    if (k == key) return &v;
  }
  return nullptr;
}

SampleValue* Sample::find(std::string_view key) {
  return const_cast<SampleValue*>(static_cast<const Sample*>(this)->find(key));
}

void Sample::erase(std::string_view key) {
  for (auto it = entries_.begin(); it != entries_.end(); ++it) {
    if (it->first == key) {
      entries_.erase(it);
      return;
    }
  }
  missing(key);
}

void Sample::rename(std::string_view from, std::string to) {
  if (from == to) {
    if (!contains(from)) missing(from);
    return;
  }
  if (contains(to))
    throw InvalidArgument(fmt::format("sample rename '{}' -> '{}': '{}' already exists", from, to, to));
  for (auto& entry : entries_) {
    if (entry.first == from) {
      entry.first = std::move(to);
      return;
    }
  }
  missing(from);
}

const SampleValue& Sample::get(std::string_view key) const {
  if (const SampleValue* v = find(key)) return *v;
  missing(key);
}

SampleValue& Sample::get(std::string_view key) {
  if (SampleValue* v = find(key)) return *v;
  missing(key);
}

const Array& Sample::array(std::string_view key) const {
  const auto* v = std::get_if<Array>(&get(key));
  if (v == nullptr) wrong_kind(key, "array");
  return *v;
}

Array& Sample::array(std::string_view key) {
  auto* v = std::get_if<Array>(&get(key));
  if (v == nullptr) wrong_kind(key, "array");
  return *v;
}

const std::string& Sample::string(std::string_view key) const {
  const auto* v = std::get_if<std::string>(&get(key));
  if (v == nullptr) wrong_kind(key, "string");
  return *v;
}

int64_t Sample::integer(std::string_view key) const {
  const auto* v = std::get_if<int64_t>(&get(key));
  if (v == nullptr) wrong_kind(key, "int");
  return *v;
}

double Sample::real(std::string_view key) const {
  const SampleValue& v = get(key);
  if (const auto* d = std::get_if<double>(&v)) return *d;
  if (const auto* i = std::get_if<int64_t>(&v)) return static_cast<double>(*i);
  wrong_kind(key, "float");
}

bool Sample::boolean(std::string_view key) const {
  const auto* v = std::get_if<bool>(&get(key));
  if (v == nullptr) wrong_kind(key, "bool");
  return *v;
}

const std::vector<std::string>& Sample::strings(std::string_view key) const {
  const auto* v = std::get_if<std::vector<std::string>>(&get(key));
  if (v == nullptr) wrong_kind(key, "string list");
  return *v;
}

std::vector<std::string> Sample::keys() const {
  std::vector<std::string> out;
  out.reserve(entries_.size());
  for (const auto& e : entries_) out.push_back(e.first);
  return out;
}

std::string Sample::describe() const {
  std::string out;
  for (const auto& [key, value] : entries_) {
    out += key + ": ";
    std::visit(
        [&](const auto& v) {
          using T = std::decay_t<decltype(v)>;
          if constexpr (std::is_same_v<T, Array>) {
            out += v.describe();
          } else if constexpr (std::is_same_v<T, std::string>) {
            out += "\"" + v + "\"";
          } else if constexpr (std::is_same_v<T, std::vector<std::string>>) {
            out += fmt::format("[{} strings]", v.size());
          } else if constexpr (std::is_same_v<T, bool>) {
            out += v ? "true" : "false";
          } else {
            out += fmt::format("{}", v);
          }
        },
        value);
    out += "\n";
  }
  return out;
}

void Sample::missing(std::string_view key) const {
  const std::vector<std::string> present = keys();
  std::string message = fmt::format("sample has no key '{}'", key);
  if (auto hint = closest_match(key, present)) message += fmt::format("; did you mean '{}'?", *hint);
  if (present.empty()) {
    message += "; the sample is empty";
  } else {
    message += "; keys:";
    for (const auto& k : present) message += " " + k;
  }
  throw InvalidArgument(message);
}

void Sample::wrong_kind(std::string_view key, const char* wanted) const {
  throw InvalidArgument(
      fmt::format("sample key '{}' holds a {}, not a {}", key, sample_value_kind(get(key)), wanted));
}

}  // namespace fluxvla

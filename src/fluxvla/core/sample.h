// Sample: one training or inference example, an ordered string-keyed dictionary of arrays,
// strings, integers, floats, bools and string lists (DESIGN.md section 5 lists the canonical
// keys). Keys keep insertion order; replacing a key keeps its position.
//
// Lookups of a missing key or of the wrong kind throw InvalidArgument that names the key and
// lists the keys present (with a "did you mean" hint), because most pipeline bugs are key typos.
// Copying a Sample is shallow for arrays (see Array).
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <utility>
#include <variant>
#include <vector>

#include "fluxvla/core/array.h"

namespace fluxvla {

using SampleValue = std::variant<Array, std::string, int64_t, double, bool, std::vector<std::string>>;

// "array", "string", "int", "float", "bool", "string list"
const char* sample_value_kind(const SampleValue& value);

class Sample {
 public:
  using Entry = std::pair<std::string, SampleValue>;

  // Inserts or replaces.
  void set(std::string key, SampleValue value);
  bool contains(std::string_view key) const { return find(key) != nullptr; }
  // Removes `key`; throws if absent.
  void erase(std::string_view key);
  // Renames `from` to `to` in place; throws if `from` is absent or `to` already exists.
  void rename(std::string_view from, std::string to);

  const SampleValue& get(std::string_view key) const;
  SampleValue& get(std::string_view key);
  const SampleValue* find(std::string_view key) const;
  SampleValue* find(std::string_view key);

  // Typed access; throws naming the key and the kind it holds.
  const Array& array(std::string_view key) const;
  Array& array(std::string_view key);
  const std::string& string(std::string_view key) const;
  int64_t integer(std::string_view key) const;
  double real(std::string_view key) const;  // accepts int too
  bool boolean(std::string_view key) const;
  const std::vector<std::string>& strings(std::string_view key) const;

  std::vector<std::string> keys() const;
  size_t size() const { return entries_.size(); }
  bool empty() const { return entries_.empty(); }
  auto begin() const { return entries_.begin(); }
  auto end() const { return entries_.end(); }

  // One line per key: `action: float32[50, 14]`, `task: "pick the cube"`.
  std::string describe() const;

 private:
  [[noreturn]] void missing(std::string_view key) const;
  [[noreturn]] void wrong_kind(std::string_view key, const char* wanted) const;
  std::vector<Entry> entries_;
};

}  // namespace fluxvla

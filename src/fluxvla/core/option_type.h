// OptionType: the declared type of a component option, used for validation messages
// (`expected [int, int], got "224"`) and for the generated configuration reference.
#pragma once

#include <string>
#include <vector>

namespace fluxvla {

struct OptionType {
  enum class Kind {
    kBool,
    kInt,
    kFloat,
    kString,
    kList,       // variable length, elements[0] is the element type
    kTuple,      // fixed length, one element type per position
    kMap,        // string keys, elements[0] is the value type
    kEnum,       // one of `choices` (a string in YAML)
    kComponent,  // a nested `{type: ..., ...}` block built from registry category `category`
    kOptional,   // elements[0] or null
    kAny,        // any YAML value, passed through unchecked
    kStruct,     // a nested options struct (a map); `choices` lists its option names
  };

  Kind kind = Kind::kAny;
  std::vector<OptionType> elements;
  std::vector<std::string> choices;
  std::string category;

  // "bool", "int", "float", "string", "list[float]", "[int, int]", "map[string, float]",
  // "one of {bilinear, area}", "Transform", "optional[int]", "any", "options {batch_size, ...}".
  std::string to_string() const;
};

}  // namespace fluxvla

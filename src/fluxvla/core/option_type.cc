#include "fluxvla/core/option_type.h"

namespace fluxvla {

std::string OptionType::to_string() const {
  switch (kind) {
    case Kind::kBool: return "bool";
    case Kind::kInt: return "int";
    case Kind::kFloat: return "float";
    case Kind::kString: return "string";
    case Kind::kList: return "list[" + elements.at(0).to_string() + "]";
    case Kind::kTuple: {
      std::string out = "[";
      for (size_t i = 0; i < elements.size(); ++i) out += (i ? ", " : "") + elements[i].to_string();
      return out + "]";
    }
    case Kind::kMap: return "map[string, " + elements.at(0).to_string() + "]";
    case Kind::kEnum: {
      std::string out = "one of {";
      for (size_t i = 0; i < choices.size(); ++i) out += (i ? ", " : "") + choices[i];
      return out + "}";
    }
    case Kind::kComponent: return category;
    case Kind::kOptional: return "optional[" + elements.at(0).to_string() + "]";
    case Kind::kAny: return "any";
    case Kind::kStruct: {
      std::string out = "options {";
      for (size_t i = 0; i < choices.size(); ++i) out += (i ? ", " : "") + choices[i];
      return out + "}";
    }
  }
  return "?";
}

}  // namespace fluxvla

// Reading and writing ConfigValue trees: YAML text and files, block and flow YAML dumps, JSON.
//
// Scalar typing follows the YAML 1.2 core schema on plain (unquoted) scalars:
//   null: ~ null Null NULL (and empty)      bool: true True TRUE false False FALSE
//   int:  123 -7 +5 0x1F 0o17               float: 1.5 -0.5 1e-4 2.5E+3 .inf -.inf .nan
// Everything else, and every quoted scalar, is a string. (PyYAML follows YAML 1.1, where
// `yes`/`no` are bools and `1e-4` is a string; here `1e-4` is a float and `yes` a string.)
// Dumps quote any string that would otherwise read back as another type, so
// parse(to_yaml(v)) == v for every tree (origins aside).
#pragma once

#include <string>
#include <string_view>

#include <nlohmann/json_fwd.hpp>

#include "fluxvla/core/config_value.h"

namespace fluxvla {

// Parses one YAML document. `file` labels origins and errors ("<string>" if empty).
// Throws ConfigError "<file>:<line>:<col>: ..." on syntax errors and duplicate map keys.
ConfigValue parse_yaml(std::string_view text, const std::string& file = "");

// Reads and parses a YAML file. Throws IoError if it cannot be read, ConfigError on bad YAML.
ConfigValue load_yaml_file(const std::string& path);

// Block-style YAML; lists of scalars are written in flow style ([1, 2]). Ends with a newline.
std::string to_yaml(const ConfigValue& value);

// Single-line flow-style YAML: `{a: 1, b: [x, "true"]}`.
std::string to_flow_yaml(const ConfigValue& value);

// JSON conversion (maps keep their order). Non-finite floats become strings ".inf"/".nan".
nlohmann::ordered_json to_json(const ConfigValue& value);

// Resolves one plain scalar by the rules above (exposed for tests and --set parsing).
ConfigValue resolve_plain_scalar(const std::string& text);

}  // namespace fluxvla

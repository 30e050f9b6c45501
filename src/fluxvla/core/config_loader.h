// Experiment configuration loading: `_base_` inheritance, deep merge, `--set` overrides and
// `${...}` interpolation. docs/configuration.md describes the language with examples.
//
// Order of resolution (load_config):
//   1. Each file's `_base_` (a path or a list of paths, relative to that file) is loaded first,
//      recursively; the bases are merged in the order listed (a later base overrides an earlier
//      one), then the file itself is merged on top. A file reached twice through different
//      bases (a diamond) is fine; a file that includes itself is an error naming the chain.
//   2. Merge: maps merge key by key; any other value (lists included) replaces. A map holding
//      `_delete_: true` replaces the inherited value instead of merging into it.
//   3. Overrides `path=value` (value typed by YAML parsing) are applied in order; they may index
//      lists (`a.b[2]=1`) and add new keys (`new.key=1`).
//   4. `${a.b[2].c}` references are replaced after everything is merged. A string that is only a
//      reference takes the referenced value with its type (lists and maps included); a reference
//      inside a longer string is replaced by the scalar's text. `$${` writes a literal `${`.
// Errors are ConfigError and name the file (with line) and the config path involved.
#pragma once

#include <string>
#include <vector>

#include "fluxvla/core/config_path.h"
#include "fluxvla/core/config_value.h"

namespace fluxvla {

struct ConfigLoadOptions {
  std::vector<std::string> overrides;  // "path=value", applied in order after merging
  bool interpolate = true;             // false: leave ${...} untouched (for dumping raw merges)
};

// Loads `path` with its bases, applies overrides and interpolation. The returned tree has no
// `_base_` or `_delete_` keys.
ConfigValue load_config(const std::string& path, const ConfigLoadOptions& options = {});

// Merges `child` into `*base` with the rules above. `_delete_` keys are consumed.
// `path` names the position of `base` for messages.
void merge_config(ConfigValue* base, const ConfigValue& child, const std::string& path = "");

// Applies one "path=value" override. Throws ConfigError naming the path on a missing list index,
// an index into a non-list, a key into a non-map, or a malformed assignment.
void apply_override(ConfigValue* root, const std::string& assignment);

// Replaces every ${...} reference in the tree (see above).
void interpolate_config(ConfigValue* root);

// Finds a node by path; nullptr if absent. With `why`, explains what was missing.
const ConfigValue* find_path(const ConfigValue& root, const ConfigPath& path, std::string* why = nullptr);

}  // namespace fluxvla

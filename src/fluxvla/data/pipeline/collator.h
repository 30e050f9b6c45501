// Collator: the registry category that turns a list of transformed samples into one batch
// (issue 5 "Collators"). A batch is a Sample whose arrays have a leading batch axis [B, ...]
// and whose metadata are lists (string lists).
//
// DictCollator (the only type so far), every key of every sample must be listed in exactly one
// of (a trailing `*` matches a prefix, e.g. `observation.images.*`):
//   stack   arrays of equal shape -> [B, ...]; int / float / bool scalars -> int64 / float32 /
//           bool [B]. Shape mismatches name the key, the sample and both shapes.
//   pad     {key: value}: arrays whose first axis varies (token sequences, labels) are padded at
//           the end to the longest with `value` (e.g. -100 for ignored labels, 0 / false for
//           masks) -> [B, L_max, ...].
//   meta    strings -> a string list of B entries; scalars -> [B] arrays as in stack.
//   ignore  dropped.
// A key in none of them is an error (a new key from a transform must be placed on purpose).
// Thread-safety: collate() is const and reentrant.
#pragma once

#include <map>
#include <string>
#include <string_view>
#include <vector>

#include "fluxvla/core/options.h"
#include "fluxvla/core/registry.h"
#include "fluxvla/core/sample.h"

namespace fluxvla::data {

class Collator {
 public:
  static constexpr std::string_view kRegistryCategory = "Collator";
  virtual ~Collator() = default;
  // Throws InvalidArgument on an empty list or any mismatch.
  virtual Sample collate(const std::vector<Sample>& samples) const = 0;
};

struct DictCollatorOptions {
  std::vector<std::string> stack;
  std::map<std::string, double> pad;
  std::vector<std::string> meta = {"task", "prompt", "source"};
  std::vector<std::string> ignore;
  template <class V>
  void visit(V& v) {
    v.field("stack", &stack, "Keys stacked along a new batch axis (`prefix*` patterns allowed).");
    v.field("pad", &pad, "{key: value}: variable-length keys padded to the longest with value.");
    v.field("meta", &meta, "Keys kept as lists (strings) or [B] arrays (scalars).");
    v.field("ignore", &ignore, "Keys dropped from the batch.");
  }
};

class DictCollator final : public Collator {
 public:
  using Options = DictCollatorOptions;
  explicit DictCollator(Options options);
  Sample collate(const std::vector<Sample>& samples) const override;

 private:
  enum class Rule { kStack, kPad, kMeta, kIgnore };
  Rule rule_for(const std::string& key, double* pad_value) const;
  Options o_;
};

void register_collators(Registry& registry);

}  // namespace fluxvla::data

// SelectKeys and RenameKeys.
#include <algorithm>
#include <set>

#include <fmt/format.h>

#include "fluxvla/core/error.h"
#include "fluxvla/core/text.h"
#include "fluxvla/data/pipeline/transform.h"
#include "fluxvla/data/pipeline/transforms.h"

namespace fluxvla::data {

namespace {

struct SelectKeysOptions {
  std::vector<std::string> keys;
  bool allow_missing = false;
  template <class V>
  void visit(V& v) {
    v.required("keys", &keys, "Keys to keep (others are dropped), in this order.");
    v.field("allow_missing", &allow_missing, "Skip listed keys the sample lacks instead of failing.");
  }
};

class SelectKeys final : public Transform {
 public:
  using Options = SelectKeysOptions;
  SelectKeys(Options o, const TransformEnv&) : o_(std::move(o)) {}
  void apply(Sample& sample, TransformContext&) const override {
    Sample out;
    for (const std::string& k : o_.keys) {
      if (const SampleValue* v = sample.find(k)) {
        out.set(k, *v);
      } else if (!o_.allow_missing) {
        sample.get(k);  // throws naming the key with a hint
      }
    }
    sample = std::move(out);
  }

 private:
  Options o_;
};

struct RenameKeysOptions {
  std::map<std::string, std::string> mapping;
  template <class V>
  void visit(V& v) {
    v.required("mapping", &mapping, "{old_key: new_key}; e.g. a robot's camera names to the canonical ones.");
  }
};

class RenameKeys final : public Transform {
 public:
  using Options = RenameKeysOptions;
  RenameKeys(Options o, const TransformEnv&) : o_(std::move(o)) {}
  void apply(Sample& sample, TransformContext&) const override {
    for (const auto& [from, to] : o_.mapping) sample.rename(from, to);
  }

 private:
  Options o_;
};

}  // namespace

std::vector<std::string> camera_keys(const Sample& sample, const std::vector<std::string>& keys) {
  if (!keys.empty()) return keys;
  std::vector<std::string> out;
  static constexpr std::string_view kPrefix = "observation.images.";
  for (const auto& [key, value] : sample) {
    if (key.rfind(kPrefix, 0) != 0 || !std::holds_alternative<Array>(value)) continue;
    if (key.size() > 7 && key.compare(key.size() - 7, 7, "_is_pad") == 0) continue;
    out.push_back(key);
  }
  return out;
}

void register_key_transforms(Registry& registry) {
  registry.add<Transform, RenameKeys>("RenameKeys", "Renames keys in place ({old: new}).");
  registry.add<Transform, SelectKeys>("SelectKeys", "Keeps only the listed keys.");
}

}  // namespace fluxvla::data

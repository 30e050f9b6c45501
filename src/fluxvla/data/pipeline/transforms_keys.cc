// SelectKeys, RenameKeys and ConcatKeys.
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

struct ConcatKeysOptions {
  std::vector<std::string> keys;
  std::string out;
  bool keep_inputs = false;
  template <class V>
  void visit(V& v) {
    v.required("keys", &keys, "Keys to join along their last axis, in this order (same leading shape).");
    v.required("out", &out, "Key of the result (may be one of `keys`: it is replaced).");
    v.field("keep_inputs", &keep_inputs, "Keep the input keys (default: remove them).");
  }
  void validate() const {
    if (keys.size() < 2) throw ConfigError("keys: at least two keys to concatenate");
    if (std::set<std::string>(keys.begin(), keys.end()).size() != keys.size())
      throw ConfigError("keys: a key is listed twice");
  }
};

// Why: a state-based policy often conditions on more than the proprioceptive state (object
// poses read from the simulator, a goal): joining them into observation.state lets every family
// use them without a model change. The result is float32; `<key>_is_pad` of the first key is
// kept (the keys share their time window).
class ConcatKeys final : public Transform {
 public:
  using Options = ConcatKeysOptions;
  ConcatKeys(Options o, const TransformEnv&) : o_(std::move(o)) {}
  void apply(Sample& sample, TransformContext&) const override {
    std::vector<Array> parts;
    for (const std::string& k : o_.keys) parts.push_back(sample.array(k).to(DType::kFloat32));
    Shape lead(parts[0].shape().begin(), parts[0].shape().end() - (parts[0].ndim() > 0 ? 1 : 0));
    int64_t total = 0;
    for (size_t i = 0; i < parts.size(); ++i) {
      const Array& a = parts[i];
      const Shape l(a.shape().begin(), a.shape().end() - (a.ndim() > 0 ? 1 : 0));
      if (a.ndim() == 0 || l != lead) {
        throw InvalidArgument(
            fmt::format("ConcatKeys: '{}' is {} but '{}' is {}: the shapes must agree "
                        "except in the last axis",
                        o_.keys[i], a.describe(), o_.keys[0], parts[0].describe()));
      }
      total += a.dim(-1);
    }
    Shape shape = lead;
    shape.push_back(total);
    Array out = Array::uninitialized(DType::kFloat32, shape);
    float* dst = out.mutable_span<float>().data();
    const int64_t rows = total == 0 ? 0 : out.numel() / total;
    for (int64_t r = 0; r < rows; ++r) {
      for (const Array& a : parts) {
        const int64_t d = a.dim(-1);
        const float* src = a.span<float>().data() + r * d;
        dst = std::copy(src, src + d, dst);
      }
    }
    if (!o_.keep_inputs) {
      for (const std::string& k : o_.keys)
        if (k != o_.out) sample.erase(k);
    }
    sample.set(o_.out, std::move(out));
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
  registry.add<Transform, ConcatKeys>(
      "ConcatKeys", "Joins keys along their last axis into one float32 key (state + object poses).");
}

}  // namespace fluxvla::data

#include "fluxvla/data/pipeline/collator.h"

#include <cstring>

#include <fmt/format.h>

#include "fluxvla/core/error.h"

namespace fluxvla::data {

namespace {

bool matches(const std::string& pattern, const std::string& key) {
  if (!pattern.empty() && pattern.back() == '*')
    return key.compare(0, pattern.size() - 1, pattern, 0, pattern.size() - 1) == 0;
  return pattern == key;
}

bool listed(const std::vector<std::string>& patterns, const std::string& key) {
  for (const auto& p : patterns) {
    if (matches(p, key)) return true;
  }
  return false;
}

// Scalars (int / float / bool) of every sample -> [B].
Array stack_scalars(const std::vector<Sample>& samples, const std::string& key) {
  const SampleValue& first = samples[0].get(key);
  const int64_t b = static_cast<int64_t>(samples.size());
  if (std::holds_alternative<int64_t>(first)) {
    std::vector<int64_t> v;
    for (const Sample& s : samples) v.push_back(s.integer(key));
    return Array::from_vector(v, {b});
  }
  if (std::holds_alternative<double>(first)) {
    std::vector<float> v;
    for (const Sample& s : samples) v.push_back(static_cast<float>(s.real(key)));
    return Array::from_vector(v, {b});
  }
  std::vector<bool> v;
  for (const Sample& s : samples) v.push_back(s.boolean(key));
  return Array::from_bools(v, {b});
}

Array stack_arrays(const std::vector<Sample>& samples, const std::string& key, const double* pad_value) {
  const Array& first = samples[0].array(key);
  Shape item = first.shape();
  if (pad_value != nullptr) {
    if (item.empty()) throw InvalidArgument(fmt::format("collate '{}': cannot pad 0-d arrays", key));
    for (size_t i = 0; i < samples.size(); ++i) {
      const Array& a = samples[i].array(key);
      if (a.ndim() != first.ndim() || a.dtype() != first.dtype() ||
          !std::equal(a.shape().begin() + 1, a.shape().end(), first.shape().begin() + 1)) {
        throw InvalidArgument(
            fmt::format("collate '{}': sample {} is {}, sample 0 is {} (only the first axis may "
                        "differ)",
                        key, i, a.describe(), first.describe()));
      }
      item[0] = std::max(item[0], a.dim(0));
    }
  }
  Shape shape = {static_cast<int64_t>(samples.size())};
  shape.insert(shape.end(), item.begin(), item.end());
  // Without padding every byte is copied below; with padding the fill must be defined.
  Array out =
      pad_value == nullptr ? Array::uninitialized(first.dtype(), shape) : Array::zeros(first.dtype(), shape);
  const size_t item_bytes = static_cast<size_t>(shape_numel(item)) * dtype_size(first.dtype());
  auto* dst = static_cast<uint8_t*>(out.raw_mutable());
  if (pad_value != nullptr && *pad_value != 0) {
    // Fill with the pad value in the array's dtype, then copy each sample's rows over it.
    Array one = Array::scalar<double>(*pad_value).to(first.dtype());
    const size_t es = dtype_size(first.dtype());
    for (int64_t i = 0; i < out.numel(); ++i) std::memcpy(dst + i * es, one.raw(), es);
  }
  for (size_t i = 0; i < samples.size(); ++i) {
    const Array& a = samples[i].array(key);
    if (pad_value == nullptr && (a.shape() != first.shape() || a.dtype() != first.dtype())) {
      throw InvalidArgument(
          fmt::format("collate '{}': sample {} is {}, sample 0 is {} (list the key under `pad` if "
                      "its length varies)",
                      key, i, a.describe(), first.describe()));
    }
    std::memcpy(dst + i * item_bytes, a.raw(), a.nbytes());
  }
  return out;
}

}  // namespace

DictCollator::DictCollator(Options options) : o_(std::move(options)) {}

DictCollator::Rule DictCollator::rule_for(const std::string& key, double* pad_value) const {
  for (const auto& [pattern, value] : o_.pad) {
    if (matches(pattern, key)) {
      *pad_value = value;
      return Rule::kPad;
    }
  }
  if (listed(o_.stack, key)) return Rule::kStack;
  if (listed(o_.meta, key)) return Rule::kMeta;
  if (listed(o_.ignore, key)) return Rule::kIgnore;
  throw InvalidArgument(
      fmt::format("collate: key '{}' is not listed in the collator's stack, pad, meta or ignore "
                  "(place every key the transforms produce on purpose)",
                  key));
}

Sample DictCollator::collate(const std::vector<Sample>& samples) const {
  if (samples.empty()) throw InvalidArgument("collate: no samples");
  Sample batch;
  const std::vector<std::string> keys = samples[0].keys();
  for (size_t i = 1; i < samples.size(); ++i) {
    if (samples[i].keys() != keys) {
      throw InvalidArgument(fmt::format("collate: sample {} has keys [{}], sample 0 has [{}]", i,
                                        fmt::join(samples[i].keys(), ", "), fmt::join(keys, ", ")));
    }
  }
  for (const std::string& key : keys) {
    double pad_value = 0;
    const Rule rule = rule_for(key, &pad_value);
    if (rule == Rule::kIgnore) continue;
    const SampleValue& first = samples[0].get(key);
    for (size_t i = 1; i < samples.size(); ++i) {
      if (samples[i].get(key).index() != first.index()) {
        throw InvalidArgument(fmt::format("collate '{}': sample {} holds a {}, sample 0 a {}", key, i,
                                          sample_value_kind(samples[i].get(key)), sample_value_kind(first)));
      }
    }
    if (std::holds_alternative<Array>(first)) {
      if (rule == Rule::kMeta) {
        throw InvalidArgument(
            fmt::format("collate '{}': arrays cannot be meta; list the key under stack or pad", key));
      }
      batch.set(key, stack_arrays(samples, key, rule == Rule::kPad ? &pad_value : nullptr));
    } else if (std::holds_alternative<std::string>(first)) {
      if (rule != Rule::kMeta) {
        throw InvalidArgument(fmt::format("collate '{}': strings can only be meta", key));
      }
      std::vector<std::string> list;
      for (const Sample& s : samples) list.push_back(s.string(key));
      batch.set(key, std::move(list));
    } else if (std::holds_alternative<std::vector<std::string>>(first)) {
      throw InvalidArgument(fmt::format("collate '{}': string lists cannot be batched", key));
    } else {
      if (rule == Rule::kPad)
        throw InvalidArgument(fmt::format("collate '{}': scalars cannot be padded", key));
      batch.set(key, stack_scalars(samples, key));
    }
  }
  return batch;
}

void register_collators(Registry& registry) {
  registry.declare_category<Collator>("Turns a list of transformed samples into a batch.", "data");
  registry.add<Collator, DictCollator>(
      "DictCollator",
      "Stacks listed arrays, pads variable-length ones, keeps metadata as lists; unlisted keys fail.");
}

}  // namespace fluxvla::data
